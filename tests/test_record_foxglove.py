"""The archive as Foxglove sees it (bench/record/foxglove.py, docs/recording.md): a lockstep run's
run.mcap decodes with Foxglove's own schemas (foxglove-schemas-protobuf's generated classes, and
the FileDescriptorSet in the file itself) — the robot as foxglove.SceneUpdate on /robot, events as
foxglove.Log on /log; every log_time is bench time and never goes backwards on a channel; the
robot's link endpoints are the plant's joints; the by-column scene bytes are the message the
generated classes build."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader

from bench.record import McapRecorder, open_run
import bench.record.foxglove as FG
import bench.record.schemas as S
import bench.record.foxglove_pb as PB
from bench import drawing as G

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def damper(tmp_path_factory):
    """The damper scenario at sil, lockstep, recorded as bench.run records it."""
    from bench.run import run_scenario
    from bench.scenario import load
    out = tmp_path_factory.mktemp("damper")
    scn = load(REPO / "scenarios" / "damper.toml")
    verdict = run_scenario(scn, "sil", out / "run")
    return out / "run", verdict, scn


def messages(path: Path) -> dict[str, list]:
    """topic -> [(schema, channel, message)] in file order."""
    out: dict[str, list] = {}
    with open(path, "rb") as fh:
        for schema, channel, msg in make_reader(fh).iter_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append((schema, channel, msg))
    return out


def class_from_schema(schema):
    """The message class a viewer builds from the archive's own schema (as Foxglove does)."""
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


def test_robot_and_events_decode_with_foxglove_schemas(damper):
    run, verdict, _ = damper
    msgs = messages(run / "run.mcap")
    robot, log = msgs[FG.ROBOT_TOPIC], msgs[FG.LOG_TOPIC]
    for topic, name, cls in ((FG.ROBOT_TOPIC, "foxglove.SceneUpdate", SceneUpdate),
                             (FG.LOG_TOPIC, "foxglove.Log", Log)):
        schema, channel, msg = msgs[topic][0]
        assert (schema.name, schema.encoding, channel.message_encoding) == (name, "protobuf", "protobuf")
        from_file = class_from_schema(schema).FromString(msg.data)
        assert from_file.SerializeToString(deterministic=True) == \
            cls.FromString(msg.data).SerializeToString(deterministic=True)
    updates = [SceneUpdate.FromString(m.data) for _, _, m in robot]
    assert all([e.id for e in u.entities] == ["line", "robot"] for u in updates)
    assert all(e.frame_id == FG.FRAME_ID for u in updates for e in u.entities)
    r = updates[-1].entities[1]
    assert (len(r.lines), len(r.spheres)) == (3, 3)     # links, A's and B's fingers; 3 joints
    assert [len(ln.points) for ln in r.lines] == [3, 4, 4]
    logs = [Log.FromString(m.data) for _, _, m in log]
    events = open_run(run).record.events()
    assert [ln.message.split(":")[0] for ln in logs] == [e["kind"] for e in events]
    assert [ln.timestamp.ToNanoseconds() for ln in logs] == [FG.bench_ns(e["t"]) for e in events]
    kinds = [e["kind"] for e in events]
    assert kinds[-2:] == ["run_end", "verdict"]
    # the verdict comes after run_end, in bench time too (it was at the last row's, before)
    assert logs[-1].timestamp.ToNanoseconds() >= logs[-2].timestamp.ToNanoseconds()
    assert logs[-1].level == (Log.INFO if verdict.passed else Log.ERROR)
    assert json.loads(logs[-1].message.partition(": ")[2])["passed"] == verdict.passed


def test_log_time_is_bench_time_and_never_goes_back(damper):
    run, verdict, _ = damper
    msgs = messages(run / "run.mcap")
    assert verdict.wall_s < verdict.bench_s / 2     # lockstep: faster than real time
    last = max(m.log_time for ms in msgs.values() for _, _, m in ms)
    first = min(m.log_time for ms in msgs.values() for _, _, m in ms)
    assert first == 0
    assert abs(last - verdict.bench_s * 1e9) < 0.05e9          # bench_s, not wall_s
    for topic, ms in msgs.items():
        t = np.array([m.log_time for _, _, m in ms], dtype=np.int64)
        assert np.all(np.diff(t) >= 0), topic
        assert [m.publish_time for _, _, m in ms] == t.tolist(), topic
    # /robot's log_time is its frame's bench time, the entity's timestamp the same
    for _, _, m in msgs[FG.ROBOT_TOPIC]:
        assert SceneUpdate.FromString(m.data).entities[1].timestamp.ToNanoseconds() == m.log_time
    # the wall clock is kept beside: each JSON message's wall_ns, within the run's wall time
    walls = [S.message_wall_ns(m.data, -1) for topic, ms in msgs.items() if topic not in FG.TOPICS
             for _, _, m in ms]
    assert max(walls) - min(walls) < (verdict.wall_s + 5) * 1e9
    assert min(walls) > 1.6e18      # ns since the Unix epoch (after 2020)


