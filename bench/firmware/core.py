"""ctypes binding of the firmware core's in-process API (libbrachiator.so, firmware/brachiator/).

Frames go through the C codec exactly as on a wire: `step` takes a sensor frame payload
(protocols.frames.pack format) and returns the firmware's reply payloads. Configuration is by
keyword, with the names of bra_config_t's fields (read from the library's own field table, so
Python never restates the struct: one source of truth).
"""

from __future__ import annotations

import ctypes
import math
import weakref
from collections.abc import Mapping, Sequence
from pathlib import Path

from bench.errors import RunFailure, UserInputError

STATES = ("INIT", "WAIT_SWITCH", "DELAY", "RELEASE", "DETECT_FALL", "TRACK", "CATCH", "DONE",
          "FAULT")
FAULTS = ("none", "no_catch", "watchdog", "estimator", "overcurrent", "control")
STATE_X = ("theta1", "omega1", "alpha1", "theta2", "omega2", "alpha2", "bias1", "bias2")
_KINDS = {1: "actuators", 3: "telemetry"}  # first message id >> 8 (ids < 0x100: control)
_OUT_CAP = 512


class FirmwareError(RunFailure):
    """The core refused a frame (not a whole valid frame of its kind) or its configuration."""


class _Field(ctypes.Structure):
    _fields_ = [("name", ctypes.c_char_p), ("unit", ctypes.c_char_p), ("doc", ctypes.c_char_p),
                ("offset", ctypes.c_uint16), ("type", ctypes.c_uint8), ("count", ctypes.c_uint8)]


class Status(ctypes.Structure):
    """bra_fw_status_t (bra_fw.h)."""
    _fields_ = ([(n, ctypes.c_int32) for n in ("state", "fault", "motor_enable", "ncpfl_active")]
                + [(n, ctypes.c_uint32) for n in ("frames", "seq")]
                + [(n, ctypes.c_float) for n in (
                    "t", "t_ref", "ref_theta2", "ref_omega2", "ref_alpha2", "v", "tau", "duty",
                    "current_model", "current_meas", "gripper_cmd", "ee_y", "ee_vy", "i_limit")])

    def as_dict(self) -> dict:
        d = {name: getattr(self, name) for name, _ in self._fields_}
        d["state_name"] = STATES[self.state] if 0 <= self.state < len(STATES) else "?"
        d["fault_name"] = FAULTS[self.fault] if 0 <= self.fault < len(FAULTS) else "?"
        return d


_libs: dict[str, ctypes.CDLL] = {}


def load_library(path: str | Path | None = None) -> ctypes.CDLL:
    """The shared library (built on demand by bench.firmware.build), with prototypes set."""
    if path is None:
        from bench.firmware.build import shared_library_path

        path = shared_library_path()
    key = str(Path(path).resolve())
    if key in _libs:
        return _libs[key]
    lib = ctypes.CDLL(key)
    vp, sz, u8p = ctypes.c_void_p, ctypes.c_size_t, ctypes.POINTER(ctypes.c_uint8)
    f = ctypes.c_float
    proto = {
        "bra_fw_state_size": (sz, []), "bra_config_size": (sz, []),
        "bra_fw_status_size": (sz, []),
        "bra_config_default": (None, [vp]),
        "bra_fw_init": (ctypes.c_int, [vp, vp]),
        # the frame in is a `const uint8_t *`: c_char_p hands the bytes' own buffer, no copy
        "bra_fw_step_wire": (ctypes.c_int, [vp, ctypes.c_char_p, sz, u8p, sz, ctypes.POINTER(sz)]),
        "bra_fw_control_wire": (ctypes.c_int, [vp, ctypes.c_char_p, sz, u8p, sz,
                                               ctypes.POINTER(sz)]),
        "bra_fw_idle_wire": (ctypes.c_int, [vp, ctypes.c_uint32, u8p, sz, ctypes.POINTER(sz)]),
        "bra_fw_get_status": (None, [vp, ctypes.POINTER(Status)]),
        "bra_fw_get_estimate": (None, [vp, ctypes.POINTER(f), ctypes.POINTER(f)]),
        "bra_config_field_count": (sz, []),
        "bra_config_field": (ctypes.POINTER(_Field), [sz]),
        "bra_config_set": (ctypes.c_int, [vp, ctypes.c_char_p, ctypes.c_uint32, ctypes.c_double]),
        "bra_config_get": (ctypes.c_int, [vp, ctypes.c_char_p, ctypes.c_uint32,
                                          ctypes.POINTER(ctypes.c_double)]),
        "bra_config_check": (ctypes.c_int, [vp]),
        "bra_shared_pfl_torque": (f, [vp, f, f, f, f, f]),
        "bra_shared_ncpfl_torque": (f, [vp, f, f, f, f, f]),
        "bra_shared_traj_n": (ctypes.c_uint32, [vp]),
        "bra_shared_traj_point": (ctypes.c_int, [vp, ctypes.c_uint32, ctypes.POINTER(f)]),
        "bra_shared_traj_catch": (None, [vp, ctypes.POINTER(f)]),
        "bra_shared_lqr_gains": (ctypes.c_int, [vp, vp, ctypes.POINTER(f), ctypes.c_uint32]),
        "bra_pid_size": (sz, []), "bra_pid_reset": (None, [vp]),
        "bra_pid_step": (f, [vp, vp, f, f]),
        "bra_motor_size": (sz, []), "bra_motor_reset": (None, [vp, vp]),
        "bra_motor_duty": (f, [vp, vp, f, f, f, ctypes.POINTER(f), ctypes.POINTER(f)]),
    }
    for name, (res, args) in proto.items():
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = res, args
    if lib.bra_fw_status_size() != ctypes.sizeof(Status):
        raise RunFailure(f"{key}: bra_fw_status_t is {lib.bra_fw_status_size()} bytes, the "
                         f"binding expects {ctypes.sizeof(Status)}: rebuild the firmware")
    _libs[key] = lib
    return lib


