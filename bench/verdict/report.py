"""The run's verdict: verdict.json (one typed record), junit.xml (testcase `run`, then one per
measurement; docs/loop.md "JUnit" says what a CI system shows of it)."""

from __future__ import annotations

import math
import re
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

from bench.files import write_json, write_text
from bench.verdict.measurements import MeasuredValue


@dataclass
class Verdict:
    """A run's verdict: its measurements, why it ended, its times and answers (verdict.json)."""

    scenario: str
    firmware: str
    seed: int
    measurements: list[MeasuredValue] = field(default_factory=list)
    reason: str = ""                 # why the run ended as it did ("" when it ran to the end)
    run_failed: bool = False         # the run itself failed (firmware lost, bench error)
    bench_s: float = 0.0
    wall_s: float = 0.0
    answers: dict[str, int] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)
    ended_at: float = field(default_factory=time.time, compare=False)   # epoch s (JUnit timestamp)

    @property
    def passed(self) -> bool:
        return not self.run_failed and bool(self.measurements) and all(m.passed for m in self.measurements)

    def failed_names(self) -> list[str]:
        return [m.measurement.name for m in self.measurements if not m.passed]

    def full_reason(self) -> str:
        if self.run_failed:
            return self.reason
        if not self.measurements:
            return "no measurements declared: nothing decided the verdict"
        bad = self.failed_names()
        if bad:
            return f"measurement(s) out of limits: {', '.join(bad)}" + (f"; {self.reason}" if self.reason else "")
        return self.reason or "all measurements within limits"

    def to_json(self) -> dict:
        return {"passed": self.passed, "reason": self.full_reason(),
                "measurements": [m.to_json() for m in self.measurements],
                "scenario": self.scenario, "firmware": self.firmware, "seed": self.seed,
                "bench_s": self.bench_s, "wall_s": self.wall_s, "answers": dict(self.answers),
                **self.extra}

    def write(self, out_dir: Path) -> None:
        write_json(Path(out_dir) / "verdict.json", self.to_json())
        write_text(Path(out_dir) / "junit.xml", junit_text([self]))


def _fmt(v) -> str:
    if isinstance(v, float):
        return "n/a" if not math.isfinite(v) else f"{v:.4g}"
    return str(v)


def _margin(m: MeasuredValue) -> str:
    """The margin with its sign, so a pass by a hair reads as one (+0.1); -inf: no value."""
    return "n/a" if math.isnan(m.margin) else f"{m.margin:+.4g}"


@dataclass(frozen=True)
class RunError:
    """A scenario that produced no verdict: bad input or a set-up that failed (`kind` names the
    error class, e.g. UserInputError) or a suite interrupted while it ran (kind "Interrupted")."""
    scenario: str
    rung: str
    kind: str
    message: str
    wall_s: float = 0.0
    detail: str = ""                 # the error's text, when more than its message
    ended_at: float = field(default_factory=time.time)


# JUnit `type` of each way a testcase goes wrong: what a CI system groups failures by.
OUT_OF_LIMITS, NO_MEASUREMENTS, FIRMWARE_LOST = "OutOfLimits", "NoMeasurements", "FirmwareLost"
RUN_CASE = "run"   # the testcase of the run itself: it carries the run's wall time


def _timestamp(ended_at: float, wall_s: float) -> str:
    """ISO 8601 local time of the run's start, to the second (Ant's JUnit schema pattern)."""
    return datetime.fromtimestamp(ended_at - wall_s).strftime("%Y-%m-%dT%H:%M:%S")


def _measurement_text(m: MeasuredValue) -> str:
    unit = f" {m.measurement.unit}" if m.measurement.unit else ""
    return (f"{m.measurement.name}: {m.measurement.source} = {_fmt(m.value)}{unit} "
            f"(limits {m.measurement.limits_text()}{unit}, margin {_margin(m)}{unit})"
            + (f"; {m.note}" if m.note else ""))


def _run_text(v: Verdict) -> str:
    lines = [f"{v.scenario} @ {v.firmware}, seed {v.seed}: {v.bench_s:.3f} s bench time in "
             f"{v.wall_s:.3f} s wall time", f"verdict: {'PASSED' if v.passed else 'FAILED'}: "
             f"{v.full_reason()}"]
    return "\n".join(lines + [_measurement_text(m) for m in v.measurements])


# Characters XML 1.0 cannot hold (C0 controls but tab and newline, lone surrogates, U+FFFE/F):
# written as \xNN, so any message (a user's file name, a firmware's text) makes a valid report.
_NOT_XML = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\ud800-\udfff\ufffe\uffff]")


def _xml_text(text: str) -> str:
    return _NOT_XML.sub(lambda m: f"\\x{ord(m.group()):02x}", str(text))


def _element(tag: str, attrs=(), text: str | None = None, parent=None):
    """<tag> with `attrs` in their order (what the report shows first), `text` when not empty."""
    el = ET.Element(tag) if parent is None else ET.SubElement(parent, tag)
    for k, v in attrs:
        el.set(k, _xml_text(v))
    if text:
        el.text = _xml_text(text)
    return el


