"""The native lane: lockstep frames at `sil` run in C, a block at a time (firmware/lane/bench_lane.c).

A frame through the Python path costs about a hundred microseconds of interpreter work (the
sensor models, the codec, the conversation, the calls into the plant and the core); the lane does
the same frame in a few, in one C call per block: it reads the plant's outputs, computes the
sensor counts as the compiled frame does (bench.sensors.frame_code, with the noise rows the suite
drew), packs the sensor payload, calls the core, checks and decodes its two replies, sets the
plant's inputs and steps it. What it does not cover it hands back (PYTHON, REPLIED), and the loop
runs that frame the Python way; the Python path stays the reference the lane must equal, digest for digest
(tests/test_loop_lane.py).

The lane runs only where its mirror is exact: lockstep, the in-process core, an FMI 3 plant bound
by plain C function pointers, the suite's own six models without faults. `BENCH_LANE=python` in
the environment (or `Loop(..., lane=False)`) turns it off.

A block runs on a thread of the library's own (`start`, `wait`: a pthread, holding no Python
lock) while the loop's listeners hear the block before (bench/loop/engine.py); `BENCH_LANE=serial`
runs each block after the one before is heard (the same record).
"""

from __future__ import annotations

import ctypes
import functools
import math
import os
import re
import struct
import time

import numpy as np

from protocols import codec, frames
from protocols import messages_gen as _gen

from bench.loop.block import FrameBlock, Wire, frame_items, wire_frames
from bench.loop.schema import ACTUATOR_FIELDS

ENV = "BENCH_LANE"
BLOCK_S = 1.0   # bench s per block: listeners hear of frames this often; as long as the
                # archive's chunk (recorder.FLUSH_BENCH_S), so the recorder takes a block whole
# Why lane_run returned (bench_lane.c's LANE_*): the frames asked for are done; the noise block
# ran out between frames; the Python path takes the next frame whole; the next frame went out
# and its replies are the Python path's to take; its doStep failed.
DONE, NOISE, PYTHON, REPLIED, STEP_FAIL = range(5)
WAIT_S = 0.05    # a frame on a pty waits this long in C for its answer, then in the Python path
_MAX_FIELDS, _MAX_INPUTS = 64, 64
_CARRY = 8192    # bench_lane.c's LANE_CARRY_CAP
_M_IMU, _M_ENCODER, _M_POT, _M_IR, _M_CURRENT = 1, 2, 3, 4, 5


class _Model(ctypes.Structure):
    _fields_ = [("type", ctypes.c_int32), ("n_inputs", ctypes.c_int32),
                ("p", ctypes.c_double * 16), ("ix", ctypes.c_int32 * 8)]


class _Layout(ctypes.Structure):
    _fields_ = [("size", ctypes.c_int32), ("tmpl", ctypes.c_uint8 * 256),
                ("n_head", ctypes.c_int32), ("head", ctypes.c_int16 * 64),
                ("n_fields", ctypes.c_int32), ("off", ctypes.c_int16 * _MAX_FIELDS),
                ("width", ctypes.c_int8 * _MAX_FIELDS),
                ("raw_min", ctypes.c_int64 * _MAX_FIELDS), ("raw_max", ctypes.c_int64 * _MAX_FIELDS),
                ("scaled", ctypes.c_int8 * _MAX_FIELDS),
                ("scale", ctypes.c_double * _MAX_FIELDS), ("offset", ctypes.c_double * _MAX_FIELDS),
                ("seq_field", ctypes.c_int32)]


