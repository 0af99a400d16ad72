"""One sample: the scenario at a point of the box, run and judged, as one table row.

A `SampleRunner` is made once per worker process (it loads the scenario and resolves the box
once); `run(index)` runs sample `index` at its seeded point, `run(index, values)` at a given
point (the search's). Runs go to `run_sample` (nothing written, on the worker's one plant
instance, restarted at each point) in a scratch folder that is deleted after each sample; only
the row is kept.
"""

from __future__ import annotations

import math
import os
import shlex
import shutil
from dataclasses import dataclass
from pathlib import Path

from bench.campaign.feasible import MAX_DRAWS, StartCheck
from bench.campaign.sampling import sample_point
from bench.campaign.uncertainty import Uncertainty, resolve_box
from bench.errors import BenchError

# The table's own columns; a measurement may not take one of these names.
SAMPLE, DRAW, PASSED, REASON, RERUN = "sample", "draw", "passed", "reason", "rerun"
RESERVED = (SAMPLE, DRAW, PASSED, REASON, RERUN)
MARGIN_SUFFIX = ".margin"
BENCH_ERROR = "bench error: "     # a reason's start when the point could not be run at all


def is_bench_error(row: dict) -> bool:
    """The sample did not run (the plant refused the point, the firmware did not start): it
    failed, but it says nothing about the scenario."""
    return row[REASON].startswith(BENCH_ERROR)


@dataclass(frozen=True)
class CampaignSpec:
    """What every worker needs to run any sample (picklable, hashable: Ray caches by it)."""

    scenario: str                 # as given: a built-in name or a path
    sets: tuple[str, ...]         # the campaign's own --set items (the nominal scenario)
    faults: tuple[str, ...]       # --faults files
    seed: int                     # sampling seed, and every run's scenario seed
    rung: str
    uncertainty: Uncertainty
    scratch: str                  # where runs write while they run


def load_base(spec: CampaignSpec):
    """The nominal scenario: the file or built-in with the campaign's --faults, --set and seed."""
    from bench.scenario.builtin import load_scenario
    return load_scenario(spec.scenario, spec.sets, spec.faults, spec.seed)


def overrides(values: dict[str, float]) -> list[str]:
    """`--set` items for a point; repr() round-trips a float exactly."""
    return [f"{k}={float(v)!r}" for k, v in values.items()]


def sample_dir_name(index: int) -> str:
    return f"sample-{index:06d}"


def rerun_command(spec: CampaignSpec, values: dict[str, float], out: str) -> str:
    """The `bench run` command line that runs this point alone, from the folder the campaign
    was started in (the scenario and files as the campaign was given them) into `out`; it does
    not name the campaign's folder, so the table depends on the scenario, box and seed alone."""
    args = ["bench", "run", spec.scenario, "--firmware", spec.rung, "--seed", str(spec.seed)]
    for f in spec.faults:
        args += ["--faults", f]
    keys = set(values)
    for item in spec.sets:
        if item.partition("=")[0].strip() not in keys:
            args += ["--set", item]
    for item in overrides(values):
        args += ["--set", item]
    return shlex.join(args + ["--out", out])


def _cell(value):
    """A measured value as a table cell: bool, text (a named value) or float."""
    if isinstance(value, (bool, str)) or value is None:
        return value
    return float(value)


class SampleRunner:
    def __init__(self, spec: CampaignSpec):
        self.spec = spec
        self.base = load_base(spec)
        self.box = resolve_box(spec.uncertainty, self.base)
        self.measurements = self.base.measurements
        self.scratch = Path(spec.scratch) / f"worker-{os.getpid()}"
        self.start_check = StartCheck()
        self._last_scenario = None

    def using(self, spec: CampaignSpec) -> "SampleRunner":
        """This runner under a spec that differs in rung, scratch or out only (no reload)."""
        import copy
        new = copy.copy(self)
        new.spec, new.scratch = spec, Path(spec.scratch) / f"worker-{os.getpid()}"
        new.start_check = StartCheck()
        return new

    def point(self, index: int) -> tuple[dict[str, float], int | None]:
        """Sample `index`'s point and its draw: the first draw the plant can start from (draws
        with an impossible start pose are put back), or the last draw and None after MAX_DRAWS."""
        for draw in range(MAX_DRAWS):
            values = sample_point(self.box, self.spec.seed, index, draw)
            if self.start_check.refusal(self.scenario_at(values)) is None:
                return values, draw
        return values, None

    def scenario_at(self, values: dict[str, float]):
        """The scenario at a point; the last one is kept (the start check and the run of a
        sample resolve the same point, ~5 ms each)."""
        key = tuple(values.items())
        if self._last_scenario is None or self._last_scenario[0] != key:
            self._last_scenario = (key, self.base.with_overrides(overrides(values)))
        return self._last_scenario[1]

    def run(self, index: int, values: dict[str, float] | None = None, *,
            out_dir: Path | None = None, record: bool = False) -> dict:
        """Sample `index` (at `values`, else at its seeded point) as a row. `out_dir` keeps the
        run folder (with `record`, its archive too); otherwise the run's files are removed."""
        from bench.run import run_sample, run_scenario
        draw = 0
        if values is None:
            values, draw = self.point(index)
        else:
            values = dict(values)
        rerun = rerun_command(self.spec, values, f"{self.base.name}-{sample_dir_name(index)}")
        if draw is None:
            return self.row(index, values, None, f"{BENCH_ERROR}no start pose the plant accepts "
                                                 f"in {MAX_DRAWS} draws", rerun, MAX_DRAWS)
        scn = self.scenario_at(values)
        folder = Path(out_dir) if out_dir is not None else self.scratch / sample_dir_name(index)
        try:
            # a sample without its archive keeps no wire frames (nor their digest): rows suffice
            keep = None if record else {"keep_frames": False}
            if out_dir is not None:     # a run folder kept: a run as `bench run` makes it
                verdict = run_scenario(scn, self.spec.rung, folder, record=record,
                                       loop_options=keep)
            else:   # only the row is kept: no files, and the worker's one plant instance
                folder.mkdir(parents=True, exist_ok=True)
                verdict = run_sample(scn, self.spec.rung, folder,
                                     plant=self.start_check.plant_at(scn), loop_options=keep)
        except BenchError as exc:   # the plant refused the point, the firmware could not start...
            return self.row(index, values, None, f"{BENCH_ERROR}{exc}", rerun, draw)
        finally:
            if out_dir is None:
                shutil.rmtree(folder, ignore_errors=True)
        return self.row(index, values, verdict, verdict.full_reason(), rerun, draw)

    def row(self, index: int, values: dict[str, float], verdict, reason: str, rerun: str,
            draw: int = 0) -> dict:
        row: dict = {SAMPLE: index, DRAW: draw, **values}
        measured = {m.measurement.name: m for m in verdict.measurements} if verdict else {}
        for m in self.measurements:
            got = measured.get(m.name)
            row[m.name] = _cell(got.value) if got else None
            row[m.name + MARGIN_SUFFIX] = got.margin if got else -math.inf
        row[PASSED] = bool(verdict is not None and verdict.passed)
        row[REASON] = reason
        row[RERUN] = rerun
        return row


def measurement_columns(measurements) -> list[str]:
    out = []
    for m in measurements:
        out += [m.name, m.name + MARGIN_SUFFIX]
    return out
