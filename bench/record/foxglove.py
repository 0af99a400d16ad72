"""The run as Foxglove shows it: the robot as foxglove.SceneUpdate on /robot, events as
foxglove.Log on /log (protobuf; schemas from the pinned foxglove-schemas-protobuf package).

The scene is in the plant's plane, mapped into Foxglove's 3-D frame `plane` as (x, 0, y): the
plant's y (up) is Foxglove's z (up), so the view from -y shows the robot as the dashboard does.
Geometry comes from dashboards.geometry (one source: links, jaw centres, gripper fingers, the line
and the damper from the plant parameters).

Each /robot message holds two entities: `line` (the conductor and the damper, the same in every
message so a seek finds them) and `robot` (the links as a line strip, the joints as spheres, each
gripper's two fingers as a line list coloured by its state). The robot entity's bytes are made
by column for a whole chunk: a template serialised once by the generated classes, with sentinel
doubles where the positions and colours go (protobuf doubles are fixed 8 bytes), is tiled and
the chunk's values written in at those offsets; only the timestamp (varints) is framed per
message. tests/test_record_foxglove.py checks the bytes parse to the message the generated
classes build from the same values.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np
from google.protobuf import descriptor_pb2
from google.protobuf.timestamp_pb2 import Timestamp
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

ROBOT_TOPIC = "/robot"
LOG_TOPIC = "/log"
TOPICS = (ROBOT_TOPIC, LOG_TOPIC)
FRAME_ID = "plane"
SCHEMA_ENCODING = "protobuf"
MESSAGE_ENCODING = "protobuf"
SCENE_MAX_HZ = 50.0      # the robot drawn at most 50 times a second of bench time (a view needs no more)
PLANT_COLUMNS = ("gripperA_x", "gripperA_y", "elbow_x", "elbow_y", "ee_x", "ee_y")
STATE_COLUMNS = ("gripperA_pos", "holding_a", "gripper_pos", "holding_b")    # the fingers' gap, colour
LINK_WIDTH, JOINT_SIZE, FINGER_WIDTH, LINE_WIDTH = 0.036, 0.06, 0.016, 0.012
LEVELS = {"run_failed": Log.ERROR, "fault_start": Log.WARNING, "fault_end": Log.WARNING}


def schema(message_class) -> tuple[str, bytes]:
    """(name, FileDescriptorSet bytes) of a generated class: its .proto file and every file it
    imports, as MCAP's protobuf schema encoding wants them."""
    fds = descriptor_pb2.FileDescriptorSet()
    seen: set[str] = set()

    def add(fd):
        if fd.name in seen:
            return
        seen.add(fd.name)
        for dep in fd.dependencies:
            add(dep)
        fd.CopyToProto(fds.file.add())

    add(message_class.DESCRIPTOR.file)
    return message_class.DESCRIPTOR.full_name, fds.SerializeToString()


def bench_ns(t: float) -> int:
    return max(0, int(round(t * 1e9)))


def _colour(rgb, a: float = 1.0) -> Color:
    return Color(r=rgb[0] / 255, g=rgb[1] / 255, b=rgb[2] / 255, a=a)


def _xz(line: LinePrimitive, pts: np.ndarray) -> None:
    for x, y in np.asarray(pts, dtype=np.float64).reshape(-1, 2).tolist():
        line.points.add(x=x, z=y)


def _timestamp(t: float) -> Timestamp:
    s, n = divmod(bench_ns(t), 1_000_000_000)
    return Timestamp(seconds=s, nanos=n)