def test_robot_is_the_plant(damper):
    run, verdict, scn = damper
    a = open_run(run).record
    t, cols = a.group("plant")
    ns = [FG.bench_ns(x) for x in t.tolist()]
    updates = [SceneUpdate.FromString(m.data) for _, _, m in messages(run / "run.mcap")[FG.ROBOT_TOPIC]]
    assert len(updates) >= len(t) * FG.SCENE_MAX_HZ / scn.frame_rate - 1
    for u in updates[:: max(1, len(updates) // 7)] + updates[-1:]:
        robot = u.entities[1]
        i = ns.index(robot.timestamp.ToNanoseconds())
        want = [(cols["gripperA_x"][i], cols["gripperA_y"][i]), (cols["elbow_x"][i], cols["elbow_y"][i]),
                (cols["ee_x"][i], cols["ee_y"][i])]
        assert [(p.x, p.z) for p in robot.lines[0].points] == want
        assert all(p.y == 0 for p in robot.lines[0].points)
        assert [(s.pose.position.x, s.pose.position.z) for s in robot.spheres] == want
    # the line and the damper from the scenario's plant parameters
    p = G.plant_parameters(scn.plant_parameters)
    line, damper_box = updates[0].entities[0].lines
    r0, tdir, _ = G.line_axes(p)
    for q in line.points:
        d = np.array([q.x, q.z]) - r0
        assert tdir[0] * d[1] - tdir[1] * d[0] == pytest.approx(0, abs=1e-12)    # on the line
    xs = sorted({q.x for q in damper_box.points})
    assert xs[0] < p["obstacle_x"] < xs[-1]
    # the record's digest is over its frames (bench.loop.record), not the archive's bytes
    assert verdict.extra["record_sha256"] == a.to_run_record().digest()


def _plant_cols(n: int, seed: int = 3) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    cols = {k: rng.normal(size=n) for k in FG.PLANT_COLUMNS}
    cols.update(gripper_pos=rng.uniform(size=n), gripperA_pos=rng.uniform(size=n),
                holding_a=(rng.uniform(size=n) > 0.5) * 1.0, holding_b=(rng.uniform(size=n) > 0.5) * 1.0)
    cols["ee_x"][0] = 0.0     # a zero the template must still carry
    return cols


def test_scene_bytes_are_what_the_generated_classes_build():
    scene = FG.Scene({"line_slope": 0.1})
    n = 40
    t = np.arange(n) * 0.007 + 123.4
    cols = _plant_cols(n)
    out = scene.messages(t, cols)
    drawn = [ti for ti, _ in out]        # rows at least 1/SCENE_MAX_HZ after the last drawn
    assert drawn[0] == t[0] and np.all(np.diff(drawn) >= 1 / FG.SCENE_MAX_HZ - 1e-9)
    assert np.all(np.diff(drawn) < 1 / FG.SCENE_MAX_HZ + 0.007)
    p = scene.p
    ca, cb = G.jaw_centres(cols, p)
    fa, col_a = G.gripper(ca, cols["gripperA_pos"], cols["holding_a"], p, screen=False)
    fb, col_b = G.gripper(cb, cols["gripper_pos"], cols["holding_b"], p, screen=False)
    pts = G.links(cols, screen=False)
    for ti, data in out:
        i = int(np.flatnonzero(t == ti)[0])
        want = SceneUpdate()
        want.entities.add().CopyFrom(PB.static_entity(p))
        want.entities.add().CopyFrom(PB.robot_entity(
            pts[i], pts[i], fa[2 * i:2 * i + 2], fb[2 * i:2 * i + 2], col_a[2 * i] / 255,
            col_b[2 * i] / 255, ti))
        assert SceneUpdate.FromString(data) == want


@pytest.mark.parametrize("names", [FG.SCENE_COLUMNS, FG.PLANT_COLUMNS + ("gripper_pos", "x")])
def test_native_records_are_the_numpy_scenes_bytes(names):
    """firmware/lane/bench_scene.c (the recorder's path) against Scene.draw (numpy), byte for
    byte, framed as the writer frames a message: gaps out of range and NaN, a state at its
    threshold, holding at 0.5, bench time 0 and across whole seconds up to two-byte varints, a
    state column missing; each record's log time never before the one given."""
    from bench.record.mcap_writer import _MSG, OP_MESSAGE, _MSG_FIXED
    assert FG._native() is not None, "the bench's native library (make firmware) is not built"
    n = 400
    cols = _plant_cols(n, seed=5)
    cols["gripperA_pos"][:8] = [-0.5, 1.5, np.nan, 0.0, 1.0, -0.0, np.inf, -np.inf]
    a = FG.Scene({})
    cols["gripper_pos"][8:10] = [a._closed_at, np.nextafter(a._closed_at, 0)]
    cols["holding_b"][10:12] = [0.5, 0.5000001]
    t = np.concatenate([[0.0], np.arange(1, n) * 0.37 + 0.01])
    t[-3:] = [16383.99, 16384.0, 20000.5]
    m = np.column_stack([cols.get(k, np.full(n, 0.25)) for k in names])
    plan = a.columns(list(names))
    b = FG.Scene({})
    for lo, hi in ((0, 150), (150, n)):
        t_drawn, ns, data = a.draw(t[lo:hi], m[lo:hi], plan)
        records, offsets, logs = b.records(t[lo:hi], m[lo:hi], plan, 7, 100 + lo, ns[3])
        want_logs = [max(ns[3], x) for x in ns]
        assert logs == want_logs
        want = b"".join(_MSG.pack(OP_MESSAGE, _MSG_FIXED + len(d), 7, 100 + lo + i, lg, lg) + d
                        for i, (d, lg) in enumerate(zip(data, want_logs)))
        assert records == want
        assert offsets == [0, *np.cumsum([_MSG.size + len(d) for d in data[:-1]]).tolist()]


def test_events_out_of_order_keep_log_time_monotonic(tmp_path):
    """A state change derived at a chunk's end is older than an event written as it came: the
    channel's log_time still never goes back (the event keeps its own time in its payload)."""
    path = tmp_path / "run.mcap"
    rec = McapRecorder(path, {})
    rec.start({"plant": ("x",)}, {}, {})
    rec.event(1.0, "fault_start", {"fault": "kill_firmware"})
    rec.event(0.5, "caught", {})
    rec.close()
    msgs = messages(path)
    for topic in ("/events", FG.LOG_TOPIC):
        assert [m.log_time for _, _, m in msgs[topic]] == [10 ** 9, 10 ** 9], topic
    assert [Log.FromString(m.data).timestamp.ToNanoseconds() for _, _, m in msgs[FG.LOG_TOPIC]] \
        == [10 ** 9, 5 * 10 ** 8]
    assert Log.FromString(msgs[FG.LOG_TOPIC][0][2].data).level == Log.WARNING



def test_the_stored_schemas_are_the_packages():
    """A run takes the schemas from bench/record/foxglove_schemas.py, not from the generated
    classes (no google.protobuf at run time): they are the package's, and the file is what
    `python -m bench.record.foxglove_pb` writes for the installed package."""
    for cls in PB.CLASSES:
        assert FG.schema(cls.DESCRIPTOR.full_name) == PB.schema(cls)
    assert PB.SCHEMAS_FILE.read_text() == PB.schemas_source()


@pytest.mark.parametrize("t, kind, info", [
    (0.0, "caught", {}),
    (2.5, "fault_start", {"fault": "kill_firmware", "x": [1, 2.5, None]}),
    (123.000000001, "verdict", {"passed": False, "reason": "ü"}),
    (7.0, "verdict", {"passed": True}),
    (0.5, "run_failed", {"reason": "recorder failed"}),
    # nanos of each varint length (1 to 5 bytes), seconds of 2 bytes
    (1e-7, "caught", {}), (3.00002, "caught", {}), (0.003, "caught", {}), (200.0505, "caught", {}),
])
def test_log_bytes_are_what_the_generated_classes_build(t, kind, info):
    from bench.files import to_json_value
    data = FG.log_message(t, kind, "loop", to_json_value(info))
    assert data == PB.log(t, kind, "loop", info).SerializeToString()
    assert Log.FromString(data) == PB.log(t, kind, "loop", info)