class _Lane(ctypes.Structure):
    _fields_ = [("inst", ctypes.c_void_p),
                *((n, ctypes.c_void_p) for n in ("get_f64", "get_bool", "get_i32", "set_f64",
                                                 "set_bool", "do_step")),
                ("n_real", ctypes.c_int32), ("n_bool", ctypes.c_int32), ("n_int", ctypes.c_int32),
                ("vr_real", ctypes.c_uint32 * 128), ("vr_bool", ctypes.c_uint32 * 32),
                ("vr_int", ctypes.c_uint32 * 32), ("n_out", ctypes.c_int32),
                ("order", ctypes.c_int32 * 192),
                ("n_in_real", ctypes.c_int32), ("n_in_bool", ctypes.c_int32),
                ("vr_in_real", ctypes.c_uint32 * 4), ("vr_in_bool", ctypes.c_uint32 * 4),
                ("in_real_src", ctypes.c_int32 * 4), ("in_bool_src", ctypes.c_int32 * 4),
                ("core", ctypes.c_void_p), ("core_step", ctypes.c_void_p),
                ("n_models", ctypes.c_int32), ("n_u", ctypes.c_int32), ("n_sig", ctypes.c_int32),
                ("models", _Model * 8), ("a", ctypes.c_double * (_MAX_INPUTS * _MAX_FIELDS)),
                ("lo", ctypes.c_int64 * _MAX_FIELDS), ("hi", ctypes.c_int64 * _MAX_FIELDS),
                ("span", ctypes.c_int64 * _MAX_FIELDS), ("multi", ctypes.c_int8 * _MAX_FIELDS),
                ("wire_src", ctypes.c_int32 * _MAX_FIELDS),
                ("sensors", _Layout), ("actuators", _Layout), ("telemetry", _Layout),
                ("act_duty", ctypes.c_int32), ("act_enable", ctypes.c_int32),
                ("act_gripper", ctypes.c_int32), ("frame_dt", ctypes.c_double),
                ("reply_cap", ctypes.c_int32), ("fd", ctypes.c_int32), ("wait_ms", ctypes.c_int32),
                ("version", ctypes.c_int32)]


_P = ctypes.c_void_p
# bra_fw_step_wire's signature: what the lane calls for a frame's exchange (the core, or _exchange)
_STEP = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t,
                         ctypes.c_void_p, ctypes.c_size_t, ctypes.POINTER(ctypes.c_size_t))


class _Io(ctypes.Structure):
    _fields_ = [("k0", ctypes.c_int64), ("k_from", ctypes.c_int64), ("k_end", ctypes.c_int64),
                ("plant_time", ctypes.c_double),
                ("noise", _P), ("noise_rows", ctypes.c_int64), ("noise_next", ctypes.c_int64),
                ("tol", ctypes.c_double), ("top", ctypes.c_double),
                *((n, _P) for n in ("truth", "wire", "act", "tel", "has_tel", "sent", "answer",
                                    "tel_payload", "latency")),
                ("k_done", ctypes.c_int64), ("status", ctypes.c_int32), ("core_rc", ctypes.c_int32),
                ("reply", ctypes.c_uint8 * 1024), ("reply_len", ctypes.c_int64),
                ("prev_seen", ctypes.c_uint8), ("has_tel_prev", ctypes.c_uint8),
                ("tel_prev_payload", ctypes.c_uint8 * 256), ("tel_prev", ctypes.c_double * 64),
                ("carry", ctypes.c_uint8 * _CARRY), ("carry_len", ctypes.c_int64),
                ("bytes_out", ctypes.c_int64), ("bytes_in", ctypes.c_int64),
                ("packets_in", ctypes.c_int64)]


class NotEligible(Exception):
    """Why a loop runs the Python path only (the lane's mirror would not be exact)."""


@functools.lru_cache(maxsize=None)
def _library():
    from bench.firmware import firmware_paths
    lib = ctypes.CDLL(str(firmware_paths()["libbench_lane.so"]))
    lib.lane_run.argtypes = (ctypes.c_void_p, ctypes.c_void_p)
    lib.lane_run.restype = ctypes.c_int
    lib.lane_start.argtypes = (ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p)
    lib.lane_join.argtypes = (ctypes.c_void_p,)
    lib.lane_start.restype = lib.lane_join.restype = ctypes.c_int
    lib.lane_sizeof.restype = lib.lane_io_sizeof.restype = ctypes.c_size_t
    lib.lane_async_sizeof.restype = ctypes.c_size_t
    if lib.lane_sizeof() != ctypes.sizeof(_Lane) or lib.lane_io_sizeof() != ctypes.sizeof(_Io):
        raise NotEligible("libbench_lane.so does not match bench/loop/lane.py (rebuild the firmware)")
    return lib


