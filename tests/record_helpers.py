"""Shared by the recorder's tests: a real short loop with an McapRecorder, and a small JSON
Schema checker for the subset the archive's schemas use (type, enum, properties, required,
additionalProperties), so 'every channel's schema decodes' needs no extra package."""

from __future__ import annotations

import functools
import json

from bench.loop.engine import Loop, LoopConfig
from bench.loop.links import TransportLink
from bench.loop.plant_side import PlantSide
from bench.record import McapRecorder
from bench.sensors.suite import SensorSuite
from bench.transports.inproc import inproc_pair
from tests.loop_firmware import PyFirmware


class ShuffledTelemetry:
    """A firmware-side transport that sends telemetry the way a real link may deliver it:
    every 5th frame twice (the second copy different), every 7th one frame late, and the
    state machine changing state every 10 frames."""

    def __init__(self, inner):
        self.inner, self.n, self.held = inner, 0, None

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def send(self, kind, msgs):
        from protocols import codec
        if kind != "telemetry":
            return self.inner.send(kind, msgs)
        _, v = codec.decode(msgs)
        v = {k: x for k, x in v.items() if k != "message"}
        v["fsm_state"] = 3 + (int(v["seq"]) // 10) % 3
        self.n += 1
        if self.n % 7 == 0:
            self.held = codec.encode("telemetry", v)
            return None
        self.inner.send("telemetry", codec.encode("telemetry", v))
        if self.n % 5 == 0:
            self.inner.send("telemetry", codec.encode("telemetry", {**v, "ctrl_torque": 0.5}))
        if self.held is not None:
            self.inner.send("telemetry", self.held)
            self.held = None
        return None


def recorded_run(make_plant, path, behaviour="good", after=0, duration=1.0, seed=0, duty=0.2,
                 frame_rate=100.0, verdict=None, **rec_kw):
    plant = make_plant(parameters={"theta1_0": 0.3}, step=min(1e-3, 1.0 / frame_rate))
    tolerate = behaviour in ("duplicate", "shuffled")   # the archive of a tolerated abuse
    bench_end, fw_end = inproc_pair()
    if behaviour == "shuffled":
        fw_end, behaviour = ShuffledTelemetry(fw_end), "good"
    fw = PyFirmware(fw_end, behaviour, after, duty)
    fw.start()
    rec = McapRecorder(path, {"scenario": "test", "seed": seed}, **rec_kw)
    cfg = LoopConfig(frame_rate=frame_rate, duration=duration, answer_timeout=0.3,
                     handshake_timeout=1.0, allow_duplicates=tolerate)
    with TransportLink("inproc", bench_end) as link:
        result = Loop(PlantSide(plant, SensorSuite(seed=seed), 1.0 / frame_rate), link, cfg,
                      listeners=[rec]).run()
    if verdict is not None:
        rec.verdict(verdict)
    rec.close()
    fw.stopped.set()
    fw.join(2)
    return result, rec


_TYPES = {"number": (int, float), "string": str, "object": dict, "boolean": bool,
          "array": list, "integer": int}


def check_json_schema(value, schema, where="$"):
    """Raise AssertionError where `value` breaks `schema` (the subset the archive uses)."""
    if "enum" in schema:
        assert value in schema["enum"], f"{where}: {value!r} not in {schema['enum']}"
    if "type" in schema:
        ok = isinstance(value, _TYPES[schema["type"]]) and not (
            schema["type"] == "number" and isinstance(value, bool))
        assert ok, f"{where}: {value!r} is not {schema['type']}"
    if isinstance(value, dict):
        props = schema.get("properties", {})
        for k in schema.get("required", []):
            assert k in value, f"{where}: {k} missing"
        for k, v in value.items():
            if k in props:
                check_json_schema(v, props[k], f"{where}.{k}")
            else:
                extra = schema.get("additionalProperties", True)
                assert extra is not False, f"{where}: unexpected {k}"
                if isinstance(extra, dict):
                    check_json_schema(v, extra, f"{where}.{k}")


def load_schema(schema_record):
    assert schema_record.encoding == "jsonschema"
    return json.loads(schema_record.data)


@functools.lru_cache(maxsize=16)
def _pb_class(name: str, fds: bytes):
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    pool = descriptor_pool.DescriptorPool()
    for f in descriptor_pb2.FileDescriptorSet.FromString(fds).file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


def file_message(schema_record, channel, data):
    """A message decoded with nothing but the schema in the file, as any MCAP tool (Foxglove
    too) would: JSON checked against its JSON Schema (a dict), protobuf parsed by the class
    its FileDescriptorSet defines (google.protobuf's; a message object)."""
    if schema_record.encoding == "jsonschema":
        assert channel.message_encoding == "json"
        d = json.loads(data)
        check_json_schema(d, load_schema(schema_record), channel.topic)
        return d
    assert schema_record.encoding == channel.message_encoding == "protobuf", channel.topic
    return _pb_class(schema_record.name, bytes(schema_record.data)).FromString(data)


def batch_rows(d) -> int:
    """Rows in a decoded message: a batch's count (protobuf or JSON), 1 for an event."""
    return d.get("rows", 1) if isinstance(d, dict) else d.rows
