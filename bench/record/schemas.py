"""What goes into an archive: topics, their JSON Schemas, and the JSON text of each message.

Encoding: JSON messages described by JSON Schema (MCAP schema encoding "jsonschema", message
encoding "json"). Foxglove and PlotJuggler both decode it with nothing but the schema in the file;
the `mcap` package needs no extra helper; and Python's float repr round-trips every float64
exactly, so a channel read back is bit-for-bit what was recorded (the digest test). Protobuf would
be smaller, but needs generated classes (protoc or a runtime descriptor builder) for every group
layout, which varies with the plant's outputs and with real-robot mappings.

A row message is one sample of a group: {"t_bench": s, "<signal>": value, ...}, signals in the
schema's property order. A non-finite value (JSON has none) is left out and named in
"nonfinite": {"<signal>": "nan"|"inf"|"-inf"}, so every value present is a plain number.
Wire frames carry their payload (protocols.frames.pack form) as base64, which Foxglove shows as
bytes (contentEncoding base64).
"""

from __future__ import annotations

import base64
import json
import math

SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "json"
WIRE_TOPIC = "/wire"
EVENTS_TOPIC = "/events"
SI_SUFFIX = "_si"     # the sensors group in SI: topic /sensors_si, channels "sensors_si.<signal>"


def group_topic(group: str) -> str:
    return f"/{group}"


def topic_group(topic: str) -> str:
    return topic[1:] if topic.startswith("/") else topic


def _dumps(obj) -> bytes:
    return json.dumps(obj, separators=(",", ":"), sort_keys=False).encode()


def group_schema(group: str, names, units: dict[str, str]) -> bytes:
    props = {"t_bench": {"type": "number", "description": "bench time, s"}}
    for n in names:
        unit = units.get(f"{group}.{n}", "")
        props[n] = {"type": "number", **({"description": unit} if unit else {})}
    props["nonfinite"] = {"type": "object", "additionalProperties": {"enum": ["nan", "inf", "-inf"]},
                          "description": "signals whose value is not finite (left out above)"}
    return _dumps({"title": f"bench.{group}", "type": "object", "properties": props,
                   "required": ["t_bench"], "additionalProperties": False})


def schema_signals(schema: dict) -> tuple[str, ...]:
    """A group's signal names, in order, from its JSON Schema."""
    return tuple(n for n in schema.get("properties", {}) if n not in ("t_bench", "nonfinite"))


WIRE_SCHEMA = _dumps({
    "title": "bench.wire_frame", "type": "object",
    "properties": {
        "t_bench": {"type": "number", "description": "bench time of the frame, s"},
        "direction": {"enum": ["to_firmware", "from_firmware"]},
        "kind": {"type": "string", "description": "sensors | actuators | telemetry | control"},
        "payload": {"type": "string", "contentEncoding": "base64",
                    "description": "protocols.frames.pack bytes, as on the wire"},
    },
    "required": ["t_bench", "direction", "kind", "payload"], "additionalProperties": False})

EVENT_SCHEMA = _dumps({
    "title": "bench.event", "type": "object",
    "properties": {
        "t_bench": {"type": "number", "description": "bench time, s"},
        "kind": {"type": "string"},
        "source": {"enum": ["loop", "recorder"],
                   "description": "loop: the loop's own event (in its record); recorder: added here"},
        "info": {"type": "object"},
    },
    "required": ["t_bench", "kind", "source", "info"], "additionalProperties": False})


class RowEncoder:
    """JSON text of one group's rows, from a %-template built once (fast: no dict per row)."""

    def __init__(self, names):
        self.names = tuple(names)
        self._fmt = "{" + ",".join(f'"{n}":%r' for n in ("t_bench", *self.names)) + "}"

    def encode(self, t: float, values: list) -> bytes:
        vals = [float(t), *values]
        s = sum(vals)
        if s - s == 0:                      # every value finite (an overflow only costs the slow path)
            return (self._fmt % tuple(vals)).encode()
        return self._slow(vals)

    def _slow(self, vals) -> bytes:
        out, bad = {}, {}
        for n, v in zip(("t_bench", *self.names), vals):
            if math.isfinite(v):
                out[n] = v
            else:
                bad[n] = "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
        out["nonfinite"] = bad
        return _dumps(out)


_NONFINITE = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}


def decode_row(data: bytes, names) -> tuple[float, list[float]]:
    """(t_bench, values aligned with names) of a row message."""
    d = json.loads(data)
    bad = d.get("nonfinite") or {}
    if bad:
        vals = [float(d[n]) if n in d else _NONFINITE[bad[n]] for n in names]
    else:
        vals = [float(d[n]) for n in names]
    return float(d["t_bench"]), vals


def encode_frame(t: float, direction: str, kind: str, payload: bytes) -> bytes:
    return (f'{{"t_bench":{float(t)!r},"direction":"{direction}","kind":"{kind}",'
            f'"payload":"{base64.b64encode(payload).decode()}"}}').encode()


def decode_frame(data: bytes) -> tuple[float, str, str, bytes]:
    d = json.loads(data)
    return float(d["t_bench"]), d["direction"], d["kind"], base64.b64decode(d["payload"])


def encode_event(t: float, kind: str, source: str, info: dict) -> bytes:
    from bench.files import to_json_value
    return _dumps({"t_bench": float(t), "kind": kind, "source": source, "info": to_json_value(info)})
