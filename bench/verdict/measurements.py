"""Measurement declarations (name, what from, unit, limits) and their evaluation against a run."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bench.errors import UserInputError
from bench.verdict.metrics import METRICS, ChannelSource

_REF_TEXT = r"[A-Za-z_]\w*\.[A-Za-z_]\w*"
_CALL = re.compile(r"^\s*([a-z_]+)\s*\(\s*(%s)\s*((?:,\s*[^,()]+\s*)*)\)\s*$" % _REF_TEXT)
_IS_REF = re.compile(_REF_TEXT)
_REF = re.compile(r"^\s*([A-Za-z_][\w]*\.[A-Za-z_][\w]*)\s*$")
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")
_VALUE_NAME = re.compile(r"[A-Za-z_]\w*(?:\.[A-Za-z_]\w*)+")   # a scenario value: section.key

# Display units a measurement may use instead of its metric's SI unit: (SI, display) -> factor.
UNIT_FACTORS = {
    ("rad", "deg"): 180.0 / math.pi,
    ("rad/s", "deg/s"): 180.0 / math.pi,
    ("s", "ms"): 1000.0,
    ("", "%"): 100.0,
    ("A", "mA"): 1000.0,
    ("m", "mm"): 1000.0,
}

KEYS = ("name", "from", "unit", "low", "high", "equals", "description")


class MeasurementError(UserInputError):
    """A measurement declaration that cannot be computed; names the measurement and the key."""


@dataclass(frozen=True)
class Measurement:
    """One declared measurement: a metric of a channel, its unit and limits (or equals)."""

    name: str
    source: str                     # the `from` text
    unit: str = ""
    low: float | None = None
    high: float | None = None
    equals: Any = None
    description: str = ""
    metric: str | None = field(default=None, compare=False)   # parsed: function name or None
    ref: str = field(default="", compare=False)                # group.signal
    args: tuple = field(default=(), compare=False)             # numeric arguments

    def to_table(self) -> dict:
        out: dict[str, Any] = {"name": self.name, "from": self.source}
        if self.unit:
            out["unit"] = self.unit
        for k in ("low", "high", "equals"):
            if getattr(self, k) is not None:
                out[k] = getattr(self, k)
        if self.description:
            out["description"] = self.description
        return out

    def limits_text(self) -> str:
        if self.equals is not None:
            return f"== {self.equals}"
        lo = "-inf" if self.low is None else f"{self.low:g}"
        hi = "+inf" if self.high is None else f"{self.high:g}"
        return f"[{lo}, {hi}]"


@dataclass
class MeasuredValue:
    """A measurement judged on a record: its value, whether it passed, its margin."""

    measurement: Measurement
    value: Any
    passed: bool
    note: str = ""
    # signed distance to the nearest limit in the measurement's unit: >= 0 inside, < 0 outside;
    # -inf when there is no value. `equals`: 0 when it holds; else -1 for a true/false or named
    # value (it has no distance), -|value - target| for a number.
    margin: float = math.nan

    def to_json(self) -> dict:
        m = self.measurement
        v = self.value
        if isinstance(v, float) and not math.isfinite(v):
            v = None
        return {"name": m.name, "value": v, "unit": m.unit, "low": m.low, "high": m.high,
                "equals": m.equals, "passed": self.passed, "from": m.source, "note": self.note,
                "margin": self.margin if math.isfinite(self.margin) else None}


def _err(where: str, msg: str) -> MeasurementError:
    return MeasurementError(f"{where}: {msg}")


def parse_source(text: str, where: str, values: dict | None = None) -> tuple[str | None, str, tuple]:
    """(metric or None, channel ref(s), numeric arguments); `values`: the scenario's resolved
    sections, which a numeric argument may name (`settled_error(plant.theta2, firmware.set_point)`)."""
    m = _CALL.match(text)
    if m:
        fn, ref, rest = m.group(1), m.group(2), m.group(3)
        if fn not in METRICS:
            import difflib   # only for a suggestion in an error: not at every import
            close = difflib.get_close_matches(fn, METRICS, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise _err(where, f"unknown function {fn!r}{hint}; known: {', '.join(METRICS)}")
        parts = [x.strip() for x in rest.split(",") if x.strip()]
        n_ch = METRICS[fn].channels
        refs = [ref]
        while len(refs) < n_ch and parts and _IS_REF.fullmatch(parts[0]):
            refs.append(parts.pop(0))
        if len(refs) != n_ch:
            raise _err(where, f"{fn}() takes {n_ch} channels (group.signal), got {len(refs)}")
        ref = ",".join(refs)
        args = [_argument(a, fn, values, where) for a in parts]
        lo, hi = METRICS[fn].n_numbers
        if not lo <= len(args) <= hi:
            count = f"{lo}" if lo == hi else f"{lo}..{hi}"
            names = f" ({METRICS[fn].numbers})" if METRICS[fn].numbers else ""
            raise _err(where, f"{fn}() takes a channel and {count} number(s){names}, "
                              f"got {len(args)}")
        return fn, ref, tuple(args)
    m = _REF.match(text)
    if m:
        return None, m.group(1), ()
    raise _err(where, f"{text!r} is neither FUNCTION(group.signal[, numbers]) nor group.name "
                      f"(e.g. 'max(plant.F_orthogonal)', 'answers.missing')")


def _argument(text: str, fn: str, values: dict | None, where: str) -> float:
    """A number, or a scenario value by its dotted name: a measurement compares with the value the
    scenario declares (firmware.set_point) instead of repeating it as a literal."""
    if _NUMBER.fullmatch(text):
        return float(text)
    if not _VALUE_NAME.fullmatch(text):
        raise _err(where, f"argument {text!r} of {fn}() is not a number or a scenario value "
                          f"(section.key, e.g. firmware.set_point)")
    if values is None:
        raise _err(where, f"argument {text} of {fn}() names a scenario value: only a scenario "
                          f"file gives it")
    return scenario_value(values, text, where)


def scenario_value(values: dict, name: str, where: str) -> float:
    """The number `section.key[.key]` of a resolved scenario (SI, as the scenario holds it)."""
    node = values
    for part in name.split("."):
        if not isinstance(node, dict) or part not in node:
            raise _err(where, f"{name} is not set in this scenario (a measurement can name only a "
                              f"number the scenario gives)")
        node = node[part]
    if isinstance(node, bool) or not isinstance(node, (int, float)) or not math.isfinite(node):
        raise _err(where, f"{name} is {node!r}, not a number")
    return float(node)


def parse_measurement(table: dict, where: str = "measurements[0]",
                      values: dict | None = None) -> Measurement:
    """A checked Measurement; `values`: the scenario's resolved sections its arguments may name."""
    if not isinstance(table, dict):
        raise _err(where, "must be a table with name, from, unit and limits")
    unknown = [k for k in table if k not in KEYS]
    if unknown:
        import difflib   # only for a suggestion in an error: not at every import
        close = difflib.get_close_matches(unknown[0], KEYS, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise _err(f"{where}.{unknown[0]}", f"unknown key{hint}; keys are {', '.join(KEYS)}")
    for k in ("name", "from"):
        if not isinstance(table.get(k), str) or not table[k].strip():
            raise _err(f"{where}.{k}", "required text")
    unit = table.get("unit", "")
    if not isinstance(unit, str):
        raise _err(f"{where}.unit", "must be text")
    limits = {}
    for k in ("low", "high"):
        v = table.get(k)
        if v is None:
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v):
            raise _err(f"{where}.{k}", f"must be a number, got {v!r}")
        limits[k] = float(v)
    equals = table.get("equals")
    if equals is not None and limits:
        raise _err(f"{where}.equals", "give equals or low/high, not both")
    if equals is None and not limits:
        raise _err(where, "needs limits: low and/or high, or equals")
    if "low" in limits and "high" in limits and limits["low"] > limits["high"]:
        raise _err(f"{where}.low", f"low {limits['low']:g} is above high {limits['high']:g}")
    fn, ref, args = parse_source(table["from"], f"{where}.from", values)
    return Measurement(table["name"], table["from"], unit, limits.get("low"), limits.get("high"),
                       equals, table.get("description", ""), fn, ref, args)