def _result(parent, tag: str, message: str, type_: str | None = None, text: str | None = None):
    """<failure>/<error>/<skipped>: a message and a type when given, the full text inside."""
    attrs = ([("message", message)] if message else []) + ([("type", type_)] if type_ else [])
    return _element(tag, attrs, text, parent)


def _case(suite, name: str, classname: str, seconds: float, result=None, out: str = ""):
    """One <testcase>: its time to the ms, its result (tag, message, type, text) if any, then
    its <system-out>."""
    case = _element("testcase", [("name", name), ("classname", classname),
                                 ("time", str(float(round(seconds, 3))))], parent=suite)
    if result is not None:
        _result(case, *result)
    if out:
        _element("system-out", text=out, parent=case)
    return case


def _suite(root, name: str, rung: str, ended_at: float, wall_s: float, cases):
    """<testsuite>: its counts and time (the sum of its testcases', to the ms) from `cases`,
    (name, classname, seconds, result, out) each."""
    kinds = [c[3][0] if c[3] is not None else None for c in cases]
    seconds = round(sum(float(round(c[2], 3)) for c in cases), 3)
    suite = _element("testsuite", [("name", f"{name}@{rung}"),
                                   ("timestamp", _timestamp(ended_at, wall_s)),
                                   ("tests", str(len(cases))), ("errors", str(kinds.count("error"))),
                                   ("failures", str(kinds.count("failure"))),
                                   ("skipped", str(kinds.count("skipped"))),
                                   ("time", str(seconds))], parent=root)
    for c in cases:
        _case(suite, *c)
    return suite


def _verdict_cases(v: Verdict) -> list[tuple]:
    """The run as testcase `run` (its wall time; an <error> when the firmware was lost, a
    <failure> when nothing was measured) and one testcase per measurement (a <failure> out of
    limits; <skipped> on a lost run, whose record stops short)."""
    where = f"{v.scenario}@{v.firmware}"
    run_result = None
    if v.run_failed:
        run_result = ("error", v.full_reason(), FIRMWARE_LOST, _run_text(v))
    elif not v.measurements:
        run_result = ("failure", v.full_reason(), NO_MEASUREMENTS, _run_text(v))
    cases = [(RUN_CASE, where, v.wall_s, run_result, _run_text(v))]
    for m in v.measurements:
        text = _measurement_text(m)
        result = None
        if v.run_failed:
            result = ("skipped", f"not judged: {v.full_reason()}")
        elif not m.passed:
            result = ("failure", f"{text}; verdict: {v.full_reason()}", OUT_OF_LIMITS,
                      f"{text}\nverdict: FAILED: {v.full_reason()}")
        cases.append((m.measurement.name, where, 0.0, result,
                      f"{text}\nverdict: {'PASSED' if v.passed else 'FAILED'}: {v.full_reason()}"))
    return cases


def _error_cases(e: RunError) -> list[tuple]:
    return [(RUN_CASE, f"{e.scenario}@{e.rung}", e.wall_s,
             ("error", e.message, e.kind, e.detail or e.message), e.detail or e.message)]


def junit_text(verdicts: list[Verdict], suite_name: str = "bench",
               errors: list[RunError] = ()) -> str:
    """One testsuite per verdict, then one per scenario that gave none (`errors`), as the
    Jenkins/Surefire junit-10.xsd has it: counts, time and timestamp on each suite, time on each
    testcase (they add up to the suite's), a `type` on every failure and error; no `skipped` on
    <testsuites> (the schema has none)."""
    root = _element("testsuites", [("name", suite_name)])
    suites = [_suite(root, v.scenario, v.firmware, v.ended_at, v.wall_s, _verdict_cases(v))
              for v in verdicts]
    suites += [_suite(root, e.scenario, e.rung, e.ended_at, e.wall_s, _error_cases(e))
               for e in errors]
    for key in ("tests", "failures", "errors"):
        root.set(key, str(sum(int(s.get(key)) for s in suites)))
    root.set("time", str(round(sum(float(s.get("time")) for s in suites), 3)))
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def write_junit(path, verdicts: list[Verdict], suite_name: str = "bench",
                errors: list[RunError] = ()) -> Path:
    return write_text(path, junit_text(verdicts, suite_name, errors))


def summary_lines(v: Verdict, out_dir: Path | None = None) -> list[str]:
    lines = [f"{v.scenario} @ {v.firmware}, seed {v.seed}: {v.bench_s:.2f} s bench time in "
             f"{v.wall_s:.2f} s wall time"]
    if v.answers:
        lines.append("answers: " + ", ".join(f"{k} {n}" for k, n in v.answers.items()))
    width = max([len(m.measurement.name) for m in v.measurements] + [10])
    for m in v.measurements:
        mark = "pass" if m.passed else "FAIL"
        lines.append(f"  {mark}  {m.measurement.name:<{width}}  {_fmt(m.value):>10} "
                     f"{m.measurement.unit:<5} {m.measurement.limits_text():<16} margin "
                     f"{_margin(m):>9} {m.measurement.unit}".rstrip()
                     + (f"  ({m.note})" if m.note else ""))
    lines.append(("PASSED" if v.passed else "FAILED") + f": {v.full_reason()}")
    if out_dir is not None:
        lines.append(f"run folder: {out_dir}")
    return lines