def _varint(n: int) -> bytes:
    if n < 0x80:
        return bytes((n,))
    out = bytearray()
    while n > 0x7F:
        out.append((n & 0x7F) | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


def _field(tag: bytes, payload: bytes) -> bytes:
    """A length-delimited protobuf field (wire type 2, tag given): a sub-message."""
    return tag + _varint(len(payload)) + payload


_ENTITIES = _varint(SceneUpdate.DESCRIPTOR.fields_by_name["entities"].number << 3 | 2)    # tags
_TIMESTAMP = _varint(SceneEntity.DESCRIPTOR.fields_by_name["timestamp"].number << 3 | 2)


def robot_entity(pts: np.ndarray, joints: np.ndarray, fingers_a: np.ndarray, fingers_b: np.ndarray,
                 colour_a, colour_b, t: float | None = None) -> SceneEntity:
    """The robot of one frame, by the generated classes: pts/joints (3, 2) plant x, y; fingers
    (4, 2) (two strips); colours 0..1 floats (r, g, b)."""
    from dashboards import layout as L
    e = SceneEntity(id="robot", frame_id=FRAME_ID)
    if t is not None:
        e.timestamp.CopyFrom(_timestamp(t))
    links = e.lines.add(type=LinePrimitive.LINE_STRIP, thickness=LINK_WIDTH, color=_colour(L.LINK_COLOUR))
    links.pose.orientation.w = 1.0
    _xz(links, pts)
    for x, y in np.asarray(joints, dtype=np.float64).tolist():
        s = e.spheres.add(color=_colour(L.JOINT_COLOUR))
        s.pose.position.x, s.pose.position.z, s.pose.orientation.w = x, y, 1.0
        s.size.x = s.size.y = s.size.z = JOINT_SIZE
    for fingers, (r, g, b) in ((fingers_a, colour_a), (fingers_b, colour_b)):
        ln = e.lines.add(type=LinePrimitive.LINE_LIST, thickness=FINGER_WIDTH,
                         color=Color(r=r, g=g, b=b, a=1.0))
        ln.pose.orientation.w = 1.0
        _xz(ln, fingers)
    return e


def static_entity(p: Mapping[str, float]) -> SceneEntity:
    """The conductor and the damper, from the plant parameters (dashboards.geometry)."""
    from dashboards import geometry as G
    from dashboards import layout as L
    scene = G.static_scene(p, screen=False)
    e = SceneEntity(id="line", frame_id=FRAME_ID)
    for name, colour in (("line", L.LINE_COLOUR), ("damper", L.DAMPER_COLOUR)):
        if name in scene:
            ln = e.lines.add(type=LinePrimitive.LINE_STRIP, thickness=LINE_WIDTH, color=_colour(colour))
            ln.pose.orientation.w = 1.0
            _xz(ln, scene[name])
    return e


# The robot's varying values, in template order: links (3 points), joints (3), fingers of A and
# B (4 points each) as x, y pairs; then A's and B's colour (r, g, b).
N_POINTS = 3 + 3 + 4 + 4
N_VALUES = 2 * N_POINTS + 6


def _template() -> tuple[np.ndarray, np.ndarray]:
    """(the robot entity's bytes without its timestamp, the byte offset of each value)."""
    sentinel = 1.0e6 + np.arange(N_VALUES) + 0.5     # distinct, non-zero: each is serialised
    xy = sentinel[:2 * N_POINTS].reshape(N_POINTS, 2)
    c = sentinel[2 * N_POINTS:]
    data = robot_entity(xy[0:3], xy[3:6], xy[6:10], xy[10:14], c[0:3], c[3:6]).SerializeToString()
    offsets = []
    for v in sentinel:
        pattern = np.float64(v).astype("<f8").tobytes()
        at = data.find(pattern)
        if at < 0 or data.find(pattern, at + 1) >= 0:
            raise AssertionError(f"the scene template holds {v} not exactly once")
        offsets.append(at)
    return np.frombuffer(data, dtype=np.uint8), np.array(offsets)


class Scene:
    """The /robot messages of a block of plant rows (SceneUpdate bytes, one per frame drawn)."""

    def __init__(self, parameters: Mapping[str, float]):
        from dashboards import geometry as G
        self.p = G.plant_parameters(parameters)
        self._static = _field(_ENTITIES, static_entity(self.p).SerializeToString())
        self._template, self._offsets = _template()
        self._next_t = -np.inf

    def pick(self, t: np.ndarray) -> np.ndarray:
        """Indexes of the rows drawn: every frame, at most SCENE_MAX_HZ of bench time."""
        keep, nxt, step = [], self._next_t, 1.0 / SCENE_MAX_HZ - 1e-9
        for i, ti in enumerate(t.tolist()):
            if ti >= nxt:
                keep.append(i)
                nxt = ti + step
        self._next_t = nxt
        return np.array(keep, dtype=np.intp)

    def values(self, cols: Mapping[str, np.ndarray]) -> np.ndarray:
        """(n, N_VALUES) in template order, from plant columns (dashboards.geometry)."""
        from dashboards import geometry as G
        p, n = self.p, len(cols["ee_x"])
        zeros = np.zeros(n)
        pts = G.links(cols, screen=False)                               # (n, 3, 2)
        ca, cb = G.jaw_centres(cols, p)
        fa, col_a = G.gripper(ca, cols.get("gripperA_pos", zeros), cols.get("holding_a", zeros),
                              p, screen=False)
        fb, col_b = G.gripper(cb, cols.get("gripper_pos", zeros), cols.get("holding_b", zeros),
                              p, screen=False)
        xy = np.concatenate([pts, pts, fa.reshape(n, 4, 2), fb.reshape(n, 4, 2)], axis=1)
        return np.column_stack([xy.reshape(n, -1), col_a[::2] / 255.0, col_b[::2] / 255.0])

    def messages(self, t: np.ndarray, cols: Mapping[str, np.ndarray]) -> list[tuple[float, bytes]]:
        """[(t_bench, SceneUpdate bytes)] of the rows drawn in this block."""
        idx = self.pick(t)
        if not len(idx) or not all(k in cols for k in PLANT_COLUMNS):
            return []
        v = self.values({k: cols[k][idx] for k in (*PLANT_COLUMNS, *STATE_COLUMNS) if k in cols})
        buf = np.repeat(self._template[None, :], len(idx), axis=0)
        raw = np.ascontiguousarray(v, dtype="<f8").view(np.uint8).reshape(len(idx), N_VALUES, 8)
        for j, at in enumerate(self._offsets.tolist()):
            buf[:, at:at + 8] = raw[:, j]
        blob, size, out = buf.tobytes(), buf.shape[1], []
        for i, ti in enumerate(t[idx].tolist()):
            entity = blob[i * size:(i + 1) * size] + _field(_TIMESTAMP, _timestamp(ti).SerializeToString())
            out.append((ti, self._static + _field(_ENTITIES, entity)))
        return out


def log_message(t: float, kind: str, source: str, info: Mapping) -> bytes:
    """An event as foxglove.Log: its kind and info as the text, the source as the name."""
    import orjson

    from bench.files import to_json_value
    level = LEVELS.get(kind, Log.INFO)
    if kind == "verdict" and info.get("passed") is False:
        level = Log.ERROR
    text = f"{kind}: {orjson.dumps(to_json_value(dict(info))).decode()}"
    return Log(timestamp=_timestamp(t), level=level, message=text, name=source).SerializeToString()
