"""A campaign's inputs checked before any work: scenario, rung, uncertainty box, output folder,
engine. Every mistake is one UserInputError line (exit 2); nothing has run or been written yet.

    plan = prepare(scenario="damper", uncertainty="table-7.1", samples=1000, seed=0, out=DIR)
    plan.spec, plan.runner (a SampleRunner in this process), plan.box
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

from bench.campaign.engines import ENGINES, RAY_HINT, default_workers, ray_available
from bench.campaign.samples import RESERVED, CampaignSpec, SampleRunner
from bench.campaign.uncertainty import BUILTIN, load_uncertainty
from bench.errors import UserInputError
from bench.files import OutputPathError, check_output_dir

# What a campaign writes into its folder: a folder holding these (or nothing) may be reused.
OUTPUT_NAMES = ("campaign.json", "samples.parquet", "samples.csv", "pass_fail.png",
                "worst_cases.png", "worst", "search.json", "search.parquet", "search.csv",
                "falsified.toml", "falsified")
MIN_SEARCH_BUDGET = 6        # the nominal point and a population of 5


@dataclass
class Plan:
    spec: CampaignSpec
    runner: SampleRunner
    samples: int
    engine: str
    workers: int
    address: str | None
    out: Path
    search: bool = False

    @property
    def box(self):
        return self.runner.box


def _inputs(scn, unc_arg: str, faults) -> list[Path]:
    paths = [scn.path, *(Path(f) for f in faults)]
    if unc_arg != BUILTIN:
        paths.append(Path(unc_arg))
    if "plant.params_file" in scn.notes:
        paths.append(Path(scn.notes["plant.params_file"]))
    return [Path(p) for p in paths if p is not None]


def check_out(out: Path, inputs: list[Path]) -> None:
    """--out: a new or empty folder, or an earlier campaign's; holding none of the inputs."""
    check_output_dir(out, flag="--out", inputs=inputs)
    root = out.resolve()
    for src in inputs:
        if src.resolve().is_relative_to(root):
            raise OutputPathError(f"--out {out}: holds an input of this campaign ({src}); "
                                  f"choose another folder")
    if out.is_dir():
        foreign = sorted(p.name for p in out.iterdir() if p.name not in OUTPUT_NAMES)
        if foreign:
            raise OutputPathError(f"--out {out}: holds files that are not a campaign's "
                                  f"({', '.join(foreign[:3])}); give a new or empty folder")


def _check_engine(engine: str, workers: int, address: str | None, rung: str) -> None:
    from bench.loop.rungs import parse_rung
    if engine not in ENGINES:
        raise UserInputError(f"--engine {engine}: one of {', '.join(ENGINES)}")
    if address and engine != "ray":
        raise UserInputError("--address is for --engine ray (the cluster to join)")
    if engine == "ray" and not ray_available():
        raise UserInputError(f"--engine ray: ray is not installed ({RAY_HINT})")
    rung_def, _ = parse_rung(rung)
    if rung_def.takes_argument and workers > 1:
        raise UserInputError(f"--firmware {rung}: one board or program runs one sample at a "
                             f"time; use --workers 1")


def _check_corners(runner: SampleRunner) -> None:
    """The plant accepts the box's all-low and all-high corners (its cross-checks, e.g.
    lc1 <= l1, are the FMU's); a refused corner is bad input, not 1000 failed samples. The start
    pose stays nominal here: a pose the robot cannot be in is drawn again (feasible.py)."""
    from bench.plant import Plant, PlantError, default_fmu_path
    for which in ("low", "high"):
        values = {d.key: getattr(d, which) if not d.key.startswith("start.") else d.nominal
                  for d in runner.box.dimensions}
        scn = runner.scenario_at(values)
        try:
            Plant(default_fmu_path(), step=scn.plant_step, parameters=scn.plant_parameters).close()
        except PlantError as exc:
            raise UserInputError(f"--uncertainty {runner.spec.uncertainty.name}: the plant refuses "
                                 f"the box's all-{which} corner: {exc}") from None


def prepare(*, scenario: str, uncertainty: str, samples: int, seed: int, out: Path,
            sets=(), faults=(), firmware: str | None = None, engine: str = "local",
            workers: int | None = None, address: str | None = None,
            search: bool = False) -> Plan:
    from bench.loop.rungs import parse_rung
    from bench.run import preflight
    if samples < 1:
        raise UserInputError(f"--samples {samples}: must be >= 1")
    workers = default_workers() if workers is None else workers
    if workers < 1:
        raise UserInputError(f"--workers {workers}: must be >= 1")
    if firmware:
        parse_rung(firmware)
    unc = load_uncertainty(uncertainty)
    spec = CampaignSpec(scenario, tuple(sets), tuple(str(f) for f in faults), seed,
                        firmware or "sil", unc, scratch="")
    runner = SampleRunner(spec)           # loads the scenario and resolves the box: may refuse
    if firmware is None:
        spec = _with(spec, rung=runner.base["loop"]["rung"])
        runner = runner.using(spec)
    clash = [m.name for m in runner.measurements if m.name in RESERVED]
    if clash:
        raise UserInputError(f"measurement {clash[0]!r}: the name of a campaign column "
                             f"({', '.join(RESERVED)}); rename it")
    preflight(runner.base, spec.rung)
    _check_engine(engine, workers, address, spec.rung)
    if search:
        if not runner.box.varied():
            raise UserInputError(f"--search: the box of {unc.name} has no width here "
                                 f"(every spread is zero about this scenario's values)")
        if samples < MIN_SEARCH_BUDGET:
            raise UserInputError(f"--samples {samples}: --search needs at least "
                                 f"{MIN_SEARCH_BUDGET} evaluations")
    inputs = _inputs(runner.base, uncertainty, faults)
    check_out(Path(out), inputs)
    _check_corners(runner)
    return Plan(spec, runner, samples, engine, workers, address, Path(out), search)


def _with(spec: CampaignSpec, **changes) -> CampaignSpec:
    from dataclasses import replace
    return replace(spec, **changes)


def scratch_dir() -> str:
    """Where sample runs write while they run: tmpfs when there is one (a run's fsyncs are
    free there), else the system's temporary folder."""
    shm = Path("/dev/shm")
    base = str(shm) if shm.is_dir() and os.access(shm, os.W_OK) else None
    return tempfile.mkdtemp(prefix="bench-campaign-", dir=base)


def with_scratch(plan: Plan, scratch: str) -> Plan:
    plan.spec = _with(plan.spec, scratch=scratch)
    plan.runner = plan.runner.using(plan.spec)
    return plan
