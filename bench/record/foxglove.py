"""The run as Foxglove shows it: the robot as foxglove.SceneUpdate on /robot, events as
foxglove.Log on /log (protobuf; schemas from the pinned foxglove-schemas-protobuf package).

The scene is in the plant's plane, mapped into Foxglove's 3-D frame `plane` as (x, 0, y): the
plant's y (up) is Foxglove's z (up), so the view from -y shows the robot as the dashboard does.
Geometry comes from bench.drawing (one source: links, jaw centres, gripper fingers, the line
and the damper from the plant parameters).

Each /robot message holds two entities: `line` (the conductor and the damper, the same in every
message so a seek finds them) and `robot` (the links as a line strip, the joints as spheres, each
gripper's two fingers as a line list coloured by its state). The robot entity's bytes are made
by column for a whole chunk: a template with a slot (a fixed 8-byte double) wherever a position
or a colour goes is tiled and the chunk's values written into the slots; only the timestamp
(varints) is framed per message. The recorder has them made in C, MCAP records and all, when the
bench's native library is built (Scene.records: firmware/lane/bench_scene.c, the same operations
in the same order); Scene.draw (numpy) is the reference it is tested against, and the fallback.

The bytes are written here, by a few lines of protobuf wire format, not by the generated classes:
a run then never imports google.protobuf (≈ 25 ms of start-up), and the schemas are the stored
FileDescriptorSets of bench/record/foxglove_schemas.py. bench/record/foxglove_pb.py builds the
same messages with the generated classes; tests/test_record_foxglove.py checks every message
here parses to the one it builds, and the stored schemas are the package's.
"""

from __future__ import annotations

import base64
import ctypes
import functools
import os
import struct
from typing import Mapping

import numpy as np

from bench import drawing as G
from bench.record.foxglove_schemas import SCHEMAS_B64

ROBOT_TOPIC = "/robot"
LOG_TOPIC = "/log"
TOPICS = (ROBOT_TOPIC, LOG_TOPIC)
FRAME_ID = "plane"
SCHEMA_ENCODING = "protobuf"
MESSAGE_ENCODING = "protobuf"
SCENE_UPDATE, LOG = "foxglove.SceneUpdate", "foxglove.Log"
SCENE_MAX_HZ = 50.0      # the robot drawn at most 50 times a second of bench time (a view needs no more)
PLANT_COLUMNS = ("gripperA_x", "gripperA_y", "elbow_x", "elbow_y", "ee_x", "ee_y")
STATE_COLUMNS = ("gripperA_pos", "holding_a", "gripper_pos", "holding_b")    # the fingers' gap, colour
SCENE_COLUMNS = PLANT_COLUMNS + STATE_COLUMNS
_CENTRES = [0, 1, 4, 5]      # A's joint (its jaw centre once moved across the line), B's jaw centre
LINK_WIDTH, JOINT_SIZE, FINGER_WIDTH, LINE_WIDTH = 0.036, 0.06, 0.016, 0.012
INFO, WARNING, ERROR = 2, 3, 4          # foxglove.Log.Level
LEVELS = {"run_failed": ERROR, "fault_start": WARNING, "fault_end": WARNING}
LINE_LIST = 2                           # foxglove.LinePrimitive.Type (LINE_STRIP is 0, the default)


@functools.cache
def schema(name: str) -> tuple[str, bytes]:
    """(name, FileDescriptorSet bytes) of a Foxglove schema, as MCAP's protobuf schema encoding
    wants them (its .proto file and every file it imports), stored in foxglove_schemas.py
    (imported with this module, not in a run; decoded once a process: a campaign's runs share
    it)."""
    return name, base64.b64decode("".join(SCHEMAS_B64[name]))


def bench_ns(t: float) -> int:
    return max(0, int(round(t * 1e9)))


def bench_ns_array(t: np.ndarray) -> np.ndarray:
    """bench_ns of each t (int64; numpy's rint rounds half to even, as round() does)."""
    return np.maximum(np.rint(t * 1e9), 0).astype(np.int64)


