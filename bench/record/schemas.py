"""What goes into an archive: topics, their JSON Schemas, and the bytes of each message.

Encoding: JSON messages described by JSON Schema (MCAP schema encoding "jsonschema", message
encoding "json"), so any MCAP tool reads the file with nothing but the schemas in it.

Messages are **batches, by column**: one message per group per chunk holds that chunk's rows,
by column, as float64 (little-endian) in base64, so a value reads back bit for bit (NaN and
infinities included: JSON's numbers have neither) and a frame costs a few list appends, not a
float-to-text conversion per value. A group message is {"rows": n, "t_bench": <base64 of n
values>, "signals": [names], "values": <base64 of the columns one after another, n values each>};
the group's signals and units are also in its schema ("x-bench-signals"). The wire's batch carries each
frame's bench time, direction (0 to_firmware, 1 from_firmware) and byte length as columns, its
kind as a list of names, and the frames' bytes (protocols.frames.pack form) concatenated, in
base64. Events stay one message each (a handful a run). JSON text is written by orjson.
Every message's `wall_ns` is the wall clock (ns since the Unix epoch) when it was written: its
MCAP log_time is bench time (bench.record.recorder).

Archives written before batching (one message per row, values as JSON numbers; one per wire
frame) read too: decode_rows / decode_wire take both.
"""

from __future__ import annotations

import base64
import binascii
import functools
import math

import numpy as np
import orjson

SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "json"
WIRE_TOPIC = "/wire"
EVENTS_TOPIC = "/events"
SI_SUFFIX = "_si"     # the sensors group in SI: topic /sensors_si, channels "sensors_si.<signal>"
F64 = np.dtype("<f8")
U32 = np.dtype("<u4")
DIRECTION_NAMES = ("to_firmware", "from_firmware")   # bench.loop.schema.DIRECTIONS' codes


def group_topic(group: str) -> str:
    return f"/{group}"


def topic_group(topic: str) -> str:
    return topic[1:] if topic.startswith("/") else topic


def _dumps(obj) -> bytes:
    return orjson.dumps(obj)


WALL = {"type": "integer", "description": "the wall clock when written, ns since the Unix epoch "
                                        "(the message's log_time is bench time)"}


def _column(description: str) -> dict:
    return {"type": "string", "contentEncoding": "base64",
            "description": f"{description}; float64 little-endian, one per row"}


def group_schema(group: str, names, units: dict[str, str]) -> bytes:
    return _dumps({
        "title": f"bench.{group}", "type": "object",
        "properties": {
            "rows": {"type": "integer", "description": "rows in this batch"},
            "t_bench": _column("bench time, s"),
            "signals": {"type": "array", "items": {"type": "string"},
                        "description": "the columns of values, in order"},
            "values": {"type": "string", "contentEncoding": "base64",
                       "description": "float64 little-endian: each signal's column of rows "
                                      "values, one signal after another"},
            "wall_ns": WALL},
        "required": ["rows", "t_bench", "signals", "values"], "additionalProperties": False,
        "x-bench-signals": [{"name": n, "unit": units.get(f"{group}.{n}", "")} for n in names]})


def schema_signals(schema: dict) -> tuple[str, ...]:
    """A group's signal names, in order, from its JSON Schema (either layout)."""
    if "x-bench-signals" in schema:
        return tuple(s["name"] for s in schema["x-bench-signals"])
    return tuple(n for n in schema.get("properties", {}) if n not in ("t_bench", "nonfinite"))


def schema_unit(schema: dict, name: str) -> str:
    if "x-bench-signals" in schema:
        return next(s.get("unit", "") for s in schema["x-bench-signals"] if s["name"] == name)
    return schema["properties"][name].get("description", "")


WIRE_SCHEMA = _dumps({
    "title": "bench.wire_frames", "type": "object",
    "properties": {
        "rows": {"type": "integer", "description": "frames in this batch"},
        "t_bench": _column("bench time of each frame, s"),
        "direction": {"type": "string", "contentEncoding": "base64",
                      "description": "uint8 per frame: 0 to_firmware, 1 from_firmware"},
        "kind": {"type": "array", "items": {"type": "string"},
                 "description": "sensors | actuators | telemetry | control, per frame"},
        "length": {"type": "string", "contentEncoding": "base64",
                   "description": "uint32 little-endian per frame: its byte count in payload"},
        "payload": {"type": "string", "contentEncoding": "base64",
                    "description": "the frames' protocols.frames.pack bytes, concatenated"},
        "wall_ns": WALL,
    },
    "required": ["rows", "t_bench", "direction", "kind", "length", "payload"],
    "additionalProperties": False})

EVENT_SCHEMA = _dumps({
    "title": "bench.event", "type": "object",
    "properties": {
        "t_bench": {"type": "number", "description": "bench time, s"},
        "kind": {"type": "string"},
        "source": {"enum": ["loop", "recorder"],
                   "description": "loop: the loop's own event (in its record); recorder: added here"},
        "info": {"type": "object"},
        "wall_ns": WALL,
    },
    "required": ["t_bench", "kind", "source", "info"], "additionalProperties": False})


