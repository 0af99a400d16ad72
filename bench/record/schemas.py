"""What goes into an archive: topics, their schemas, and the bytes of each message.

Messages are **batches, by column**: one message per group per chunk holds that chunk's rows,
by column, as float64 (little-endian), so a value reads back bit for bit (NaN and infinities
included) and a frame costs a few list appends, not a conversion per value. The batches are
protobuf (MCAP schema encoding "protobuf": the FileDescriptorSet BATCHES_FDS, messages
`bench.Rows` and `bench.WireFrames`), so any MCAP tool reads the file with nothing but the
schemas in it (Foxglove too), and the columns are their bytes as they are, packed (no base64,
no text: the work a chunk costs is little more than its compression):

    bench.Rows        rows 1, t_bench 2 (repeated double), signals 3 (repeated string),
                      values 4 (repeated double: the columns one after another, rows values
                      each), wall_ns 15
    bench.WireFrames  rows 1, t_bench 2 (repeated double), direction 3 (bytes: 0 to_firmware,
                      1 from_firmware, one per frame), kind 4 (repeated string), length 5
                      (repeated fixed32: each frame's byte count in payload), payload 6 (bytes:
                      the frames' protocols.frames.pack bytes, concatenated), wall_ns 15

A group's signals and units are also in its channel's metadata ("signals", "units": JSON).
Events stay JSON (MCAP schema encoding "jsonschema", message encoding "json"), one message each
(a handful a run), written by orjson. Every message's `wall_ns` is the wall clock (ns since the
Unix epoch) when it was written: its MCAP log_time is bench time (bench.record.recorder).

Archives written before read too: batches as JSON with the columns in base64 ({"rows", "t_bench",
"signals", "values", "wall_ns"}; their schema's "x-bench-signals"), and before that one JSON
message per row (values as JSON numbers; one per wire frame): decode_rows / decode_wire /
message_wall_ns take every form (json_rows / json_wire write the JSON batches, for tests).
"""

from __future__ import annotations

import base64
import binascii
import functools
import math

import numpy as np
import orjson

from bench.loop.schema import DIRECTIONS

SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "json"
BATCH_ENCODING = "protobuf"               # the batches' schema and message encoding
ROWS, WIRE_FRAMES = "bench.Rows", "bench.WireFrames"
# the two messages above (one proto3 file, "bench/record/batches.proto") as a FileDescriptorSet;
# tests/test_record.py builds it again with google.protobuf's descriptor_pb2 (a run never
# imports google.protobuf)
BATCHES_FDS = (
    b'\n\xe4\x02\n\x1abench/record/batches.proto\x12\x05bench"~\n\x04Rows\x12\x12\n\x04rows\x18\x01 \x01(\rR\x04rows\x12\x17\n\x07t_bench\x18\x02 \x03(\x01R\x06tBench\x12\x18\n\x07signals\x18\x03 \x03(\tR\x07signals\x12\x16\n\x06values\x18\x04 \x03(\x01R\x06values\x12\x17\n\x07wall_ns\x18\x0f \x01(\x03R\x06wallNs"\xb6\x01\n\nWireFrames\x12\x12\n\x04rows\x18\x01 \x01(\rR\x04rows\x12\x17\n\x07t_bench\x18\x02 \x03(\x01R\x06tBench\x12\x1c\n\tdirection\x18\x03 \x01(\x0cR\tdirection\x12\x12\n\x04kind\x18\x04 \x03(\tR\x04kind\x12\x16\n\x06length\x18\x05 \x03(\x07R\x06length\x12\x18\n\x07payload\x18\x06 \x01(\x0cR\x07payload\x12\x17\n\x07wall_ns\x18\x0f \x01(\x03R\x06wallNsb\x06proto3')
WIRE_TOPIC = "/wire"
EVENTS_TOPIC = "/events"
SI_SUFFIX = "_si"     # the sensors group in SI: topic /sensors_si, channels "sensors_si.<signal>"
F64 = np.dtype("<f8")
U32 = np.dtype("<u4")
DIRECTION_NAMES = tuple(sorted(DIRECTIONS, key=DIRECTIONS.get))   # each code's name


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


