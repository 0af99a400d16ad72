"""The sampling campaign: N seeded samples of the box, the table, the worst runs, the plots.

    result = run_campaign(plan)      # writes DIR/campaign.json, samples.parquet/.csv, plots, worst/
"""

from __future__ import annotations

import math
import shutil
import time

from bench.campaign import plots, table
from bench.campaign.engines import open_engine
from bench.campaign.plan import Plan
from bench.campaign.progress import Progress
from bench.campaign.report import CAMPAIGN_FILE, summary, worst_rows
from bench.campaign.samples import MARGIN_SUFFIX, SAMPLE, sample_dir_name
from bench.files import make_dir, write_json

TABLE_PARQUET, TABLE_CSV = "samples.parquet", "samples.csv"
WORST_DIR = "worst"


def run_rows(engine, tasks, label: str, stream=None) -> list[dict]:
    """Every task's row through an open engine, sorted by index, with progress on stderr."""
    progress = Progress(label, len(tasks), stream)
    rows: list[dict] = []
    for chunk in engine.map(tasks):
        rows += chunk
        progress.update(chunk)
    return sorted(rows, key=lambda r: r[SAMPLE])


def same_measurements(a: dict, b: dict, measurements) -> bool:
    """The rows agree on every measurement's value and margin (NaN equal to NaN)."""
    def same(x, y):
        if isinstance(x, float) and isinstance(y, float):
            return x == y or (math.isnan(x) and math.isnan(y))
        return x == y
    return all(same(a[n], b[n]) and same(a[n + MARGIN_SUFFIX], b[n + MARGIN_SUFFIX])
               for n in (m.name for m in measurements)) and a["passed"] == b["passed"]


def rerun_worst(plan: Plan, rows: list[dict]) -> tuple[dict[int, str], dict[int, bool]]:
    """The worst samples again, archive on, into DIR/worst/sample-NNNNNN; whether each
    reproduced its row."""
    folder = plan.out / WORST_DIR
    shutil.rmtree(folder, ignore_errors=True)   # an earlier campaign's worst runs
    wanted = sorted({r[SAMPLE] for r in worst_rows(rows, plan.runner.measurements).values()})
    by_index = {r[SAMPLE]: r for r in rows}
    runs, reproduced = {}, {}
    for i in wanted:
        rel = f"{WORST_DIR}/{sample_dir_name(i)}"
        again = plan.runner.run(i, {k: by_index[i][k] for k in plan.box.keys()},
                                out_dir=plan.out / rel, record=True)
        runs[i] = rel
        reproduced[i] = same_measurements(by_index[i], again, plan.runner.measurements)
    return runs, reproduced


def _units(plan: Plan) -> dict[str, str]:
    from bench.plant import plant_variables
    variables = plant_variables()
    out = {}
    for key in plan.box.keys():
        section, name = key.split(".", 1)
        var = variables.get(name if section == "plant" else f"{name}_0")
        out[key] = (var.unit or "") if var else ""
    return out


def write_table(plan: Plan, rows: list[dict], parquet: str, csv: str, meta: dict) -> None:
    keys, ms = plan.box.keys(), plan.runner.measurements
    table.write_parquet(plan.out / parquet, rows, keys, ms, _units(plan),
                        {k: str(v) for k, v in meta.items()})
    table.write_csv(plan.out / csv, rows, keys, ms)


def describe(plan: Plan) -> dict:
    """The campaign's inputs, as campaign.json and search.json state them."""
    scn = plan.runner.base
    unc = plan.spec.uncertainty
    return {"scenario": scn.name, "scenario_arg": plan.spec.scenario, "sets": list(plan.spec.sets),
            "faults": list(plan.spec.faults), "firmware": plan.spec.rung, "seed": plan.spec.seed,
            "uncertainty": {"name": unc.name, "description": unc.description,
                            "box": [d.to_json() for d in plan.box.dimensions]}}


def run_campaign(plan: Plan, stream=None) -> dict:
    make_dir(plan.out)
    t0 = time.monotonic()
    tasks = [(i, None) for i in range(plan.samples)]
    with open_engine(plan.engine, plan.spec, plan.workers, plan.address) as engine:
        rows = run_rows(engine, tasks, f"campaign {plan.runner.base.name}", stream)
    wall = time.monotonic() - t0
    runs, reproduced = rerun_worst(plan, rows)
    write_table(plan, rows, TABLE_PARQUET, TABLE_CSV,
                {"scenario": plan.runner.base.name, "seed": plan.spec.seed,
                 "uncertainty": plan.spec.uncertainty.name})
    title = f"{plan.runner.base.name}, {plan.spec.uncertainty.name}, {len(rows)} samples"
    plots.pass_fail(plan.out / plots.PASS_FAIL_PNG, rows, plan.box, title)
    labels = {}
    for name, row in worst_rows(rows, plan.runner.measurements).items():
        labels.setdefault(row[SAMPLE], []).append(name)
    plots.worst_cases(plan.out / plots.WORST_PNG,
                      [(f"sample {i} (worst {', '.join(labels[i])})", plan.out / runs[i])
                       for i in sorted(runs)], plan.runner.base, title)
    result = {**describe(plan), **summary(rows, plan.runner.measurements, plan.box, runs),
              "worst_reproduced": all(reproduced.values()),
              "engine": plan.engine, "workers": plan.workers, "wall_s": wall,
              "sample_s": wall * plan.workers / len(rows),
              "files": {"table": [TABLE_PARQUET, TABLE_CSV],
                        "plots": [plots.PASS_FAIL_PNG, plots.WORST_PNG],
                        "worst_runs": [runs[i] for i in sorted(runs)]}}
    write_json(plan.out / CAMPAIGN_FILE, result)
    return result