def _unb64(text: str, dtype, n: int) -> np.ndarray:
    a = np.frombuffer(base64.b64decode(text, validate=True), dtype=dtype)
    if len(a) != n:
        raise ValueError(f"{len(a)} values where the batch declares {n}")
    return a


def _wall(d: dict, wall_ns: int | None) -> dict:
    if wall_ns is not None:
        d["wall_ns"] = int(wall_ns)
    return d


def wall_ns(d: dict, log_time: int) -> int:
    """A decoded message's wall clock: its wall_ns, or (archives before bench-time log_time)
    its log_time."""
    return int(d.get("wall_ns", log_time))


def _b64_of(a: np.ndarray) -> bytes:
    """The base64 text of an array's bytes (as its JSON string's content)."""
    return binascii.b2a_base64(a.reshape(-1).view(np.uint8), newline=False)


def _json_tail(wall_ns: int | None) -> bytes:
    return b"}" if wall_ns is None else b',"wall_ns":%d}' % int(wall_ns)


@functools.lru_cache(maxsize=64)
def _names_json(names: tuple) -> bytes:
    return orjson.dumps(list(names))


def encode_rows(names, t: np.ndarray, m: np.ndarray, wall_ns: int | None = None) -> bytes:
    """One batch of a group: t (n,) and m (n, len(names)) float64. The JSON is put together
    here, as orjson writes it ({"rows", "t_bench", "signals", "values", "wall_ns"}): the
    columns' base64 goes in as bytes, not through a str and a second copy."""
    return b"".join((b'{"rows":%d,"t_bench":"' % len(t),
                     _b64_of(np.ascontiguousarray(t, dtype=F64)), b'","signals":',
                     _names_json(tuple(names)), b',"values":"',
                     _b64_of(np.ascontiguousarray(m.T, dtype=F64)), b'"', _json_tail(wall_ns)))


_NONFINITE = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}


def decode_rows(data: bytes, names) -> tuple[np.ndarray, np.ndarray]:
    """(t (n,), values (n, len(names))) of a group message: a batch, or one row of an archive
    written before batching."""
    d = orjson.loads(data)
    if "rows" in d:
        n = int(d["rows"])
        t = _unb64(d["t_bench"], F64, n)
        if list(d["signals"]) != list(names):
            raise ValueError(f"a batch of signals {d['signals'][:3]}... for {list(names)[:3]}...")
        m = _unb64(d["values"], F64, n * len(names)).reshape(len(names), n).T
        return t.astype(np.float64), np.ascontiguousarray(m, dtype=np.float64)
    bad = d.get("nonfinite") or {}
    vals = [float(d[n]) if n in d else _NONFINITE[bad[n]] for n in names]
    return np.array([float(d["t_bench"])]), np.array([vals], dtype=np.float64)


def encode_wire(t, direction, kind, payloads, wall_ns: int | None = None) -> bytes:
    """One batch of wire frames (sequences, one item per frame), its JSON put together as
    encode_rows does."""
    lengths = np.fromiter(map(len, payloads), dtype=U32, count=len(payloads))
    return b"".join((b'{"rows":%d,"t_bench":"' % len(t), _b64_of(np.asarray(t, dtype=F64)),
                     b'","direction":"', _b64_of(np.asarray(direction, dtype=np.uint8)),
                     b'","kind":', orjson.dumps(list(kind)), b',"length":"', _b64_of(lengths),
                     b'","payload":"', binascii.b2a_base64(b"".join(payloads), newline=False),
                     b'"', _json_tail(wall_ns)))


def decode_wire(data: bytes) -> list[tuple[float, str, str, bytes]]:
    """[(t_bench, direction, kind, payload)] of a wire message (a batch, or one old frame)."""
    return decode_wire_batch(orjson.loads(data))


def decode_wire_batch(d: dict) -> list[tuple[float, str, str, bytes]]:
    """decode_wire of the message's decoded JSON."""
    if "rows" not in d:
        return [(float(d["t_bench"]), d["direction"], d["kind"], base64.b64decode(d["payload"]))]
    n = int(d["rows"])
    t = _unb64(d["t_bench"], F64, n).tolist()
    dirs = _unb64(d["direction"], np.uint8, n).tolist()
    lengths = _unb64(d["length"], U32, n).tolist()
    kinds = d["kind"]
    blob = base64.b64decode(d["payload"], validate=True)
    if len(kinds) != n or sum(lengths) != len(blob):
        raise ValueError(f"a wire batch of {n} frames with {len(kinds)} kinds and "
                         f"{len(blob)} payload bytes for {sum(lengths)}")
    out, at = [], 0
    for i in range(n):
        out.append((t[i], DIRECTION_NAMES[dirs[i]], kinds[i], blob[at:at + lengths[i]]))
        at += lengths[i]
    return out


def encode_event(t: float, kind: str, source: str, info: dict, wall_ns: int | None = None) -> bytes:
    from bench.files import to_json_value
    return orjson.dumps(_wall({"t_bench": float(t), "kind": kind, "source": source,
                               "info": to_json_value(info)}, wall_ns))


def decode_event(data: bytes) -> dict:
    return orjson.loads(data)
