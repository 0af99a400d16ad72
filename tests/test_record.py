"""The recorder against a real loop: what it writes reads back exactly (the loop's digest), opens
with the mcap package's own reader (every channel's schema decodes), and exports."""

import csv
import json

import numpy as np
import pytest
from mcap.reader import make_reader

from bench.errors import UserInputError
from bench.record import export, open_archive
from bench.sensors import SensorSuite
from protocols import frames as wire_frames
from tests.record_helpers import batch_rows, file_message, recorded_run


@pytest.mark.parametrize("behaviour,after", [("good", 0), ("duplicate", 40), ("mute", 60),
                                             ("shuffled", 0)])
def test_archive_gives_back_the_loops_record(make_plant, tmp_path, behaviour, after):
    path = tmp_path / "run.mcap"
    r, _ = recorded_run(make_plant, path, behaviour, after)
    a = open_archive(path)
    assert a.complete and a.indexed and a.damage is None
    back = a.to_run_record()
    for g in r.record.groups():
        t0, c0 = r.record.group(g)
        t1, c1 = back.group(g)
        assert np.array_equal(t0, t1), g
        assert list(c0) == list(c1), g
        for n in c0:
            assert np.array_equal(c0[n], c1[n]), f"{g}.{n}"
    assert back.frames() == r.record.frames()
    assert a.frames() == r.record.frames()      # the archive's own frames(), in the record's order
    assert back.events == r.record.events
    assert back.digest() == r.record.digest()
    if behaviour == "mute":
        assert r.lost and back.events[-1]["kind"] == "run_failed"
    if behaviour == "shuffled":   # the archive kept arrival order; the record is rebuilt from it
        t_arrival, _ = a.channel("telemetry.seq")
        assert len(t_arrival) == len(back.group("telemetry")[0]) == 100
        assert np.any(np.diff(t_arrival) < 0)
        _, torque = back.channel("telemetry.ctrl_torque")   # second copies (0.5 N m) never data
        assert not np.any(np.isclose(torque, 0.5)) and r.answers.duplicated == 0
        assert sum(e["kind"] == "state" for e in back.events) >= 5


def test_the_records_frames_are_in_frame_order_not_arrival_order(make_plant, tmp_path):
    """The digest's frame order (bench.loop.schema.frame_key): by bench time, direction, kind;
    the shuffled link delivers telemetry late, so arrival order is not that order."""
    from bench.loop.schema import DIRECTIONS, frame_key
    from protocols import codec
    path = tmp_path / "run.mcap"
    r, _ = recorded_run(make_plant, path, "shuffled", 0)
    for frames in (r.record.frames(), open_archive(path).to_run_record().frames()):
        keys = [frame_key(t, DIRECTIONS[d], codec.decode(wire_frames.unpack(p))[0], 0)[:3]
                for t, d, p in frames]
        assert keys == sorted(keys)
    arrival = [(t, d) for t, _, d, _, _ in open_archive(path).wire()]
    assert arrival != sorted(arrival, key=lambda x: (x[0], DIRECTIONS[x[1]]))


def test_channels_frames_and_metadata(make_plant, tmp_path):
    path = tmp_path / "run.mcap"
    r, _ = recorded_run(make_plant, path, duration=0.5)
    a = open_archive(path)
    assert a.metadata == {"scenario": "test", "seed": "0"}
    t, theta1 = a.channel("plant.theta1")
    t0, theta0 = r.record.channel("plant.theta1")
    assert np.array_equal(t, t0) and np.array_equal(theta1, theta0)
    assert "sensors_si.pot_adc" in a.channels() and a.unit("plant.theta1") == "rad"
    with pytest.raises(KeyError):
        a.channel("plant.no_such")
    # the wire in arrival order: every payload unpacks, directions alternate per frame
    w = a.wire()
    assert len(w) == len(r.record.frames())
    assert all(wire_frames.unpack(p) for *_, p in w)
    walls = [x[1] for x in w]
    assert walls == sorted(walls) and walls[0] > 1e18    # wall-clock ns
    assert a.result["reason"] == "" and a.result["lost"] is False
    assert a.events()[-1]["kind"] == "run_end"


def test_verdict_goes_into_the_archive(make_plant, tmp_path):
    path = tmp_path / "run.mcap"
    v = {"name": "test", "passed": True, "measurements": [{"name": "peak", "value": 1.5}]}
    r, _ = recorded_run(make_plant, path, duration=0.2, verdict=v, close_on_end=False)
    a = open_archive(path)
    assert a.complete and a.verdict["passed"] is True
    assert a.verdict["measurements"] == v["measurements"]
    assert [e["kind"] for e in a.events()][-2:] == ["run_end", "verdict"]
    assert a.to_run_record().digest() == r.record.digest()


