"""Fault injection declared in a scenario: parse and validate its [[faults]] tables.

A scenario (TOML) lists faults as an array of tables; each has a kind, a target, a window
(start, duration in bench seconds) and kind-specific fields (docs/faults.md). Sensor-level kinds
are applied by bench.sensors.SensorSuite; transport-level kinds are handed to the transports via
`transport_faults()`. Every mistake is reported with the table's index and the field's name.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bench.errors import UserError
from bench.sensors.signals import TARGET_GROUPS


class FaultSpecError(UserError, ValueError):
    """A fault table is wrong; the message names the table index and the field."""


SENSOR_KINDS = ("noise_scale", "bias", "dropout", "stuck", "spike", "ir_false_positive")
TRANSPORT_KINDS = ("latency", "jitter", "corrupt_bytes", "drop_bytes", "drop_messages")
KINDS = SENSOR_KINDS + TRANSPORT_KINDS

TRANSPORTS = ("serial", "zenoh", "can", "inproc")
LINK = "link"  # whichever transport the run uses
BYTE_TRANSPORTS = ("serial",)
DIRECTIONS = ("both", "sensors", "actuators")
IR_TARGETS = ("ir", "ir_adc")

_NUM = (int, float)


@dataclass(frozen=True)
class _Field:
    types: tuple
    default: Any = None  # None: optional without a default; _REQUIRED: must be given
    check: Any = None  # callable(value) -> error text or None
    choices: tuple | None = None


_REQUIRED = object()


def _nonneg(v):
    return None if v >= 0 else f"must be >= 0, got {v!r}"


def _prob(v):
    return None if 0 < v <= 1 else f"must be a probability in (0, 1], got {v!r}"


def _nonzero(v):
    return None if v != 0 else "must not be 0"


def _within(limit: float, what: str = ""):
    """|v| <= limit: keeps absurd values from overflowing the models mid-run."""
    def check(v):
        return None if abs(v) <= limit else f"must be within ±{limit:g}{what}, got {v!r}"
    return check


def _seconds(v):
    return _nonneg(v) or (None if v < 3600 else f"must be under 3600 s, got {v!r}")


_SI = _within(1e9, " (SI units)")


def _int_counts(v):
    if not (math.isfinite(v) and float(v).is_integer()):
        return f"must be a whole number of counts, got {v!r}"
    return None if abs(v) < 2**32 else f"must be within ±2**32 counts, got {v!r}"


_COMMON = {
    "kind": _Field((str,), _REQUIRED, choices=KINDS),
    "target": _Field((str,), _REQUIRED),
    "start": _Field(_NUM, 0.0, _nonneg),
    "duration": _Field(_NUM, math.inf, _nonneg),
}

_KIND_FIELDS: dict[str, dict[str, _Field]] = {
    "noise_scale": {"factor": _Field(_NUM, _REQUIRED, lambda v: _nonneg(v) or _within(1e6)(v))},
    "bias": {"value": _Field(_NUM, None, _SI), "counts": _Field(_NUM, None, _int_counts)},
    "dropout": {"probability": _Field(_NUM, 1.0, _prob),
                "mode": _Field((str,), "hold", choices=("hold", "zero"))},
    "stuck": {"value": _Field(_NUM, None, _SI), "counts": _Field(_NUM, None, _int_counts)},
    "spike": {"magnitude": _Field(_NUM, None, lambda v: _nonzero(v) or _SI(v)),
              "counts": _Field(_NUM, None, lambda v: _nonzero(v) or _int_counts(v)),
              "probability": _Field(_NUM, 0.01, _prob),
              "sign": _Field((str,), "both", choices=("both", "positive", "negative"))},
    "ir_false_positive": {"probability": _Field(_NUM, 1.0, _prob),
                          "counts": _Field(_NUM, None, _int_counts)},
    "latency": {"delay": _Field(_NUM, _REQUIRED, _seconds)},
    "jitter": {"std": _Field(_NUM, _REQUIRED, _seconds)},
    "corrupt_bytes": {"probability": _Field(_NUM, _REQUIRED, _prob)},
    "drop_bytes": {"probability": _Field(_NUM, _REQUIRED, _prob)},
    "drop_messages": {"probability": _Field(_NUM, _REQUIRED, _prob)},
}
for _k in TRANSPORT_KINDS:
    _KIND_FIELDS[_k]["direction"] = _Field((str,), "both", choices=DIRECTIONS)

# Fields of which a kind needs exactly one (or, for "stuck", at most one).
_EXACTLY_ONE = {"bias": ("value", "counts"), "spike": ("magnitude", "counts")}
_AT_MOST_ONE = {"stuck": ("value", "counts")}


@dataclass(frozen=True)
class Fault:
    index: int  # position in the scenario's [[faults]] array, for messages
    kind: str
    target: str
    start: float
    duration: float
    params: dict = field(default_factory=dict)  # kind-specific fields, defaults filled in

    @property
    def end(self) -> float:
        return self.start + self.duration

    @property
    def layer(self) -> str:
        return "sensor" if self.kind in SENSOR_KINDS else "transport"

    @property
    def signals(self) -> tuple[str, ...]:
        """The sensor signals a sensor-level fault acts on (empty for transport faults)."""
        return TARGET_GROUPS.get(self.target, ()) if self.layer == "sensor" else ()

    def active(self, t: float) -> bool:
        return self.start <= t < self.end

    def __getitem__(self, name: str):
        return self.params[name]


def _where(index: int, name: str | None = None) -> str:
    return f"faults[{index}]" + (f".{name}" if name else "")


def _check_field(index: int, name: str, spec: _Field, value):
    where = _where(index, name)
    if isinstance(value, bool) or not isinstance(value, spec.types):
        want = "a string" if spec.types == (str,) else "a number"
        raise FaultSpecError(f"{where}: must be {want}, got {value!r}")
    if isinstance(value, float) and math.isnan(value):
        raise FaultSpecError(f"{where}: must not be nan")
    if spec.choices is not None and value not in spec.choices:
        raise FaultSpecError(f"{where}: unknown {name} {value!r}; expected one of "
                             + ", ".join(spec.choices))
    numeric = spec.types == _NUM
    if numeric and name != "duration" and math.isinf(value):
        raise FaultSpecError(f"{where}: must be finite, got {value!r}")
    if spec.check is not None and (msg := spec.check(value)):
        raise FaultSpecError(f"{where}: {msg}")
    if numeric:
        return int(value) if name == "counts" else float(value)
    return value


def _check_target(index: int, kind: str, target: str) -> None:
    where = _where(index, "target")
    if kind in TRANSPORT_KINDS:
        allowed = BYTE_TRANSPORTS if kind in ("corrupt_bytes", "drop_bytes") else TRANSPORTS
        allowed = (*allowed, LINK)
        if target not in allowed:
            raise FaultSpecError(f"{where}: unknown target {target!r} for a {kind} fault; "
                                 f"expected one of {', '.join(allowed)}")
    elif kind == "ir_false_positive":
        if target not in IR_TARGETS:
            raise FaultSpecError(f"{where}: an ir_false_positive fault targets the IR sensor "
                                 f"({' or '.join(IR_TARGETS)}), got {target!r}")
    elif target not in TARGET_GROUPS:
        raise FaultSpecError(f"{where}: unknown sensor target {target!r}; expected a sensor "
                             "(imu1, imu2, imu1.gyro, ..., encoder, pot, ir, current) or a "
                             "signal name (docs/faults.md)")


def _single_unit(index: int, target: str, name: str) -> None:
    """An SI value must mean one unit: reject it on a target mixing quantities (e.g. imu1)."""
    from bench.sensors.suite import signal_units  # lazy: the suite imports this module

    units = {signal_units()[s] for s in TARGET_GROUPS[target]}
    if len(units) > 1:
        raise FaultSpecError(f"{_where(index, name)}: target {target!r} mixes quantities "
                             f"({', '.join(sorted(units))}); give `counts` instead, or target "
                             "one part (e.g. imu1.gyro)")


def parse_fault(index: int, table) -> Fault:
    if not isinstance(table, dict):
        raise FaultSpecError(f"{_where(index)}: must be a table, got {type(table).__name__}")
    for name in ("kind", "target"):
        if name not in table:
            raise FaultSpecError(f"{_where(index, name)}: missing field")
    kind = _check_field(index, "kind", _COMMON["kind"], table["kind"])
    specs = {**_COMMON, **_KIND_FIELDS[kind]}
    unknown = sorted(set(table) - set(specs))
    if unknown:
        raise FaultSpecError(f"{_where(index, unknown[0])}: unknown field for a {kind} fault; "
                             f"its fields are {', '.join(specs)}")
    values = {}
    for name, spec in specs.items():
        if name in table:
            values[name] = _check_field(index, name, spec, table[name])
        elif spec.default is _REQUIRED:
            raise FaultSpecError(f"{_where(index, name)}: missing field (a {kind} fault needs it)")
        elif spec.default is not None:
            values[name] = spec.default
    _check_target(index, kind, values["target"])
    if kind in _EXACTLY_ONE:
        given = [n for n in _EXACTLY_ONE[kind] if n in values]
        if len(given) != 1:
            a, b = _EXACTLY_ONE[kind]
            raise FaultSpecError(f"{_where(index)}: a {kind} fault needs exactly one of "
                                 f"`{a}` (SI units) or `{b}` (raw counts)")
    if kind in _AT_MOST_ONE and all(n in values for n in _AT_MOST_ONE[kind]):
        raise FaultSpecError(f"{_where(index)}: give `value` or `counts`, not both")
    for name in ("value", "magnitude"):
        if name in values and kind in SENSOR_KINDS:
            _single_unit(index, values["target"], name)
    common = {n: values.pop(n) for n in ("kind", "target", "start", "duration")}
    return Fault(index=index, params=values, **common)


def parse_faults(tables) -> list[Fault]:
    """Validate a scenario's `faults` array (a list of dicts, as tomllib gives it)."""
    if tables is None:
        return []
    if not isinstance(tables, list):
        raise FaultSpecError("faults: must be an array of tables ([[faults]]), "
                             f"got {type(tables).__name__}")
    return [parse_fault(i, t) for i, t in enumerate(tables)]