# -- protobuf wire format: the few field kinds these messages use ----------------------------------
# Field numbers are foxglove-schemas-protobuf's (SceneUpdate.entities 2; SceneEntity timestamp 1,
# frame_id 2, id 3, spheres 9, lines 11; SpherePrimitive pose 1, size 2, color 3; Pose position
# 1, orientation 2; Vector3/Point3 x 1, y 2, z 3; Quaternion w 4; Color r g b a 1-4;
# LinePrimitive type 1, pose 2, thickness 3, points 5, color 6; Timestamp seconds 1, nanos 2;
# Log timestamp 1, level 2, message 3, name 4). A part is (bytes, [(offset, slot)]): a slot is
# a double written later, at that offset (always present, so a 0.0 keeps its place).

_BYTE = [bytes((i,)) for i in range(256)]


def _varint(n: int) -> bytes:
    if n < 0x80:
        return _BYTE[n]
    if n < 0x4000:          # (a length; a timestamp's nanos up to 2^28: a message's hot path)
        return bytes((n & 0x7F | 0x80, n >> 7))
    if n < 0x10000000:
        return bytes((n & 0x7F | 0x80, n >> 7 & 0x7F | 0x80, n >> 14 & 0x7F | 0x80, n >> 21)) \
            if n >= 0x200000 else bytes((n & 0x7F | 0x80, n >> 7 & 0x7F | 0x80, n >> 14))
    if n < 0x800000000:     # (a timestamp's nanos from 2^28 up)
        return bytes((n & 0x7F | 0x80, n >> 7 & 0x7F | 0x80, n >> 14 & 0x7F | 0x80,
                      n >> 21 & 0x7F | 0x80, n >> 28))
    out = []
    while n > 0x7F:
        out.append((n & 0x7F) | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


def _key(field: int, wire: int) -> bytes:
    return _varint(field << 3 | wire)


def _field(tag: bytes, payload: bytes) -> bytes:
    """A length-delimited protobuf field (wire type 2, tag given): a sub-message or a string."""
    return tag + _varint(len(payload)) + payload


_ENTITIES = _key(2, 2)      # SceneUpdate.entities
_TIMESTAMP = _key(1, 2)     # SceneEntity.timestamp, Log.timestamp
_F64 = struct.Struct("<d")


def _cat(*parts) -> tuple[bytes, list]:
    data, slots = b"", []
    for b, s in parts:
        slots += [(at + len(data), j) for at, j in s]
        data += b
    return data, slots


def _sub(field: int, part) -> tuple[bytes, list]:
    b, s = part
    head = _key(field, 2) + _varint(len(b))
    return head + b, [(at + len(head), j) for at, j in s]


def _double(field: int, v: float | None = None, slot: int | None = None) -> tuple[bytes, list]:
    """A double: constant v (left out when 0, as proto3 writes it), or a slot."""
    tag = _key(field, 1)
    if slot is not None:
        return tag + bytes(8), [(len(tag), slot)]
    return (tag + _F64.pack(v), []) if v != 0.0 else (b"", [])


def _text(field: int, s: str) -> tuple[bytes, list]:
    return (_field(_key(field, 2), s.encode()), []) if s else (b"", [])


def _enum(field: int, v: int) -> tuple[bytes, list]:
    return (_key(field, 0) + _varint(v), []) if v else (b"", [])


def _colour(rgb=None, a: float = 1.0, slot: int | None = None):
    """A Color from 0..255 (r, g, b), or three slots from `slot` on."""
    if slot is not None:
        return _cat(*(_double(i + 1, slot=slot + i) for i in range(3)), _double(4, a))
    return _cat(*(_double(i + 1, c / 255) for i, c in enumerate(rgb)), _double(4, a))


_UPRIGHT = _sub(2, _sub(2, _double(4, 1.0)))     # pose {orientation {w: 1}}: LinePrimitive's


def _point(x=None, z=None, slot: int | None = None):
    """A Point3 (or a Vector3) (x, 0, z): constants, or slots `slot` (x) and `slot + 1` (z)."""
    if slot is not None:
        return _cat(_double(1, slot=slot), _double(3, slot=slot + 1))
    return _cat(_double(1, x), _double(3, z))


def _line(thickness: float, points, colour, kind: int = 0):
    """A LinePrimitive: points a list of Point3 parts."""
    return _cat(_enum(1, kind), _UPRIGHT, _double(3, thickness), *(_sub(5, p) for p in points),
                _sub(6, colour))


def _timestamp(ns: int) -> bytes:
    """A Timestamp's fields (seconds 1, nanos 2: varints, left out when 0)."""
    s, n = divmod(ns, 1_000_000_000)
    return (b"\x08" + _varint(s) if s else b"") + (b"\x10" + _varint(n) if n else b"")


# The robot's varying values, in slot order: links (3 points), joints (3), fingers of A and
# B (4 points each) as x, y pairs; then A's and B's colour (r, g, b).
N_POINTS = 3 + 3 + 4 + 4
N_VALUES = 2 * N_POINTS + 6


@functools.cache
def robot_template() -> tuple[bytes, list]:
    """The robot entity without its timestamp, every position and finger colour a slot."""
    spheres = [_sub(9, _cat(
        _sub(1, _cat(_sub(1, _point(slot=2 * (3 + j))), _sub(2, _double(4, 1.0)))),
        _sub(2, _cat(*(_double(i, JOINT_SIZE) for i in (1, 2, 3)))),
        _sub(3, _colour(G.JOINT_COLOUR)))) for j in range(3)]
    links = _line(LINK_WIDTH, [_point(slot=2 * j) for j in range(3)], _colour(G.LINK_COLOUR))
    fingers = [_line(FINGER_WIDTH, [_point(slot=2 * (first + j)) for j in range(4)],
                     _colour(slot=2 * N_POINTS + 3 * g), LINE_LIST)
               for g, first in enumerate((6, 10))]
    return _cat(_text(2, FRAME_ID), _text(3, "robot"), *spheres, _sub(11, links),
                *(_sub(11, f) for f in fingers))


robot_template()   # made at import: a constant of the module (≈ 0.4 ms of pure Python, not a run's)


def static_entity(p: Mapping[str, float]) -> bytes:
    """The conductor and the damper, from the plant parameters (bench.drawing)."""
    return _static_entity(tuple(sorted(p.items())))


@functools.lru_cache(maxsize=8)
def _static_entity(items: tuple) -> bytes:
    p = dict(items)
    scene = G.static_scene(p, screen=False)
    lines = [_sub(11, _line(LINE_WIDTH, [_point(x, z) for x, z in
                                         np.asarray(scene[name], dtype=np.float64).tolist()],
                            _colour(colour)))
             for name, colour in (("line", G.LINE_COLOUR), ("damper", G.DAMPER_COLOUR))
             if name in scene]
    return _cat(_text(2, FRAME_ID), _text(3, "line"), *lines)[0]


class Scene:
    """The /robot messages of a block of plant rows (SceneUpdate bytes, one per frame drawn)."""

    def __init__(self, parameters: Mapping[str, float]):
        self.p = p = G.plant_parameters(parameters)
        self._static = _field(_ENTITIES, static_entity(self.p))
        data, slots = robot_template()
        self._template = np.frombuffer(data, dtype=np.uint8)
        at = np.array([a for a, _ in sorted(slots, key=lambda s: s[1])])
        assert len(at) == N_VALUES
        self._bytes_at = (at[:, None] + np.arange(8)).ravel()    # each value's 8 bytes, in order
        self._next_t = -np.inf
        # bench.drawing's constants, each computed as it computes them (the same bits)
        _, t, n = G.line_axes(p)
        self._t, self._jaw_a = t, p["line_y"] * n        # along the line; A's jaw from its joint
        hn = 0.5 * p["jaw_opening"] * n                  # half a finger, across the line
        self._side_t = np.stack([-t, t])                 # each finger's side of the jaw centre
        self._end_hn = np.stack([-hn, hn])               # each end of a finger
        self._closed_at = 1.0 - p["d_line"] / p["jaw_opening"] - 1e-9
        self._palette = np.array([G.OPEN_COLOUR, G.CLOSED_COLOUR, G.HOLDING_COLOUR],
                                 dtype=np.uint8) / 255.0
        self._native_params()

    def pick(self, t: np.ndarray) -> np.ndarray:
        """Indexes of the rows drawn: every frame, at most SCENE_MAX_HZ of bench time."""
        keep, nxt, step = [], self._next_t, 1.0 / SCENE_MAX_HZ - 1e-9
        for i, ti in enumerate(t.tolist()):
            if ti >= nxt:
                keep.append(i)
                nxt = ti + step
        self._next_t = nxt
        return np.array(keep, dtype=np.intp)

    def columns(self, names) -> tuple | None:
        """The plan to read SCENE_COLUMNS from a (rows, names) matrix: (where each is in it,
        which are there), or None when the robot's positions are not all there."""
        if not all(k in names for k in PLANT_COLUMNS):
            return None
        there = [k in names for k in SCENE_COLUMNS]
        return (np.array([names.index(k) for k in SCENE_COLUMNS if k in names], dtype=np.intp),
                None if all(there) else np.flatnonzero(there))

    def values(self, cols: Mapping[str, np.ndarray]) -> np.ndarray:
        """(n, N_VALUES) in slot order, from plant columns (a missing state column reads 0)."""
        zeros = np.zeros(len(cols["ee_x"]))
        return self._values(np.column_stack([cols.get(k, zeros) for k in SCENE_COLUMNS]))

    def _values(self, c: np.ndarray) -> np.ndarray:
        """values() of the (n, SCENE_COLUMNS) matrix c: bench.drawing's links, jaw_centres
        and gripper, bit for bit (tests/test_record_foxglove.py: its sums in its order; a sign
        flipped is exact), both grippers, both fingers and both ends at once by broadcasting
        (a chunk's scene in a dozen numpy calls)."""
        n = len(c)
        centre = c[:, _CENTRES].reshape(n, 2, 1, 2)                    # (frame, gripper, 1, xy)
        centre[:, 0] += self._jaw_a
        pos, holding = c[:, 6::2], c[:, 7::2]                           # (n, gripper)
        half_gap = self.p["jaw_opening"] * (1.0 - np.minimum(np.maximum(pos, 0.0), 1.0)) / 2
        base = centre + np.multiply.outer(half_gap, self._side_t)       # (n, 2, side, xy)
        ends = base[:, :, :, None, :] + self._end_hn                    # (n, 2, side, end, xy)
        state = (pos >= self._closed_at).astype(np.intp)                # 0 open, 1 closed, 2 holding
        state[holding > 0.5] = 2
        return np.concatenate([c[:, 0:6], c[:, 0:6], ends.reshape(n, 16),
                               self._palette[state].reshape(n, 6)], axis=1)

    def messages(self, t: np.ndarray, cols: Mapping[str, np.ndarray]) -> list[tuple[float, bytes]]:
        """[(t_bench, SceneUpdate bytes)] of the rows drawn in this block."""
        if not all(k in cols for k in PLANT_COLUMNS):
            return []
        names = [k for k in SCENE_COLUMNS if k in cols]
        t_drawn, _, data = self.draw(t, np.column_stack([cols[k] for k in names]), self.columns(names))
        return list(zip(t_drawn, data))

    def _drawn(self, t: np.ndarray, m: np.ndarray, plan):
        """(bench times, (n, SCENE_COLUMNS) values) of the rows drawn of a block's rows m (n,
        signals), read by plan (columns()); None when none is drawn."""
        idx = self.pick(t)
        if not len(idx) or plan is None:
            return None
        at, there = plan
        c = m[idx[:, None], at]
        if there is not None:                      # a state column missing: it reads 0
            full = np.zeros((len(idx), len(SCENE_COLUMNS)))
            full[:, there] = c
            c = full
        return t[idx], c

    def draw(self, t: np.ndarray, m: np.ndarray, plan) -> tuple[list, list, list]:
        """The rows drawn of a block's rows m (n, signals), read by plan (columns()): their
        bench times, those as bench_ns, and their SceneUpdate bytes (numpy: the reference for
        records())."""
        drawn = self._drawn(t, m, plan)
        if drawn is None:
            return [], [], []
        t_drawn, c = drawn
        v = self._values(c)
        n, size = len(c), len(self._template)
        buf = np.tile(self._template, (n, 1))
        buf[:, self._bytes_at] = v.view(np.uint8).reshape(n, -1)
        rows = buf.tobytes()
        ns = bench_ns_array(t_drawn).tolist()
        head, out, at, join, varint = self._static + _ENTITIES, [], 0, b"".join, _varint
        for stamp in ns:
            s, n_ = divmod(stamp, 1_000_000_000)
            ts = (b"\x08" + varint(s) if s else b"") + (b"\x10" + varint(n_) if n_ else b"")
            # the entity's length (a Timestamp is < 128 bytes), the rows', its timestamp
            out.append(join((head, varint(size + 2 + len(ts)), rows[at:at + size], _TIMESTAMP,
                             _BYTE[len(ts)], ts)))
            at += size
        return t_drawn.tolist(), ns, out

    def records(self, t: np.ndarray, m: np.ndarray, plan, channel: int, sequence: int,
                log_after: int):
        """draw()'s messages as MCAP Message records on `channel` from `sequence`, made in C
        (firmware/lane/bench_scene.c), log_time each one's bench_ns and never before log_after:
        (records end to end, each one's offset in them, their log times), or None without the
        native library (then draw())."""
        native = _native()
        if native is None:
            return None
        drawn = self._drawn(t, m, plan)
        if drawn is None:
            return b"", [], []
        t_drawn, c = drawn
        stamp = bench_ns_array(t_drawn)
        log = np.maximum.accumulate(np.maximum(stamp, log_after))           # never backwards
        n = len(stamp)
        c = np.ascontiguousarray(c, dtype=np.float64)
        cap = n * (self._record_size + 40)
        out = np.empty(cap, dtype=np.uint8)
        off = np.empty(n, dtype=np.int64)
        size = native(self._c_ptr, c.ctypes.data, stamp.ctypes.data, log.ctypes.data, n, channel,
                      sequence, out.ctypes.data, cap, off.ctypes.data)
        if size < 0:
            raise RuntimeError("bench_scene.c: the records' buffer is too small")
        return out[:size].tobytes(), off.tolist(), log.tolist()

    def _native_params(self) -> None:
        """The constants scene_records reads, kept alive with the Scene."""
        head = np.frombuffer(self._static + _ENTITIES, dtype=np.uint8)
        slot = np.ascontiguousarray(self._bytes_at[::8], dtype=np.int64)
        self._keep = (head, self._template, slot)
        p = self._c = _SceneC()
        p.head, p.tmpl, p.slot = head.ctypes.data, self._template.ctypes.data, slot.ctypes.data
        p.head_len, p.tmpl_len = len(head), len(self._template)
        p.jaw_a[:] = self._jaw_a.tolist()
        for i in range(2):
            p.side_t[i][:] = self._side_t[i].tolist()
            p.end_hn[i][:] = self._end_hn[i].tolist()
        p.jaw_opening, p.closed_at = float(self.p["jaw_opening"]), float(self._closed_at)
        for i in range(3):
            p.palette[i][:] = self._palette[i].tolist()
        self._c_ptr = ctypes.addressof(p)
        self._record_size = 31 + len(head) + len(self._template)


class _SceneC(ctypes.Structure):
    """scene_t of firmware/lane/bench_scene.c."""
    _fields_ = [("head", ctypes.c_void_p), ("tmpl", ctypes.c_void_p), ("slot", ctypes.c_void_p),
                ("head_len", ctypes.c_int64), ("tmpl_len", ctypes.c_int64),
                ("jaw_a", ctypes.c_double * 2), ("side_t", (ctypes.c_double * 2) * 2),
                ("end_hn", (ctypes.c_double * 2) * 2), ("jaw_opening", ctypes.c_double),
                ("closed_at", ctypes.c_double), ("palette", (ctypes.c_double * 3) * 3)]


@functools.cache
def _native():
    """scene_records of the bench's native library (built with the firmware), or None: not
    built, or BENCH_LANE=python (then the numpy path, which gives the same bytes)."""
    if os.environ.get("BENCH_LANE") == "python":
        return None
    try:
        from bench.firmware import firmware_paths
        lib = ctypes.CDLL(str(firmware_paths()["libbench_lane.so"]))
        lib.scene_sizeof.restype = ctypes.c_size_t
        fn = lib.scene_records
    except Exception:  # noqa: BLE001 - no native library (or an older one): draw() makes the same bytes
        return None
    if lib.scene_sizeof() != ctypes.sizeof(_SceneC):
        return None
    fn.restype = ctypes.c_int64
    fn.argtypes = (ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                   ctypes.c_int64, ctypes.c_int64, ctypes.c_int64, ctypes.c_void_p,
                   ctypes.c_int64, ctypes.c_void_p)
    return fn


def log_message(t: float, kind: str, source: str, info) -> bytes:
    """An event as foxglove.Log: its kind and info as the text, the source as the name. `info`
    is the event's info as JSON values (bench.files.to_json_value)."""
    import orjson
    level = LEVELS.get(kind, INFO)
    if kind == "verdict" and info.get("passed") is False:
        level = ERROR
    text = f"{kind}: {orjson.dumps(info).decode()}"
    return (_field(_TIMESTAMP, _timestamp(bench_ns(t))) + _enum(2, level)[0] + _text(3, text)[0]
            + _text(4, source)[0])