def json_rows(names, t: np.ndarray, m: np.ndarray, wall_ns: int | None = None) -> bytes:
    """A group's batch as archives before protobuf batches held it (as orjson writes it)."""
    return b"".join((b'{"rows":%d,"t_bench":"' % len(t),
                     _b64_of(np.ascontiguousarray(t, dtype=F64)), b'","signals":',
                     _names_json(tuple(names)), b',"values":"',
                     _b64_of(np.ascontiguousarray(m.T, dtype=F64)), b'"', _json_tail(wall_ns)))


# -- protobuf batches ------------------------------------------------------------------------------
def _varint(n: int) -> bytes:
    if n < 0x80:
        return bytes((n,))
    if n < 0x4000:
        return bytes((n & 0x7F | 0x80, n >> 7))
    out = bytearray()
    while n > 0x7F:
        out.append(n & 0x7F | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


def _packed(tag: bytes, a: np.ndarray) -> bytes:
    """A packed repeated fixed-width field of a's values (left out when empty, as proto3 does)."""
    data = a.reshape(-1).view(np.uint8)
    return b"".join((tag, _varint(len(data)), data)) if len(data) else b""


def _strings(tag: bytes, names) -> bytes:
    return b"".join(tag + _varint(len(b)) + b for b in (n.encode() for n in names))


@functools.lru_cache(maxsize=64)
def _signals_pb(names: tuple) -> bytes:
    return _strings(b"\x1a", names)


_KIND_PB: dict[str, bytes] = {}


def _wall_pb(wall_ns: int | None) -> bytes:
    return b"" if not wall_ns else b"\x78" + _varint(int(wall_ns))


def encode_rows(names, t: np.ndarray, m: np.ndarray, wall_ns: int | None = None) -> bytes:
    """One batch of a group (bench.Rows): t (n,) and m (n, len(names)) float64."""
    return b"".join((b"\x08" + _varint(len(t)) if len(t) else b"",
                     _packed(b"\x12", np.ascontiguousarray(t, dtype=F64)),
                     _signals_pb(tuple(names)),
                     _packed(b"\x22", np.ascontiguousarray(m.T, dtype=F64)), _wall_pb(wall_ns)))


def encode_wire(t, direction, kind, payloads, wall_ns: int | None = None) -> bytes:
    """One batch of wire frames (bench.WireFrames; sequences, one item per frame)."""
    names = tuple(dict.fromkeys(kind))
    code = {k: i for i, k in enumerate(names)}
    return encode_wire_columns(t, direction, [code[k] for k in kind], names,
                               np.fromiter(map(len, payloads), dtype=U32, count=len(payloads)),
                               b"".join(payloads), wall_ns)


def encode_wire_columns(t, direction, kind, kind_names, lengths, blob: bytes,
                        wall_ns: int | None = None) -> bytes:
    """encode_wire of frames by column: kind as indexes into kind_names, the payloads end to
    end (blob) with their lengths."""
    kinds = _KIND_PB
    for k in set(kind_names) - kinds.keys():
        kinds[k] = _strings(b"\x22", (k,))
    table = [kinds[k] for k in kind_names]
    dirs = np.asarray(direction, dtype=np.uint8)
    kind = kind.tolist() if isinstance(kind, np.ndarray) else kind
    return b"".join((b"\x08" + _varint(len(t)) if len(t) else b"",
                     _packed(b"\x12", np.asarray(t, dtype=F64)),
                     b"\x1a" + _varint(len(dirs)) + dirs.tobytes() if len(dirs) else b"",
                     b"".join(map(table.__getitem__, kind)),
                     _packed(b"\x2a", np.asarray(lengths, dtype=U32)),
                     b"\x32" + _varint(len(blob)) + blob if blob else b"", _wall_pb(wall_ns)))


def _pb_fields(data: bytes) -> dict[int, list]:
    """A protobuf message's fields: number -> its values in order (varints as int, the rest
    as bytes); bounds checked (a damaged message is a ValueError)."""
    out: dict[int, list] = {}
    view, at, end = memoryview(data), 0, len(data)

    def varint():
        nonlocal at
        n = shift = 0
        while True:
            if at >= end or shift > 63:
                raise ValueError("a protobuf varint runs past its message")
            b = view[at]
            at += 1
            n |= (b & 0x7F) << shift
            shift += 7
            if b < 0x80:
                return n
    while at < end:
        key = varint()
        number, wire = key >> 3, key & 7
        if wire == 0:
            value = varint()
        elif wire in (1, 5, 2):
            size = 8 if wire == 1 else 4 if wire == 5 else varint()
            if at + size > end:
                raise ValueError(f"protobuf field {number} of {size} bytes runs past its message")
            value = bytes(view[at:at + size])
            at += size
        else:
            raise ValueError(f"protobuf wire type {wire} (field {number}) in a bench batch")
        out.setdefault(number, []).append(value)
    return out


def _pb_array(f: dict, number: int, dtype, n: int) -> np.ndarray:
    """A packed (or unpacked) repeated fixed-width field of n values."""
    a = np.frombuffer(b"".join(f.get(number, ())), dtype=dtype)
    if len(a) != n:
        raise ValueError(f"{len(a)} values where the batch declares {n}")
    return a


def _pb_strings(f: dict, number: int) -> list[str]:
    return [bytes(b).decode() for b in f.get(number, ())]


def _is_json(data: bytes) -> bool:
    return data[:1] == b"{"     # (a bench batch's first protobuf key is never 0x7b)


def message_wall_ns(data: bytes, log_time: int) -> int:
    """A group or wire message's wall clock (any form): its wall_ns, or (archives before
    bench-time log_time) its log_time."""
    if _is_json(data):
        return wall_ns(orjson.loads(data), log_time)
    return int(_pb_fields(data).get(15, [log_time])[-1])


_NONFINITE = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}