def _unit_factor(m: Measurement, si: str, where: str) -> float:
    if m.unit == si:
        return 1.0
    f = UNIT_FACTORS.get((si, m.unit))
    if f is None:
        raise _err(f"{where}.unit", f"{m.unit!r} does not match {m.source} (its unit is "
                                    f"{si!r}{'; or ' + ', '.join(repr(d) for s, d in UNIT_FACTORS if s == si) if any(s == si for s, _ in UNIT_FACTORS) else ''})")
    return f


def _refs(m: Measurement) -> list[str]:
    return m.ref.split(",")


def result_unit(m: Measurement, source: ChannelSource) -> str:
    if m.metric is None:
        try:
            return source.unit(m.ref)
        except KeyError:
            return ""
    return METRICS[m.metric].unit(source.unit(_refs(m)[0]))


def check(m: Measurement, source: ChannelSource, where: str) -> None:
    """Raise MeasurementError when the measurement names a channel or unit the run does not have."""
    if m.metric is None:
        try:
            source.scalar(m.ref)
            return
        except KeyError:
            pass
    units = []
    for ref in _refs(m):
        try:
            units.append(source.unit(ref))
        except KeyError:
            raise _err(f"{where}.from", f"no channel or counter {ref!r} in this run") from None
    if len(set(units)) > 1:
        raise _err(f"{where}.from", f"{' and '.join(_refs(m))} have different units "
                                    f"({' vs '.join(repr(u) for u in units)})")
    if m.equals is None or m.unit:
        _unit_factor(m, result_unit(m, source), where)