def _fn(f) -> int:
    if not isinstance(f, ctypes._CFuncPtr):
        raise NotEligible(f"{f!r} is not a plain C function")
    return ctypes.cast(f, ctypes.c_void_p).value


# -- the wire layouts, from the protocol's generated tables ----------------------------------------
_WIDTH = {"b": -1, "B": 1, "h": -2, "H": 2, "i": -4, "I": 4}


_FORMAT_ITEM = re.compile(r"(\d*)([a-zA-Z])")


def _offsets(fmt: str) -> list[tuple[int, int]]:
    """(byte offset, width code) of each field of a little-endian struct format."""
    out, at = [], 0
    for count, ch in _FORMAT_ITEM.findall(fmt.lstrip("<")):
        n = int(count or 1)
        if ch == "x":
            at += n
            continue
        if ch not in _WIDTH:
            raise NotEligible(f"struct format {fmt!r}: {ch!r} is not a lane field")
        for _ in range(n):
            out.append((at, _WIDTH[ch]))
            at += abs(_WIDTH[ch])
    return out


def _layout(kind: str, lay: _Layout) -> list[str]:
    """Fill `lay` with kind's payload (as frames.encode packs it); the field names, in order."""
    image, names = _layout_image(kind)
    ctypes.memmove(ctypes.addressof(lay), image, len(image))
    return list(names)


@functools.cache
def _layout_image(kind: str) -> tuple[bytes, tuple[str, ...]]:
    """kind's filled _Layout as bytes (the protocol's tables do not change in a process)."""
    lay = _Layout()
    names = _fill_layout(kind, lay)
    return ctypes.string_at(ctypes.addressof(lay), ctypes.sizeof(lay)), tuple(names)


def _fill_layout(kind: str, lay: _Layout) -> list[str]:
    names = codec.KIND_MESSAGES[kind]
    tmpl = bytearray(struct.pack("<BB", frames.PROTOCOL_VERSION, len(names)))
    head = [0, 1]
    fields = []
    for name in names:
        cid, dlc, _kind, _closing, sigs = codec.MESSAGES[name]
        head += [len(tmpl), len(tmpl) + 1]
        tmpl += struct.pack("<H", cid << 4 | dlc)
        base = len(tmpl)
        tmpl += bytes(dlc)
        offs = _offsets(getattr(_gen, f"_S_{name}").format)
        if len(offs) != len(sigs):
            raise NotEligible(f"{name}: {len(sigs)} signals in {len(offs)} fields")
        for (off, width), sig in zip(offs, sigs):
            sname, _unit, scale, offset, _lo, _hi, raw_min, raw_max = sig[:8]
            fields.append((sname, base + off, width, raw_min, raw_max, scale, offset))
    if len(tmpl) > 256 or len(fields) > _MAX_FIELDS:
        raise NotEligible(f"{kind} frames are too large for the lane")
    lay.size = len(tmpl)
    lay.tmpl[:len(tmpl)] = tmpl
    lay.n_head = len(head)
    lay.head[:len(head)] = head
    lay.n_fields = len(fields)
    lay.seq_field = -1
    for i, (sname, off, width, raw_min, raw_max, scale, offset) in enumerate(fields):
        lay.off[i], lay.width[i], lay.raw_min[i], lay.raw_max[i] = off, width, raw_min, raw_max
        lay.scaled[i] = not (scale == 1 and offset == 0)
        lay.scale[i], lay.offset[i] = float(scale), float(offset)
        if sname == "seq":
            lay.seq_field = i
    return [f[0] for f in fields]


