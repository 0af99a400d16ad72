"""The run's verdict: verdict.json (one typed record), junit.xml (testcase `run`, then one per
measurement; docs/loop.md "JUnit" says what a CI system shows of it)."""

from __future__ import annotations

import math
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


def _suite(name: str, rung: str, ended_at: float, wall_s: float):
    from junitparser import TestSuite
    suite = TestSuite(f"{name}@{rung}")
    suite.timestamp = _timestamp(ended_at, wall_s)
    return suite


def _case(name: str, classname: str, seconds: float, result=None, out: str = ""):
    from junitparser import TestCase
    case = TestCase(name, classname=classname, time=round(seconds, 3))
    if result is not None:
        case.result = [result]
    if out:
        case.system_out = out
    return case


def _verdict_suite(v: Verdict):
    """The run as testcase `run` (its wall time; an <error> when the firmware was lost, a
    <failure> when nothing was measured) and one testcase per measurement (a <failure> out of
    limits; <skipped> on a lost run, whose record stops short)."""
    from junitparser import Error, Failure, Skipped
    where = f"{v.scenario}@{v.firmware}"
    suite = _suite(v.scenario, v.firmware, v.ended_at, v.wall_s)
    run_result = None
    if v.run_failed:
        run_result = Error(v.full_reason(), FIRMWARE_LOST)
    elif not v.measurements:
        run_result = Failure(v.full_reason(), NO_MEASUREMENTS)
    if run_result is not None:
        run_result.text = _run_text(v)
    suite.add_testcase(_case(RUN_CASE, where, v.wall_s, run_result, _run_text(v)))
    for m in v.measurements:
        text = _measurement_text(m)
        result = None
        if v.run_failed:
            result = Skipped(f"not judged: {v.full_reason()}")
        elif not m.passed:
            result = Failure(f"{text}; verdict: {v.full_reason()}", OUT_OF_LIMITS)
            result.text = f"{text}\nverdict: FAILED: {v.full_reason()}"
        suite.add_testcase(_case(m.measurement.name, where, 0.0, result,
                                 f"{text}\nverdict: {'PASSED' if v.passed else 'FAILED'}: "
                                 f"{v.full_reason()}"))
    return suite


def _error_suite(e: RunError):
    from junitparser import Error
    suite = _suite(e.scenario, e.rung, e.ended_at, e.wall_s)
    result = Error(e.message, e.kind)
    result.text = e.detail or e.message
    suite.add_testcase(_case(RUN_CASE, f"{e.scenario}@{e.rung}", e.wall_s, result,
                             e.detail or e.message))
    return suite


def junit_text(verdicts: list[Verdict], suite_name: str = "bench",
               errors: list[RunError] = ()) -> str:
    """One testsuite per verdict, then one per scenario that gave none (`errors`), as the
    Jenkins/Surefire junit-10.xsd has it: counts, time and timestamp on each suite, time on each
    testcase (they add up to the suite's), a `type` on every failure and error."""
    from junitparser import JUnitXml
    root = JUnitXml(suite_name)
    for suite in [*(_verdict_suite(v) for v in verdicts), *(_error_suite(e) for e in errors)]:
        suite.update_statistics()
        root.add_testsuite(suite)
    root.update_statistics()
    tree = ET.fromstring(root.tostring())
    tree.attrib.pop("skipped", None)   # junit-10.xsd has no `skipped` on <testsuites>
    ET.indent(tree)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(tree, encoding="unicode") + "\n"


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