def _value(m: Measurement, source: ChannelSource):
    if m.metric is None:
        try:
            return source.scalar(m.ref)
        except KeyError:
            t, v = source.channel(m.ref)
            return float(v[-1]) if len(v) else math.nan
    refs = _refs(m)
    t, v = source.channel(refs[0])
    if len(refs) == 2:
        tb, vb = source.channel(refs[1])
        if len(t) == 0 or len(tb) == 0:
            return math.nan
        return METRICS[m.metric].fn(t, v, np.interp(t, tb, np.asarray(vb, dtype=float)), *m.args)
    return METRICS[m.metric].fn(t, v, *m.args)


def resolve_equals(m: Measurement, source: ChannelSource):
    eq = m.equals
    if isinstance(eq, str):
        choices = getattr(source, "choices", None)
        names = choices(m.ref) if choices else {}
        by_name = {name: code for code, name in names.items()}
        if eq not in by_name:
            raise MeasurementError(f"measurement {m.name}: equals {eq!r} is not a value of {m.ref}"
                                   f"{' (' + ', '.join(by_name) + ')' if by_name else ''}")
        return by_name[eq], names
    if isinstance(eq, bool):
        return float(eq), {}
    return float(eq), {}


def limit_margin(m: Measurement, value: float) -> float:
    """Signed distance from `value` to the nearest of m's low/high limits (positive inside)."""
    if not math.isfinite(value):
        return -math.inf
    sides = [value - m.low] if m.low is not None else []
    if m.high is not None:
        sides.append(m.high - value)
    return min(sides)


def equals_margin(m: Measurement, ok: bool, raw, want: float) -> float:
    """0 when m's `equals` holds; -1 for a true/false or named value that does not (it has no
    distance), -|raw - want| for a number."""
    if ok:
        return 0.0
    if raw is None or not math.isfinite(float(raw)):
        return -math.inf
    if isinstance(m.equals, (bool, str)):
        return -1.0
    return -abs(float(raw) - want)


def evaluate(measurements: list[Measurement], source: ChannelSource) -> list[MeasuredValue]:
    out = []
    for i, m in enumerate(measurements):
        where = f"measurements[{i}] ({m.name})"
        check(m, source, where)
        raw = _value(m, source)
        if m.equals is not None:
            want, names = resolve_equals(m, source)
            ok = raw is not None and math.isfinite(float(raw)) and float(raw) == want
            shown = names.get(int(raw), raw) if names and math.isfinite(float(raw)) else raw
            if isinstance(m.equals, bool) and math.isfinite(float(raw)):
                shown = bool(raw > 0.5)
                ok = shown == m.equals
            out.append(MeasuredValue(m, shown, bool(ok), margin=equals_margin(m, bool(ok), raw, want)))
            continue
        value = float(raw) * _unit_factor(m, result_unit(m, source), where)
        if not math.isfinite(value):
            out.append(MeasuredValue(m, value, False, "no value (the event never happened)",
                                     margin=-math.inf))
            continue
        ok = (m.low is None or value >= m.low) and (m.high is None or value <= m.high)
        out.append(MeasuredValue(m, value, ok, margin=limit_margin(m, value)))
    return out
