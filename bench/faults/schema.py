"""The one fault schema: every kind, its fields and their rules, the targets and directions.

A scenario (TOML) lists faults as an array of tables; each has a kind, a target, a window
(start, duration in bench seconds) and kind-specific fields (docs/faults.md). Sensor-level kinds
are applied by bench.sensors.SensorSuite; transport-level kinds by bench.faults.injector
(through `bench.faults.link.transport_faults()`). `bench link test --fault` is parsed here too.
Every mistake is reported with the table's index and the field's name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bench.errors import UserInputError
from bench.signals import SIGNAL_UNITS, TARGET_GROUPS
from bench.textfiles import InputFileError, read_toml
from bench.transports.names import TRANSPORT_NAMES


class FaultSpecError(UserInputError):
    """A fault table is wrong; the message names the table index and the field."""

SENSOR_KINDS = ("noise_scale", "bias", "dropout", "stuck", "spike", "ir_false_positive")
TRANSPORT_KINDS = ("latency", "jitter", "corrupt_bytes", "drop_bytes", "drop_messages")
BYTE_KINDS = ("corrupt_bytes", "drop_bytes")  # act on wire bytes: only where frames are bytes
# Faults the bench does to the firmware itself, on the rungs whose process it owns (docs/loop.md).
FIRMWARE_KINDS = ("kill_firmware", "freeze_firmware")
FIRMWARE_TARGET = "firmware"
KINDS = SENSOR_KINDS + TRANSPORT_KINDS + FIRMWARE_KINDS
# The number field of each transport kind (its value is the wrapper's parameter of that name).
TRANSPORT_VALUE_FIELD = {"latency": "delay", "jitter": "std", "corrupt_bytes": "probability",
                         "drop_bytes": "probability", "drop_messages": "probability"}

TRANSPORTS = TRANSPORT_NAMES
LINK = "link"  # whichever transport the run uses
IR_TARGETS = ("ir", "ir_adc")

# Directions of a transport fault, and which one each end sends and receives.
DIRECTIONS = ("both", "sensors", "actuators")
ROLE_DIRECTIONS = {"bench": ("sensors", "actuators"),  # (what it sends, what it receives)
                   "firmware": ("actuators", "sensors")}
MAX_SECONDS = 3600.0  # delays and jitters: under an hour

_NUM = (int, float)


@dataclass(frozen=True)
class _Field:
    """One key a fault kind accepts: its types and default."""

    types: tuple
    default: Any = None  # None: optional without a default; _REQUIRED: must be given
    check: Any = None  # callable(value) -> error text or None
    choices: tuple | None = None

_REQUIRED = object()


def _nonneg(v):
    return None if v >= 0 else f"must be >= 0, got {v!r}"


def probability_problem(v):
    """The one probability rule, for every fault (sensor or transport) and the link wrapper:
    [0, 1], 0 = never."""
    return None if 0 <= v <= 1 else f"must be a probability in [0, 1], got {v!r}"


def _nonzero(v):
    return None if v != 0 else "must not be 0"


def _within(limit: float, what: str = ""):
    """|v| <= limit: keeps absurd values from overflowing the models mid-run."""
    def check(v):
        return None if abs(v) <= limit else f"must be within ±{limit:g}{what}, got {v!r}"
    return check


def seconds_problem(v):
    """Delays and jitters: [0, 3600) s."""
    return _nonneg(v) or (None if v < MAX_SECONDS else
                          f"must be under {MAX_SECONDS:g} s, got {v!r}")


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
    "dropout": {"probability": _Field(_NUM, 1.0, probability_problem),
                "mode": _Field((str,), "hold", choices=("hold", "zero"))},
    "stuck": {"value": _Field(_NUM, None, _SI), "counts": _Field(_NUM, None, _int_counts)},
    "spike": {"magnitude": _Field(_NUM, None, lambda v: _nonzero(v) or _SI(v)),
              "counts": _Field(_NUM, None, lambda v: _nonzero(v) or _int_counts(v)),
              "probability": _Field(_NUM, 0.01, probability_problem),
              "sign": _Field((str,), "both", choices=("both", "positive", "negative"))},
    "ir_false_positive": {"probability": _Field(_NUM, 1.0, probability_problem),
                          "counts": _Field(_NUM, None, _int_counts)},
    "latency": {"delay": _Field(_NUM, _REQUIRED, seconds_problem)},
    "jitter": {"std": _Field(_NUM, _REQUIRED, seconds_problem)},
    "corrupt_bytes": {"probability": _Field(_NUM, _REQUIRED, probability_problem)},
    "drop_bytes": {"probability": _Field(_NUM, _REQUIRED, probability_problem)},
    "drop_messages": {"probability": _Field(_NUM, _REQUIRED, probability_problem)},
    "kill_firmware": {},
    "freeze_firmware": {},
}
for _k in TRANSPORT_KINDS:
    _KIND_FIELDS[_k]["direction"] = _Field((str,), "both", choices=DIRECTIONS)

# Fields of which a kind needs exactly one (or, for "stuck", at most one).
_EXACTLY_ONE = {"bias": ("value", "counts"), "spike": ("magnitude", "counts")}
_AT_MOST_ONE = {"stuck": ("value", "counts")}


@dataclass(frozen=True)
class Fault:
    """One [[faults]] entry, checked: what goes wrong, where, when."""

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
        if self.kind in SENSOR_KINDS:
            return "sensor"
        return "firmware" if self.kind in FIRMWARE_KINDS else "transport"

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
        from bench.transports.options import BYTE_TRANSPORTS   # (only for a transport fault)
        allowed = BYTE_TRANSPORTS if kind in BYTE_KINDS else TRANSPORTS
        allowed = (*allowed, LINK)
        if target not in allowed:
            raise FaultSpecError(f"{where}: unknown target {target!r} for a {kind} fault; "
                                 f"expected one of {', '.join(allowed)}")
    elif kind in FIRMWARE_KINDS:
        if target != FIRMWARE_TARGET:
            raise FaultSpecError(f"{where}: a {kind} fault targets the firmware "
                                 f"({FIRMWARE_TARGET!r}, the default), got {target!r}")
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
    units = {SIGNAL_UNITS[s] for s in TARGET_GROUPS[target]}
    if len(units) > 1:
        raise FaultSpecError(f"{_where(index, name)}: target {target!r} mixes quantities "
                             f"({', '.join(sorted(units))}); give `counts` instead, or target "
                             "one part (e.g. imu1.gyro)")


def parse_fault(index: int, table) -> Fault:
    if not isinstance(table, dict):
        raise FaultSpecError(f"{_where(index)}: must be a table, got {type(table).__name__}")
    if "kind" not in table:
        raise FaultSpecError(f"{_where(index, 'kind')}: missing field")
    kind = _check_field(index, "kind", _COMMON["kind"], table["kind"])
    if kind in FIRMWARE_KINDS:
        table = {"target": FIRMWARE_TARGET, **table}
        if kind == "freeze_firmware" and "duration" not in table:
            raise FaultSpecError(f"{_where(index, 'duration')}: missing field (a freeze_firmware "
                                 "fault needs how long, in s)")
    if "target" not in table:
        raise FaultSpecError(f"{_where(index, 'target')}: missing field")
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
    if kind == "freeze_firmware" and not math.isfinite(values["duration"]):
        raise FaultSpecError(f"{_where(index, 'duration')}: a freeze must end (give seconds)")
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
    """A TOML scenario file's tables, read through bench.textfiles (a regular file, size bounded);
    an unreadable or malformed file says so, naming it."""
    try:
        return read_toml(path, "scenario file")
    except InputFileError as exc:
        raise FaultSpecError(str(exc)) from None


def load_faults(path: str | Path) -> list[Fault]:
    """Read the [[faults]] tables of a TOML scenario file."""
    data = read_scenario(path)
    try:
        return parse_faults(data.get("faults"))
    except FaultSpecError as exc:
        raise FaultSpecError(f"{path}: {exc}") from None


def sensor_faults(faults) -> list[Fault]:
    return [f for f in faults if f.layer == "sensor"]


def parse_fault_option(text: str, index: int = 0) -> Fault:
    """``KIND=VALUE[@DIRECTION]`` (``bench link test --fault``) -> a transport Fault on "link"
    for the whole run, checked by the same rules as a scenario table."""
    from bench.values import ValueTextError, parse_number

    kind, sep, rest = text.partition("=")
    kind = kind.strip()
    if not sep or kind not in TRANSPORT_KINDS:
        raise FaultSpecError(f"--fault {text!r}: expected KIND=VALUE[@DIRECTION] with KIND one "
                             f"of {', '.join(TRANSPORT_KINDS)}")
    value, _, direction = rest.partition("@")
    try:
        number = parse_number(value, f"--fault {text!r}")
    except ValueTextError as exc:
        raise FaultSpecError(str(exc)) from None
    table = {"kind": kind, "target": LINK, TRANSPORT_VALUE_FIELD[kind]: number,
             "direction": direction or "both"}
    try:
        return parse_fault(index, table)
    except FaultSpecError as exc:  # "faults[0].probability: ..." -> "--fault '...': probability: ..."
        detail = str(exc).removeprefix(f"{_where(index)}.")
        raise FaultSpecError(f"--fault {text!r}: {detail}") from None