def decode_rows(data: bytes, names) -> tuple[np.ndarray, np.ndarray]:
    """(t (n,), values (n, len(names))) of a group message: a batch (protobuf or JSON), or one
    row of an archive written before batching."""
    if not _is_json(data):
        f = _pb_fields(data)
        n = int(f.get(1, [0])[-1])
        if _pb_strings(f, 3) != list(names):
            raise ValueError(f"a batch of signals {_pb_strings(f, 3)[:3]}... for {list(names)[:3]}...")
        t = _pb_array(f, 2, F64, n)
        m = _pb_array(f, 4, F64, n * len(names)).reshape(len(names), n).T
        return t.astype(np.float64), np.ascontiguousarray(m, dtype=np.float64)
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


def json_wire(t, direction, kind, payloads, wall_ns: int | None = None) -> bytes:
    """A wire batch as archives before protobuf batches held it (as orjson writes it)."""
    lengths = np.fromiter(map(len, payloads), dtype=U32, count=len(payloads))
    return b"".join((b'{"rows":%d,"t_bench":"' % len(t), _b64_of(np.asarray(t, dtype=F64)),
                     b'","direction":"', _b64_of(np.asarray(direction, dtype=np.uint8)),
                     b'","kind":', orjson.dumps(list(kind)), b',"length":"', _b64_of(lengths),
                     b'","payload":"', binascii.b2a_base64(b"".join(payloads), newline=False),
                     b'"', _json_tail(wall_ns)))


def decode_wire(data: bytes) -> list[tuple[float, str, str, bytes]]:
    """[(t_bench, direction, kind, payload)] of a wire message (a batch, protobuf or JSON, or
    one old frame)."""
    if _is_json(data):
        return decode_wire_batch(orjson.loads(data))
    f = _pb_fields(data)
    n = int(f.get(1, [0])[-1])
    t = _pb_array(f, 2, F64, n).tolist()
    dirs = _pb_array(f, 3, np.uint8, n).tolist()
    lengths = _pb_array(f, 5, U32, n).tolist()
    return _frames(n, t, dirs, _pb_strings(f, 4), lengths, b"".join(f.get(6, ())))


def decode_wire_batch(d: dict) -> list[tuple[float, str, str, bytes]]:
    """decode_wire of the message's decoded JSON."""
    if "rows" not in d:
        return [(float(d["t_bench"]), d["direction"], d["kind"], base64.b64decode(d["payload"]))]
    n = int(d["rows"])
    t = _unb64(d["t_bench"], F64, n).tolist()
    dirs = _unb64(d["direction"], np.uint8, n).tolist()
    lengths = _unb64(d["length"], U32, n).tolist()
    return _frames(n, t, dirs, d["kind"], lengths, base64.b64decode(d["payload"], validate=True))


def _frames(n: int, t: list, dirs: list, kinds: list, lengths: list, blob: bytes) -> list:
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