def read_scenario(path: str | Path) -> dict:
    """A TOML scenario file's tables; an unreadable or malformed file says so, naming it."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise FaultSpecError(f"{path}: cannot read scenario: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise FaultSpecError(f"{path}: not valid TOML: not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise FaultSpecError(f"{path}: not valid TOML: {exc}") from None


def load_faults(path: str | Path) -> list[Fault]:
    """Read the [[faults]] tables of a TOML scenario file."""
    data = read_scenario(path)
    try:
        return parse_faults(data.get("faults"))
    except FaultSpecError as exc:
        raise FaultSpecError(f"{path}: {exc}") from None


def sensor_faults(faults) -> list[Fault]:
    return [f for f in faults if f.layer == "sensor"]


def transport_faults(faults, transport: str | None = None, t: float | None = None,
                     direction: str | None = None) -> dict[str, float]:
    """The transport-level faults as transport wrapper parameters.

    Keys: drop_messages, corrupt_bytes, drop_bytes (probabilities per message / byte),
    latency (added delay, s) and jitter (std of the added delay, s); absent kinds are 0.
    `transport` keeps the faults aimed at it (or at "link"); `t` keeps those active at bench
    time t; `direction` ("sensors" | "actuators") keeps those for that direction (or "both").
    Several faults of one kind combine: probabilities as independent events, latencies add,
    jitters add in quadrature.
    """
    out = {"drop_messages": 0.0, "corrupt_bytes": 0.0, "drop_bytes": 0.0,
           "latency": 0.0, "jitter": 0.0}
    if transport is not None and transport not in TRANSPORTS:
        raise ValueError(f"unknown transport {transport!r}; expected one of {', '.join(TRANSPORTS)}")
    if direction is not None and direction not in ("sensors", "actuators"):
        raise ValueError(f"direction must be 'sensors' or 'actuators', got {direction!r}")
    for f in faults:
        if f.layer != "transport":
            continue
        if transport is not None and f.target not in (transport, LINK):
            continue
        if t is not None and not f.active(t):
            continue
        if direction is not None and f["direction"] not in (direction, "both"):
            continue
        if f.kind == "latency":
            out["latency"] += f["delay"]
        elif f.kind == "jitter":
            out["jitter"] = math.hypot(out["jitter"], f["std"])
        else:
            q = out[f.kind]
            out[f.kind] = f["probability"] if q == 0 else 1.0 - (1.0 - q) * (1.0 - f["probability"])
    return out