# -- the sensor models' parameters, from the suite's own objects -------------------------------------
def _models(suite, index: dict[str, int], lane: _Lane, first) -> None:
    """The models' parameters into `lane`; first() is the plant's truth the first frame reads."""
    from bench.sensors.current_monitor import CurrentMonitor
    from bench.sensors.encoder import Encoder
    from bench.sensors.imu import Imu
    from bench.sensors.ir_line import IrLineSensor
    from bench.sensors.potentiometer import Potentiometer

    def ix(name, required=True):
        if name in index:
            return index[name]
        if required:
            raise NotEligible(f"the plant has no output {name!r}")
        return -1

    n_u = 0
    for k, m in enumerate(suite.models):
        slot = lane.models[k]
        kind = type(m)
        if kind is Imu:
            tp = m.p.temp
            p = (m._shake, m.vib.omega_rad_s, m.vib.phase_rad, m.vib.hold_threshold, m.p.link, 0.0,
                 tp.ambient_c, tp.warmup_c, tp.warmup_tau_s)
            wz, fx, fy = m._rate_keys
            # the temperature output is never in the dict the suite samples (PlantSide): -1
            i = (ix("gripper_pos", False), ix("holding_b", False), ix("theta1"),
                 ix("theta2") if m.p.link == 2 else -1, ix(wz), ix(fx), ix(fy), -1)
            slot.type, slot.n_inputs = _M_IMU, 7
        elif kind is Encoder:
            if m._zero is None:   # latched from the first sample, as frame_inputs() does
                m._zero = float(first()[ix("theta2")])
            p, i = (float(m._zero),), (ix("theta2"),)
            slot.type, slot.n_inputs = _M_ENCODER, 1
        elif kind is Potentiometer:
            on = m.p.hum_lsb != 0.0
            p = (float(on), float(m.p.hum_lsb * m.lsb) if on else 0.0,
                 2 * math.pi * m.p.hum_hz, float(m.p.sign))
            i = (ix("theta1"),)
            slot.type, slot.n_inputs = _M_POT, 1
        elif kind is IrLineSensor:
            height, w, r, width = m._beam
            top, x0, half = m._obstacle
            lost_at, ramp = m._align
            v_blocked, v_range = m._volts
            flicker, omega = m._flicker
            on = m.p.obstacle_length > 0
            p = (height, w, r, width, float(on), top, x0, half, lost_at, ramp, v_blocked, v_range,
                 flicker, omega)
            i = (ix("line_dist"), ix("line_along", on), ix("gripper_pos"))
            slot.type, slot.n_inputs = _M_IR, 1
        elif kind is CurrentMonitor:
            p, i = (float(m.p.amps_full_scale),), (ix("motor_current"),)
            slot.type, slot.n_inputs = _M_CURRENT, 1
        else:
            raise NotEligible(f"sensor model {kind.__name__} has no native mirror")
        slot.p[:len(p)] = [float(x) for x in p]
        slot.ix[:len(i)] = list(i)
        n_u += slot.n_inputs
    lane.n_models = len(suite.models)
    lane.n_u = n_u