def test_sensors_si_is_the_suites_scale_of_the_counts(make_plant, tmp_path):
    """sensors_si is derived on reading, from the counts and the layout's scales (the archive
    holds no /sensors_si); an archive that has the topic (written before) is read from it."""
    path = tmp_path / "run.mcap"
    recorded_run(make_plant, path, duration=0.3)
    a = open_archive(path)
    scales = SensorSuite().scales
    assert set(a.group_names("sensors_si")) == set(a.group_names("sensors")) & set(scales)
    for n in a.group_names("sensors_si"):
        _, counts = a.channel(f"sensors.{n}")
        t, si = a.channel(f"sensors_si.{n}")
        assert np.array_equal(si, scales[n].to_si(counts)), n
        assert np.array_equal(t, a.channel(f"sensors.{n}")[0])
        assert a.unit(f"sensors_si.{n}") == scales[n].unit
    assert np.array_equal(a.log_times("sensors_si"), a.log_times("sensors"))
    # an archive with its own /sensors_si (as written before): its topic's values, not derived
    from bench.record.mcap_writer import Writer
    import bench.record.schemas as S
    old = tmp_path / "old.mcap"
    with open(old, "wb") as fh:
        w = Writer(fh)
        w.start("brachiator-bench", "test")
        w.add_metadata("bench.layout", {"scales": json.dumps({"pot_adc": {
            "lsb": 2.0, "zero": 1, "si_zero": 0.0, "unit": "rad"}})})
        sid = w.register_schema(S.ROWS, S.BATCH_ENCODING, S.BATCHES_FDS)
        for topic, values in (("/sensors", [[10.0]]), ("/sensors_si", [[-7.5]])):
            cid = w.register_channel(topic, S.BATCH_ENCODING, sid,
                                     {"signals": '["pot_adc"]', "units": '{"pot_adc": "rad"}'})
            w.add_message(cid, 0, S.encode_rows(("pot_adc",), np.array([0.0]),
                                                np.array(values)), 0, 1)
        w.finish()
    b = open_archive(old)
    assert b.channel("sensors_si.pot_adc")[1].tolist() == [-7.5]
    assert b.channel("sensors.pot_adc")[1].tolist() == [10.0]


def test_every_channel_decodes_with_the_mcap_package(make_plant, tmp_path):
    path = tmp_path / "run.mcap"
    r, _ = recorded_run(make_plant, path, duration=0.5)
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes
        topics = {c.topic for c in summary.channels.values()}
        assert topics == {"/plant", "/sensors", "/actuators", "/telemetry",
                          "/wire", "/events", "/robot", "/log"}
        counts = dict.fromkeys(topics, 0)
        decoded: dict[str, list] = {}
        for schema, channel, msg in reader.iter_messages():
            if channel.topic in ("/robot", "/log"):     # Foxglove's protobuf: test_record_foxglove
                counts[channel.topic] += 1
                continue
            d = file_message(schema, channel, msg.data)   # the file's own schema, nothing else
            decoded.setdefault(channel.topic, []).append(d)
            counts[channel.topic] += batch_rows(d)      # a batch of rows (events: one each)
        assert all(counts.values()), counts
        assert counts["/plant"] == r.frames
        names = {m.name for m in reader.iter_metadata()}
    assert {"bench.run", "bench.layout", "bench.result"} <= names
    # a column is its float64 values, exactly; the wire's bytes are its frames, concatenated
    t0, theta0 = r.record.channel("plant.theta1")
    theta = np.concatenate([np.array(b.values).reshape(len(b.signals), b.rows)[
        list(b.signals).index("theta1")] for b in decoded["/plant"]])
    assert np.array_equal(theta, theta0)
    wire = decoded["/wire"]
    blob = b"".join(w.payload for w in wire)
    lengths = np.concatenate([np.array(w.length, dtype=np.int64) for w in wire])
    cuts = np.concatenate([[0], np.cumsum(lengths)]).astype(int)
    payloads = [blob[cuts[i]:cuts[i + 1]] for i in range(len(lengths))]
    assert sorted(payloads) == sorted(p for _, _, p in r.record.frames())


def test_nonfinite_values_round_trip(tmp_path):
    from bench.record import McapRecorder
    path = tmp_path / "nf.mcap"
    rec = McapRecorder(path, {})
    rec.start({"plant": ("a", "b", "c")}, {}, {})
    rows = [[1.0, float("nan"), float("inf")], [-float("inf"), 2.5, 1e308 * 10], [0.1, 0.2, 0.3]]
    for i, row in enumerate(rows):
        rec.row("plant", i * 0.01, row)
    rec.close()
    a = open_archive(path)
    _, cols = a.group("plant")
    got = np.column_stack([cols["a"], cols["b"], cols["c"]])
    assert np.array_equal(got, np.array(rows), equal_nan=True)
    with open(path, "rb") as fh:      # the same through the file's own schema, for other readers
        for schema, channel, m in make_reader(fh).iter_messages(topics=["/plant"]):
            b = file_message(schema, channel, m.data)
            got = np.array(b.values).reshape(len(b.signals), b.rows).T
            assert np.array_equal(got, np.array(rows), equal_nan=True)


