"""The run's verdict: verdict.json (one typed record), junit.xml (one testcase per measurement)."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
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


def junit_text(verdicts: list[Verdict], suite_name: str = "bench",
               interrupted: tuple[str, str] | None = None) -> str:
    """One testsuite per verdict; `interrupted` (scenario, rung): the run a Ctrl-C or SIGTERM
    stopped, one more testsuite whose testcase is an error."""
    root = ET.Element("testsuites", name=suite_name)
    for v in verdicts:
        cases = v.measurements or []
        failures = sum(not m.passed for m in cases) + (1 if v.run_failed else 0)
        suite = ET.SubElement(root, "testsuite", name=f"{v.scenario}@{v.firmware}",
                              tests=str(len(cases) + (1 if v.run_failed or not cases else 0)),
                              failures=str(failures if cases or v.run_failed else 1),
                              time=f"{v.wall_s:.3f}")
        ET.SubElement(suite, "properties")
        props = suite.find("properties")
        for k, val in (("seed", v.seed), ("bench_s", f"{v.bench_s:.3f}"), ("reason", v.full_reason())):
            ET.SubElement(props, "property", name=k, value=str(val))
        if v.run_failed or not cases:
            case = ET.SubElement(suite, "testcase", classname=v.scenario, name="run")
            ET.SubElement(case, "failure", message=v.full_reason()).text = v.full_reason()
        for m in cases:
            case = ET.SubElement(suite, "testcase", classname=v.scenario, name=m.measurement.name)
            ET.SubElement(ET.SubElement(case, "properties"), "property", name="margin",
                          value=_margin(m))
            text = (f"{m.measurement.source} = {_fmt(m.value)} {m.measurement.unit} "
                    f"(limits {m.measurement.limits_text()}, margin {_margin(m)})")
            if not m.passed:
                ET.SubElement(case, "failure", message=text).text = m.note or text
            else:
                ET.SubElement(case, "system-out").text = text
    if interrupted is not None:
        name, rung = interrupted
        suite = ET.SubElement(root, "testsuite", name=f"{name}@{rung}", tests="1", failures="0",
                              errors="1")
        case = ET.SubElement(suite, "testcase", classname=name, name="run")
        ET.SubElement(case, "error", message="interrupted").text = \
            "the suite was interrupted (Ctrl-C or SIGTERM) while this scenario ran"
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def write_junit(path, verdicts: list[Verdict], suite_name: str = "bench",
                interrupted: tuple[str, str] | None = None) -> Path:
    return write_text(path, junit_text(verdicts, suite_name, interrupted))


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