_fields: "weakref.WeakKeyDictionary[ctypes.CDLL, dict]" = weakref.WeakKeyDictionary()


def config_fields(lib: ctypes.CDLL | None = None) -> dict[str, dict]:
    """{name: {unit, doc, type ('float'|'int'), count}} from the library's field table (read
    once per loaded library; do not change the dict)."""
    lib = lib or load_library()
    out = _fields.get(lib)
    if out is None:
        out = _fields[lib] = {}
        for i in range(lib.bra_config_field_count()):
            fld = lib.bra_config_field(i).contents
            out[fld.name.decode()] = {"unit": fld.unit.decode(), "doc": fld.doc.decode(),
                                      "type": "int" if fld.type else "float", "count": fld.count}
    return out


class Config:
    """A bra_config_t buffer: defaults, then fields set by name (SI units)."""

    def __init__(self, lib: ctypes.CDLL, values: Mapping[str, object] | None = None):
        self.lib = lib
        self.buf = ctypes.create_string_buffer(lib.bra_config_size())
        lib.bra_config_default(self.buf)
        self.fields = config_fields(lib)
        for name, value in (values or {}).items():
            self[name] = value

    def __setitem__(self, name: str, value) -> None:
        fld = self.fields.get(name)
        if fld is None:
            raise UserInputError(f"unknown firmware configuration field {name!r}")
        values = list(value) if isinstance(value, Sequence) and not isinstance(value, str) \
            else [value]
        if len(values) != fld["count"]:
            raise UserInputError(f"firmware config {name}: {fld['count']} value(s) expected, "
                                 f"got {len(values)}")
        for i, v in enumerate(values):
            if isinstance(v, bool):
                v = int(v)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise UserInputError(f"firmware config {name}: {v!r} is not a finite number")
            rc = self.lib.bra_config_set(self.buf, name.encode(), i, float(v))
            if rc != 0:
                want = "an integer" if fld["type"] == "int" else "a float"
                raise UserInputError(f"firmware config {name}: {v!r} is not valid "
                                     f"({want} is expected)")

    def __getitem__(self, name: str):
        fld = self.fields[name]
        vals = []
        for i in range(fld["count"]):
            d = ctypes.c_double()
            self.lib.bra_config_get(self.buf, name.encode(), i, ctypes.byref(d))
            vals.append(int(d.value) if fld["type"] == "int" else d.value)
        return vals if fld["count"] > 1 else vals[0]

    def as_dict(self) -> dict:
        return {n: self[n] for n in self.fields}


def split_replies(raw: bytes) -> list[tuple[str, bytes]]:
    """The core's output buffer: {length:u16, payload} per reply frame."""
    frames, off, end = [], 0, len(raw)
    while off + 2 <= end:
        ln = raw[off] | raw[off + 1] << 8
        payload = raw[off + 2:off + 2 + ln]
        first_id = (payload[2] | payload[3] << 8) >> 4 if len(payload) >= 4 else -1
        frames.append((_KINDS.get(first_id >> 8, "control"), payload))
        off += 2 + ln
    return frames