def test_export_csv_and_parquet_give_the_channels(make_plant, tmp_path):
    import pyarrow.parquet as pq
    path = tmp_path / "run.mcap"
    recorded_run(make_plant, path, duration=0.3)
    a = open_archive(path)
    t, cols = a.group("plant")
    export(path, "plant", tmp_path / "plant.csv")
    with open(tmp_path / "plant.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["t", *cols]
    flags = {"true": "1", "false": "0"}          # the FMU's Boolean outputs are booleans
    data = np.array([[flags.get(c, c) for c in r] for r in rows[1:]], dtype=float)
    assert np.array_equal(data[:, 0], t)
    assert np.array_equal(data[:, 1:], np.column_stack(list(cols.values())))
    export(path, "plant", tmp_path / "plant.parquet")
    tab = pq.read_table(tmp_path / "plant.parquet")
    assert tab.column_names == ["t", *cols]
    assert np.array_equal(tab.column("t").to_numpy(), t)
    for n, v in cols.items():
        assert np.array_equal(tab.column(n).to_numpy(), v), n
    assert tab.schema.field("theta1").metadata[b"unit"] == b"rad"


def test_export_refuses_bad_requests(make_plant, tmp_path):
    path = tmp_path / "run.mcap"
    recorded_run(make_plant, path, duration=0.1)
    with pytest.raises(UserInputError, match="not a channel group"):
        export(path, "plants", tmp_path / "x.csv")
    with pytest.raises(UserInputError, match=".csv or .parquet"):
        export(path, "plant", tmp_path / "x.xlsx")
    odd = tmp_path / "archive.parquet"          # an archive under a table's name
    odd.write_bytes(path.read_bytes())
    with pytest.raises(UserInputError, match="is an input"):
        export(odd, "plant", odd)
    assert odd.read_bytes() == path.read_bytes()


def test_recorded_damper_run_opens_with_the_mcap_reader(tmp_path, fmu3_path):
    """The issue's check: the damper scenario against the reference firmware (sil rung),
    recorded live; the mcap package decodes every channel; the record comes back exactly."""
    from bench.loop.engine import Loop, LoopConfig
    from bench.loop.plant_side import PlantSide
    from bench.loop.rungs import open_rung
    from bench.firmware.settings import firmware_config
    from bench.plant import Plant
    from bench.record import McapRecorder
    from bench.scenario.builtin import load_scenario
    scn = load_scenario("damper", [], None, None)
    plant = Plant(fmu3_path, step=scn.plant_step, parameters=scn.plant_parameters,
                  inputs={"gripper_cmd": True})
    suite = scn.sensor_suite()
    path = tmp_path / "run.mcap"
    rec = McapRecorder(path, {"scenario": scn.name, "seed": scn.seed}, scales=suite.scales)
    link = open_rung("sil", firmware_config(scn.firmware), tmp_path, [])
    try:
        r = Loop(PlantSide(plant, suite, 1.0 / scn.frame_rate), link,
                 LoopConfig(frame_rate=scn.frame_rate, duration=scn.duration),
                 listeners=[rec]).run()
    finally:
        link.close()
        plant.close()
    assert r.frames > 0
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        seen = set()
        for schema, channel, msg in reader.iter_messages():
            if channel.topic in ("/robot", "/log"):     # test_record_foxglove
                continue
            file_message(schema, channel, msg.data)
            seen.add(channel.topic)
    assert {"/plant", "/sensors", "/actuators", "/telemetry", "/wire"} <= seen
    a = open_archive(path)
    assert a.metadata["scenario"] == "damper"
    assert a.to_run_record().digest() == r.record.digest()


def test_a_row_of_another_width_is_refused_not_misaligned(tmp_path):
    """A chunk's rows are read in one pass: rows whose widths differ but add up to the right
    count of values are refused (ValueError), never shifted into each other's columns."""
    from bench.record import McapRecorder
    rec = McapRecorder(tmp_path / "run.mcap", {})
    rec.start({"plant": ("x",), "telemetry": ("a", "b")}, {}, {})
    rec.row("telemetry", 0.0, (1.0,))              # one value short ...
    rec.row("telemetry", 0.01, (2.0, 3.0, 4.0))    # ... one too many: 4 values for 2 rows
    with pytest.raises(ValueError):
        rec.flush()
    with pytest.raises(ValueError):     # (and at close: the rows are still held)
        rec.close()


def test_a_recorder_closed_before_it_started_leaves_a_whole_empty_archive(tmp_path):
    """The fixed channels are made at start (which a lane run makes while its first block
    runs): a recorder closed before any start still leaves a whole archive, with its metadata
    and channels, that every MCAP reader opens."""
    from bench.record import McapRecorder
    McapRecorder(tmp_path / "run.mcap", {"scenario": "damper"}).close()
    a = open_archive(tmp_path / "run.mcap")
    assert a.complete and a.metadata == {"scenario": "damper"}
    with open(tmp_path / "run.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    assert {c.topic for c in summary.channels.values()} >= {"/wire", "/events", "/robot", "/log"}


def test_a_recorder_not_yet_started_has_its_header_and_metadata_on_disk(tmp_path):
    """Made before the run (its start waits for the lane's first block, after the handshake,
    which can take a slow firmware seconds): the header and the run's metadata are on disk at
    once, so an archive cut there still says whose run it was."""
    from bench.record import McapRecorder
    rec = McapRecorder(tmp_path / "run.mcap", {"scenario": "damper", "rung": "process"})
    a = open_archive(tmp_path / "run.mcap")      # (as a SIGKILL would leave it)
    assert not a.complete and a.metadata == {"scenario": "damper", "rung": "process"}
    rec.close()


def test_the_batch_schema_is_its_proto():
    """BATCHES_FDS (stored bytes: a run never imports google.protobuf) is the FileDescriptorSet
    google.protobuf builds for the proto docs/recording.md and bench.record.schemas describe."""
    from google.protobuf import descriptor_pb2 as D
    from bench.record import schemas as S
    F = D.FieldDescriptorProto
    f = D.FileDescriptorProto(name="bench/record/batches.proto", package="bench", syntax="proto3")
    for name, fields in (("Rows", [("rows", 1, F.TYPE_UINT32, 0), ("t_bench", 2, F.TYPE_DOUBLE, 1),
                                   ("signals", 3, F.TYPE_STRING, 1), ("values", 4, F.TYPE_DOUBLE, 1),
                                   ("wall_ns", 15, F.TYPE_INT64, 0)]),
                         ("WireFrames", [("rows", 1, F.TYPE_UINT32, 0), ("t_bench", 2, F.TYPE_DOUBLE, 1),
                                         ("direction", 3, F.TYPE_BYTES, 0), ("kind", 4, F.TYPE_STRING, 1),
                                         ("length", 5, F.TYPE_FIXED32, 1), ("payload", 6, F.TYPE_BYTES, 0),
                                         ("wall_ns", 15, F.TYPE_INT64, 0)])):
        m = f.message_type.add(name=name)
        for fname, number, kind, repeated in fields:
            head, _, rest = fname.partition("_")
            m.field.add(name=fname, number=number, type=kind, json_name=head + rest.title(),
                        label=F.LABEL_REPEATED if repeated else F.LABEL_OPTIONAL)
    assert S.BATCHES_FDS == D.FileDescriptorSet(file=[f]).SerializeToString(deterministic=True)


def test_batches_of_every_form_decode_alike():
    """A batch reads the same as protobuf (written now) and as the JSON of archives before;
    a cut-short protobuf batch is a ValueError (the reader's 'damaged'), not a wrong read."""
    from bench.record import schemas as S
    names = ("a", "b", "c")
    t = np.arange(4) * 0.25
    m = np.array([[1.0, np.nan, np.inf], [-np.inf, 2.5, -0.0], [3, 4, 5], [6, 7, 8]])
    for enc in (S.encode_rows, S.json_rows):
        data = enc(names, t, m, 123)
        got_t, got_m = S.decode_rows(data, names)
        assert np.array_equal(got_t, t) and np.array_equal(got_m, m, equal_nan=True)
        assert np.array_equal(np.signbit(got_m), np.signbit(m))
        assert S.message_wall_ns(data, 7) == 123
    frames = ([0.0, 0.0, 0.01], [0, 1, 1], ["sensors", "actuators", "telemetry"],
              [b"\x01\x02", b"", b"\xff" * 300])
    for enc in (S.encode_wire, S.json_wire):
        assert S.decode_wire(enc(*frames, 5)) == [
            (0.0, "to_firmware", "sensors", b"\x01\x02"), (0.0, "from_firmware", "actuators", b""),
            (0.01, "from_firmware", "telemetry", b"\xff" * 300)]
    data = S.encode_rows(names, t, m, 123)
    for cut in (len(data) - 1, len(data) // 2, 3):
        with pytest.raises(ValueError):
            S.decode_rows(data[:cut], names)
    with pytest.raises(ValueError):
        S.decode_wire(S.encode_wire(*frames, 5)[:-40])