class Lane:
    """The lane of one loop: `run(k0, k_end)` runs frames in C; see the module's docstring."""

    def __init__(self, side, link, cfg):
        self.lib = _library()
        self.side, self.link, self.cfg = side, link, cfg
        self.c = c = _Lane()
        self._plant(side, c)
        c.version = codec.PROTOCOL_VERSION
        mode = link.lane_mode()
        if mode is None:
            raise NotEligible(f"the {link.rung} link cannot tell a dead firmware from a slow one")
        self.mode, fd = mode
        c.fd, c.wait_ms = fd, int(WAIT_S * 1e3)
        self._error: BaseException | None = None
        self._got: list = []
        self._prev = None
        if self.mode == "core":   # the in-process core: the lane calls it
            core = getattr(link, "core", None)
            step = getattr(getattr(core, "lib", None), "bra_fw_step_wire", None)
            if step is None or getattr(core, "_state_ptr", None) is None:
                raise NotEligible("the link has no in-process core")
            from bench.firmware.core import _OUT_CAP
            c.core, c.core_step, c.reply_cap = core._state_ptr, _fn(step), min(_OUT_CAP, 1024)
        elif self.mode == "call":   # any other link: the lane calls back for the exchange
            self._callback = _STEP(self._exchange)
            c.core, c.core_step, c.reply_cap = None, _fn(self._callback), 1024
        elif self.mode != "fd":
            raise NotEligible(f"the {link.rung} link carries no frames the lane can")
        self._sensors(side.suite, c)
        wire = _layout("sensors", c.sensors)
        if list(wire) != list(codec.signals("sensors")) or any(c.sensors.scaled[:len(wire)]):
            raise NotEligible("the sensor frame holds scaled signals")
        names = {n: i for i, n in enumerate(side.suite.signals)}
        special = {"bench_time_us": -1, "seq": -2}
        for j, n in enumerate(wire):
            if n not in names and n not in special:
                raise NotEligible(f"sensor signal {n!r} comes from no model")
            c.wire_src[j] = names.get(n, special.get(n))
        act = _layout("actuators", c.actuators)
        c.act_duty, c.act_enable, c.act_gripper = (act.index(n) for n in
                                                   ("motor_duty", "motor_enable", "gripper_cmd"))
        self._act_cols = [act.index(n) for n in ACTUATOR_FIELDS]
        self.telemetry_names = _layout("telemetry", c.telemetry)
        if c.actuators.seq_field < 0 or c.telemetry.seq_field < 0:
            raise NotEligible("answers without a seq")
        c.frame_dt = cfg.frame_dt
        self.block = max(1, int(round(BLOCK_S * cfg.frame_rate)))
        self._buffers(self.block)
        self._ptr = ctypes.addressof(c)
        # start(): a block on the library's own thread; not for a link called back in Python,
        # nor with BENCH_LANE=serial (each block heard before the next runs)
        self.threaded = self.mode != "call" and os.environ.get(ENV, "") != "serial"
        self._async = ctypes.create_string_buffer(self.lib.lane_async_sizeof())
        self._started = False
        self._k_end = 0   # the run's end (start()): what the block after the running one needs

    # -- set-up ------------------------------------------------------------------------------
    def _plant(self, side, c: _Lane) -> None:
        plant = side.plant
        backend = plant._backend
        if type(backend).__name__ != "_Fmi3Backend" or not hasattr(backend, "_inst"):
            raise NotEligible("the plant is not an FMI 3 instance")
        if abs(side.frame_dt - self.cfg.frame_dt) > 0 or side.n_sub < 1:
            raise NotEligible("the frame period is not the loop's")
        c.inst = backend._inst
        c.get_f64, c.get_bool, c.get_i32 = (_fn(backend._get[k][0]) for k in ("real", "bool", "int"))
        c.set_f64, c.set_bool = (_fn(backend._set[k][0]) for k in ("real", "bool"))
        c.do_step = _fn(backend._doStep)
        reader = side._reader
        counts = {"real": 0, "bool": 0, "int": 0}
        for kind, vrs, n, _buf, _view, _sl in reader._groups:
            dest = {"real": c.vr_real, "bool": c.vr_bool, "int": c.vr_int}[kind]
            if n > len(dest):
                raise NotEligible(f"{n} {kind} outputs")
            dest[:n] = list(vrs)
            counts[kind] = n
        c.n_real, c.n_bool, c.n_int = counts["real"], counts["bool"], counts["int"]
        if [g[0] for g in reader._groups] != [k for k in ("real", "bool", "int") if counts[k]]:
            raise NotEligible("the outputs are not read real, bool, int")
        n_out = len(side.output_names)
        c.n_out = n_out
        order = range(n_out) if reader._direct else reader._inv.tolist()
        c.order[:n_out] = list(order)
        for kind, vrs, n, _buf, idx in side._writer._groups:
            if kind == "real":
                c.vr_in_real[:n], c.in_real_src[:n], c.n_in_real = list(vrs), list(idx), n
            elif kind == "bool":
                c.vr_in_bool[:n], c.in_bool_src[:n], c.n_in_bool = list(vrs), list(idx), n
            else:
                raise NotEligible(f"a plant input of kind {kind}")

    def _sensors(self, suite, c: _Lane) -> None:
        if suite._fstate or suite._windows or suite._holds:
            raise NotEligible("sensor faults")
        index = dict(self.side._sensor_inputs)
        _models(suite, index, c, self.side._reader.read)
        a = np.ascontiguousarray(suite._a_counts, dtype=np.float64)
        n_u, n_sig = a.shape
        if n_u != c.n_u or n_sig > _MAX_FIELDS or n_u > _MAX_INPUTS:
            raise NotEligible("the frame map's shape")
        c.n_sig = n_sig
        c.a[:a.size] = a.ravel().tolist()
        lo, hi = suite._lo, suite._hi
        c.lo[:n_sig] = [int(x) for x in lo]
        c.hi[:n_sig] = [int(x) for x in hi]
        for i, _lo, _hi, span in suite._wraps:
            c.span[i] = span
        for k in suite._compiled._multi:
            c.multi[k] = 1
        self._noise = suite._noise

    def _buffers(self, cap: int) -> None:
        c = self.c
        self.truth = np.zeros((cap, c.n_out))
        self.wire = np.zeros((cap, c.sensors.n_fields), dtype=np.int64)
        self.act = np.zeros((cap, c.actuators.n_fields))
        self.tel = np.zeros((cap, c.telemetry.n_fields))
        self.has_tel = np.zeros(cap, dtype=np.uint8)
        self.sent = np.zeros(cap * c.sensors.size, dtype=np.uint8)
        self.answer = np.zeros(cap * c.actuators.size, dtype=np.uint8)
        self.tel_payload = np.zeros(cap * c.telemetry.size, dtype=np.uint8)
        self.latency = np.zeros(cap)
        io = self.io = _Io()
        for name in ("truth", "wire", "act", "tel", "has_tel", "sent", "answer", "tel_payload",
                     "latency"):
            setattr(io, name, getattr(self, name).ctypes.data)
        self._io_ptr = ctypes.addressof(io)
        # a block's sizes as Python ints, and views of io's last telemetry (a ctypes field
        # read, or an array of one sliced, builds a new object each time)
        self._sizes = (c.sensors.size, c.actuators.size, c.telemetry.size)
        self._tel_prev_payload = np.frombuffer(io.tel_prev_payload, np.uint8)[:c.telemetry.size]
        self._tel_prev = np.frombuffer(io.tel_prev, np.float64)[:c.telemetry.n_fields]

    # -- a block -------------------------------------------------------------------------------
    def run(self, k0: int, k_end: int, telemetry_seen: bool, prev=None) -> tuple[int, int]:
        """Frames k0 .. up to k_end (at most one block); (stop code, frames done: k0 .. k_done-1).
        telemetry_seen: the telemetry of k0 - 1 was handed on already; prev: that telemetry's
        frame, received and not yet handed on (it goes with frame k0). The noise block is
        refilled and the plant's time kept here; a pty's decoder's held bytes read on from."""
        self._begin(k0, k_end, telemetry_seen, prev)
        return self._end(self.lib.lane_run(self._ptr, self._io_ptr))

    def start(self, k0: int, k_end: int, telemetry_seen: bool, prev=None) -> None:
        """run()'s block begun on a thread of the lane library's, which holds no Python lock;
        wait() ends it. Until then the caller calls neither the plant, the link nor the lane
        (the loop's listeners hear the block before meanwhile). On a link the lane calls back
        (mode "call") the block runs in wait() instead."""
        self._begin(k0, k_end, telemetry_seen, prev)
        self._started = self.threaded and self.lib.lane_start(self._async, self._ptr,
                                                               self._io_ptr) == 0

    def wait(self) -> tuple[int, int]:
        """The block start() began, to its end: run()'s (stop code, frames done). While it
        runs on its thread, the noise rows of the block after it are drawn (they would be at
        its start, with the lane idle)."""
        started, self._started = self._started, False
        if not started:
            return self._end(self.lib.lane_run(self._ptr, self._io_ptr))
        try:
            io = self.io
            self._noise.draw_ahead(min(self.block, self._k_end - io.k_end), io.k_end - io.k_from)
        finally:
            stop = self.lib.lane_join(self._async)
        return self._end(stop)

    def _begin(self, k0: int, k_end: int, telemetry_seen: bool, prev) -> None:
        io, plant = self.io, self.side.plant
        carry = self.link.take_carry() if self.mode == "fd" else b""
        io.k0 = io.k_from = k0
        io.k_end = min(k_end, k0 + self.block)
        self._k_end = k_end
        io.plant_time = plant.time
        io.prev_seen, io.has_tel_prev = telemetry_seen, 0
        self._prev = prev
        if prev is not None:
            values = codec.decode(prev.msgs)[1]
            payload = getattr(prev, "payload", None) or frames.pack(prev.msgs)
            io.has_tel_prev = 1
            io.tel_prev_payload[:len(payload)] = payload
            io.tel_prev[:len(self.telemetry_names)] = [float(values[n])
                                                      for n in self.telemetry_names]
        io.carry[:len(carry)] = carry
        io.carry_len = len(carry)
        io.bytes_out = io.bytes_in = io.packets_in = 0
        self._noise_in()

    def _noise_in(self) -> None:
        """The noise rows for lane_run: every row the block can take, so that it runs through
        (the rows the next blocks hold drawn now, in their order: _NoiseBlocks.ensure)."""
        io, noise = self.io, self._noise
        noise.ensure(max(1, io.k_end - io.k_from))
        io.noise = noise.scaled.ctypes.data
        io.noise_rows, io.noise_next = len(noise.scaled), noise.next
        io.tol, io.top = noise.tol, noise.top

    def _end(self, stop: int) -> tuple[int, int]:
        """After lane_run returned `stop`: the noise ran out between frames, so draw and go on,
        until it returns for another reason; the plant's time kept."""
        io = self.io
        while True:
            self._noise.next = io.noise_next
            if stop != NOISE:
                break
            io.k_from = io.k_done
            self._noise_in()
            stop = self.lib.lane_run(self._ptr, self._io_ptr)
        self.side.plant.time = io.plant_time
        return stop, io.k_done

    def block_of(self, k0: int, k_done: int) -> FrameBlock:
        """Frames k0 .. k_done - 1 of the buffers as a FrameBlock (no telemetry yet handed on:
        each frame's telemetry arrives in the next; the last one's is the caller's)."""
        n = k_done - k0
        dt = self.cfg.frame_dt
        t = np.arange(k0, k_done) * dt
        act = np.empty((n, len(self._act_cols) + 1))
        act[:, :-1] = self.act[:n, self._act_cols]
        act[:, -1] = 1.0
        first = self._tel_prev_payload.tobytes() if self.io.has_tel_prev else None
        arrived = self.has_tel[:n - 1] != 0    # frame i's telemetry, arriving in frame i + 1
        tel_rows = self.tel[:n - 1][arrived]
        if first is not None:
            tel_rows = np.vstack([self._tel_prev, tel_rows])
        # the payloads only by column (the block's wire): its lists are made if a listener asks
        return FrameBlock(k0, t, self.truth[:n].copy(), self.wire[:n].copy(), act, None, None,
                          None, tel_rows, t_before=(k0 - 1) * dt,
                          wire=self._wire_of(n, t, (k0 - 1) * dt, first, arrived))

    def _wire_of(self, n: int, t: np.ndarray, t_before: float, first: bytes | None,
                 arrived: np.ndarray) -> Wire:
        """The block's wire frames by column, from the buffers (bench.loop.block.Wire): per
        frame the sensor payload, the telemetry arriving in it (the frame before's: `arrived`,
        block_of's), the answer."""
        s, a, m = self._sizes
        has = np.empty(n, dtype=bool)
        has[0] = first is not None
        has[1:] = arrived
        rows = np.empty((n, s + m + a), dtype=np.uint8)
        rows[:, :s] = self.sent[:n * s].reshape(n, s)
        rows[1:, s:s + m] = self.tel_payload[:(n - 1) * m].reshape(n - 1, m)
        if first is not None:
            rows[0, s:s + m] = np.frombuffer(first, dtype=np.uint8)
        rows[:, s + m:] = self.answer[:n * a].reshape(n, a)
        if has.all():          # (telemetry in every frame, as a lockstep run has it)
            blob = rows.tobytes()
        else:
            used = np.ones(rows.shape, dtype=bool)
            used[:, s:s + m] = has[:, None]
            blob = rows[used].tobytes()
        return wire_frames(frame_items(has), has, t, t_before, blob, sizes=(s, m, a))

    def last_telemetry(self, i: int) -> bytes | None:
        """The telemetry payload of frame i of the buffers (arrives in the frame after it)."""
        if not self.has_tel[i]:
            return None
        m = self.c.telemetry.size
        return self.tel_payload[i * m:(i + 1) * m].tobytes()

    def raise_step_failure(self, k: int):
        """Frame k's doStep failed in C: the error the Python path raises (Plant.step)."""
        from bench.plant.backends import FMICallException
        plant, h = self.side.plant, self.cfg.frame_dt
        if self.io.status < 0:   # the FMU asked to terminate
            raise plant._ended(plant.time + h)
        raise plant._step_failed(FMICallException("fmi3DoStep", self.io.status), plant.time,
                                 h) from None

    def settle(self, stop: int, k0: int, done: int) -> dict | None:
        """After run(): the link gets what the Python path must find there, in arrival order —
        the last frame's telemetry (due in the next frame), a handed-back frame's replies, a
        pty's unread bytes — and the error of a failed call back. The handed-back frame (stop 3)
        as partial(), else None."""
        link = self.link
        if done == k0 and self._prev is not None:   # no frame went: it waits again, first
            link.hold([self._prev])
        elif done == k0 and self.io.has_tel_prev:   # read on a pty in the frame handed back
            link.put_back("telemetry", bytes(self.io.tel_prev_payload[:self.c.telemetry.size]))
        self._prev = None
        if done > k0 and (last := self.last_telemetry(done - k0 - 1)) is not None:
            link.put_back("telemetry", last)
        partial = self.partial(done - k0) if stop == REPLIED else None
        if self.mode == "call":
            got, self._got = self._got, []
            if self._error is not None:
                err, self._error = self._error, None
                raise err
            if partial is not None:
                link.hold(got)
        elif partial is not None:
            link.take_replies(partial["rc"], partial["replies"])
        if self.mode == "fd":
            io = self.io
            link.give_carry(bytes(io.carry[:io.carry_len]), io.bytes_out, io.bytes_in,
                            io.packets_in, sent=done - k0 + (stop in (REPLIED, STEP_FAIL)))
        return partial

    def _exchange(self, _state, payload, n, out, cap, out_len) -> int:
        """The frame's exchange over the link, called back from C as the core would be: send
        the sensor payload, then receive until an answer (or WAIT_S), the replies into `out` as
        the core writes them; the link's frames kept for a hand-back."""
        try:
            link = self.link
            link.send_payload("sensors", ctypes.string_at(payload, n))
            got = self._got = []
            deadline = time.monotonic() + WAIT_S
            used, room = 0, True
            while True:
                f = link.recv(max(0.0, deadline - time.monotonic()))
                if f is None:
                    break
                got.append(f)
                p = getattr(f, "payload", None) or frames.pack(f.msgs)
                if room and used + 2 + len(p) <= cap:
                    ctypes.memmove(out + used, bytes([len(p) & 0xFF, len(p) >> 8]) + p, 2 + len(p))
                    used += 2 + len(p)
                else:
                    room = False   # more than the lane takes: it hands the frame back whole
                if f.kind == "actuators":
                    break
            out_len[0] = used if room else 0
            return 0
        except BaseException as exc:  # noqa: BLE001 - raised again by settle(), not in C
            self._error = exc
            out_len[0] = 0
            return -1

    def partial(self, i: int) -> dict:
        """Frame i of the buffers, half done (LANE_REPLIED): what the loop needs to finish it."""
        io = self.io
        s = self.c.sensors.size
        return {"truth": self.truth[i].copy(), "wire": tuple(self.wire[i].tolist()),
                "sent": self.sent[i * s:(i + 1) * s].tobytes(), "rc": io.core_rc,
                "replies": bytes(io.reply[:io.reply_len])}


def open_lane(side, link, cfg, no_faults: bool, enabled: bool | None = None):
    """The loop's lane, or None (the Python path: not asked for, or not exact here)."""
    if enabled is False or (enabled is None and os.environ.get(ENV, "") == "python"):
        return None
    if cfg.realtime or not no_faults or not hasattr(link, "lane_mode"):
        return None
    try:
        return Lane(side, link, cfg)
    except NotEligible:
        return None


for _kind in ("sensors", "actuators", "telemetry"):   # the protocol's layouts, made at import:
    try:                                               # constants of the module, not a run's work
        _layout_image(_kind)
    except NotEligible:   # (a protocol the lane cannot mirror: open_lane says so, per run)
        pass