class FirmwareCore:
    """One instance of the firmware core, in this process.

    ``FirmwareCore(config=None, library=None, **fields)``: ``config`` a mapping of bra_config_t
    field names to values (arrays as sequences), ``fields`` the same as keywords; unknown names
    and bad values raise UserInputError, a configuration the core's checks refuse too."""

    def __init__(self, config: Mapping[str, object] | None = None, library=None, **fields):
        self.lib = library if isinstance(library, ctypes.CDLL) else load_library(library)
        self.config = Config(self.lib, {**(config or {}), **fields})
        self._state = ctypes.create_string_buffer(self.lib.bra_fw_state_size())
        rc = self.lib.bra_fw_init(self._state, self.config.buf)
        if rc != 0:
            name = self.lib.bra_config_field(-rc - 1).contents.name.decode()
            raise UserInputError(f"firmware configuration refused: {name} = "
                                 f"{self.config[name]!r} is out of range")
        # reused for every call: the reply buffer, its length, and references to them
        self._out = (ctypes.c_uint8 * _OUT_CAP)()
        self._len = ctypes.c_size_t()
        self._len_ref = ctypes.byref(self._len)
        self._state_ptr = ctypes.cast(self._state, ctypes.c_void_p).value

    def _call(self, fn, payload: bytes, what: str) -> list[tuple[str, bytes]]:
        if type(payload) is not bytes:
            payload = bytes(payload)
        rc = fn(self._state_ptr, payload, len(payload), self._out, _OUT_CAP, self._len_ref)
        if rc < 0:
            raise FirmwareError(f"the firmware refused the {what} frame (BRP error {rc})")
        return split_replies(ctypes.string_at(self._out, self._len.value))

    def step(self, sensor_payload: bytes) -> list[tuple[str, bytes]]:
        """One sensor frame payload -> [("actuators", payload), ("telemetry", payload)]."""
        return self._call(self.lib.bra_fw_step_wire, sensor_payload, "sensor")

    def control(self, control_payload: bytes) -> list[tuple[str, bytes]]:
        """One control frame (HELLO/START/STOP/RESET/HEARTBEAT) -> [] or [("control", reply)]."""
        return self._call(self.lib.bra_fw_control_wire, control_payload, "control")

    def idle(self, us_since_frame: int) -> list[tuple[str, bytes]]:
        """The HAL's wall-clock watchdog: [("actuators", motor-off frame)] once it trips."""
        rc = self.lib.bra_fw_idle_wire(self._state, int(us_since_frame), self._out, _OUT_CAP,
                                       ctypes.byref(self._len))
        if rc < 0:
            raise FirmwareError(f"bra_fw_idle_wire failed (BRP error {rc})")
        return split_replies(ctypes.string_at(self._out, self._len.value))

    def status(self) -> dict:
        st = Status()
        self.lib.bra_fw_get_status(self._state, ctypes.byref(st))
        return st.as_dict()

    def trajectory(self) -> dict:
        """The table tracked: {"t", "theta1", "theta2", "omega1", "omega2", "tau": arrays,
        "catch": (x, y)} (SI)."""
        import numpy as np

        n = self.lib.bra_shared_traj_n(self._state)
        rows = np.zeros((n, 6))
        row = (ctypes.c_float * 6)()
        for i in range(n):
            self.lib.bra_shared_traj_point(self._state, i, row)
            rows[i] = list(row)
        catch = (ctypes.c_float * 2)()
        self.lib.bra_shared_traj_catch(self._state, catch)
        out = {k: rows[:, j] for j, k in enumerate(("t", "theta1", "theta2", "omega1",
                                                     "omega2", "tau"))}
        out["catch"] = (float(catch[0]), float(catch[1]))
        return out

    def lqr_gains(self):
        """ctrl_mode 1's gains along the table for this configuration (what START designs): an
        (n, 4) array, row k the gain on (theta1, theta2, omega1, omega2) errors at point k."""
        import numpy as np

        n = self.lib.bra_shared_traj_n(self._state)
        out = (ctypes.c_float * (4 * n))()
        got = self.lib.bra_shared_lqr_gains(self._state, self.config.buf, out, 4 * n)
        if got != n:
            raise FirmwareError("no finite LQR design for this table and configuration")
        return np.array(out, dtype=float).reshape(n, 4)

    def estimate(self) -> tuple[dict, dict]:
        """(state estimate, its variances) by name: theta1, omega1, alpha1, theta2, ... bias2."""
        x, p = (ctypes.c_float * 8)(), (ctypes.c_float * 8)()
        self.lib.bra_fw_get_estimate(self._state, x, p)
        return dict(zip(STATE_X, list(x))), dict(zip(STATE_X, list(p)))
