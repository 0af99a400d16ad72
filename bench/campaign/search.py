"""Falsification: the smallest change within the uncertainty box that makes the scenario fail.

The search works in spread units: x_k in [-1, 1] is key k at nominal + x_k x its half-width, so
the box is exactly the optimiser's bounds. scipy's differential_evolution minimises

    passing point:  s(x) >= 0, the smallest margin of the limit measurements, each divided by
                    its margin at the nominal point (so 1 there, 0 at its limit, whatever the
                    unit; its limits' scale where the nominal margin is not positive): it
                    drives towards failing;
    failing point:  -1 + |x| / (2 sqrt(n)) in [-1, -0.5): below every passing point, and the
                    nearer the nominal the better (|x| the Euclidean norm in spread units).

Every evaluation is a row (search.parquet/.csv); the nominal point is evaluation 0. The failing
point nearest the nominal becomes falsified.toml (a resolved scenario: `bench run FILE` fails)
and its run folder falsified/.
"""

from __future__ import annotations

import math
import time

import numpy as np

from bench.campaign.engines import open_engine
from bench.campaign.plan import Plan
from bench.campaign.samples import MARGIN_SUFFIX, PASSED, SAMPLE, is_bench_error
from bench.campaign.study import describe, run_rows, write_table
from bench.files import make_dir, write_json, write_text

SEARCH_FILE = "search.json"
FALSIFIED_TOML, FALSIFIED_DIR = "falsified.toml", "falsified"
TABLE_PARQUET, TABLE_CSV = "search.parquet", "search.csv"
MIN_POPULATION = 5
BOUNDS = (-1.0, 1.0)        # the box in spread units: the optimiser's bounds, and its start


def limit_scale(m) -> float:
    """The unit a limit measurement's margin is divided by, to compare it with the others."""
    if m.low is not None and m.high is not None and m.high > m.low:
        return 0.5 * (m.high - m.low)
    limit = m.low if m.low is not None else m.high
    return abs(limit) if limit else 1.0


def margin_scales(nominal: dict, measurements) -> dict[str, float]:
    """Each limit measurement's unit of margin: its margin at the nominal point, or (not
    positive there, or not finite) its limits' scale."""
    out = {}
    for m in measurements:
        if m.equals is None:
            at = nominal[m.name + MARGIN_SUFFIX]
            out[m.name] = at if at is not None and 0.0 < at < math.inf else limit_scale(m)
    return out


def passing_score(row: dict, scales: dict[str, float]) -> float:
    """The smallest scaled margin of the limit measurements (0 when there are none): an
    `equals` margin is 0 on every passing point and says nothing about how near failing it is."""
    scores = [row[name + MARGIN_SUFFIX] / scale for name, scale in scales.items()]
    return max(0.0, min(scores)) if scores else 0.0


def distance(x: np.ndarray) -> float:
    return float(np.linalg.norm(x))


UNRUNNABLE = 1e9            # a point the bench could not run: neither passing nor failing


def objective(row: dict, x: np.ndarray, scales: dict[str, float]) -> float:
    if is_bench_error(row):
        return UNRUNNABLE
    if row[PASSED]:
        return passing_score(row, scales)
    return -1.0 + distance(x) / (2.0 * math.sqrt(len(x)))


def population_size(n: int, budget: int) -> int:
    return max(MIN_POPULATION, min(2 * n, (budget - 1) // 2))


class Evaluator:
    """DE's `workers`: each population goes to the engine as one batch of tasks."""

    def __init__(self, plan: Plan, engine, stream=None):
        self.plan, self.engine, self.stream = plan, engine, stream
        self.dims = plan.box.varied()
        self.rows: list[dict] = []
        self.xs: list[np.ndarray] = []
        self.scales: dict[str, float] = {}      # from evaluation 0, the nominal point

    def values(self, x) -> dict[str, float]:
        at = {d.key: d.at(float(xk)) for d, xk in zip(self.dims, x)}
        return {d.key: at.get(d.key, d.nominal) for d in self.plan.box.dimensions}

    def evaluate(self, xs) -> list[float]:
        xs = [np.asarray(x, dtype=float) for x in xs]
        first = len(self.rows)
        tasks = [(first + k, self.values(x)) for k, x in enumerate(xs)]
        rows = run_rows(self.engine, tasks, f"search {self.plan.runner.base.name} "
                                          f"(evaluations {first}..{first + len(xs) - 1})", self.stream)
        self.rows += rows
        self.xs += xs
        if first == 0:
            self.scales = margin_scales(rows[0], self.plan.runner.measurements)
        return [objective(r, x, self.scales) for r, x in zip(rows, xs)]

    def __call__(self, func, population) -> list[float]:   # workers(func, iterable)
        return self.evaluate(list(population))


def _point(ev: Evaluator, k: int) -> dict:
    row, x = ev.rows[k], ev.xs[k]
    ms = ev.plan.runner.measurements
    return {"evaluation": row[SAMPLE], "passed": row[PASSED], "reason": row["reason"],
            "parameters": {key: row[key] for key in ev.plan.box.keys()},
            "spreads_from_nominal": {d.key: float(xk) for d, xk in zip(ev.dims, x)},
            "distance": distance(x), "largest_spread": float(np.max(np.abs(x))) if len(x) else 0.0,
            "margins": {m.name: row[m.name + MARGIN_SUFFIX] for m in ms},
            "failed": [m.name for m in ms if row[m.name + MARGIN_SUFFIX] < 0],
            "rerun": row["rerun"]}


def run_search(plan: Plan, stream=None) -> dict:
    from scipy.optimize import differential_evolution
    from scipy.stats import qmc
    make_dir(plan.out)
    t0 = time.monotonic()
    n = len(plan.box.varied())
    size = population_size(n, plan.samples)
    maxiter = max(0, (plan.samples - 1) // size - 1)
    with open_engine(plan.engine, plan.spec, plan.workers, plan.address) as engine:
        ev = Evaluator(plan, engine, stream)
        ev.evaluate([np.zeros(n)])                  # evaluation 0: the nominal point
        if ev.rows[0][PASSED]:                      # (a failing nominal is at distance 0)
            rng = np.random.default_rng(plan.spec.seed)
            lo, hi = BOUNDS
            init = lo + (hi - lo) * qmc.LatinHypercube(d=n, rng=rng).random(size)
            differential_evolution(lambda x: ev.evaluate([x])[0], [BOUNDS] * n, init=init,
                                   maxiter=maxiter, polish=False, updating="deferred",
                                   workers=ev, rng=rng)
    failing = [k for k, r in enumerate(ev.rows) if not r[PASSED] and not is_bench_error(r)]
    best = min(failing, key=lambda k: (distance(ev.xs[k]), k)) if failing else None
    result = {**describe(plan), "found": best is not None, "evaluations": len(ev.rows),
              "budget": plan.samples,
              "optimizer": {"method": "scipy.optimize.differential_evolution", "population": size,
                            "maxiter": maxiter, "seed": plan.spec.seed,
                            "objective": "margin while passing, distance once failing",
                            "margin_scales": ev.scales},
              "engine": plan.engine, "workers": plan.workers}
    write_table(plan, ev.rows, TABLE_PARQUET, TABLE_CSV,
                {"scenario": plan.runner.base.name, "search": "differential_evolution"})
    if best is None:
        closest = min(range(len(ev.rows)),
                      key=lambda k: (objective(ev.rows[k], ev.xs[k], ev.scales), k))
        result["closest"] = _point(ev, closest)
    else:
        result["point"] = _point(ev, best)
        result.update(write_falsified(plan, ev.rows[best]))
    result["wall_s"] = time.monotonic() - t0
    write_json(plan.out / SEARCH_FILE, result)
    return result


def write_falsified(plan: Plan, row: dict) -> dict:
    """The failing point as a scenario file anyone replays with `bench run FILE`, and its run."""
    import shutil
    values = {k: row[k] for k in plan.box.keys()}
    scn = plan.runner.scenario_at(values)
    shutil.rmtree(plan.out / FALSIFIED_DIR, ignore_errors=True)   # an earlier search's
    write_text(plan.out / FALSIFIED_TOML, scn.to_toml())
    again = plan.runner.run(row[SAMPLE], values, out_dir=plan.out / FALSIFIED_DIR, record=True)
    return {"scenario_file": FALSIFIED_TOML, "run": FALSIFIED_DIR,
            "replayed_fails": not again[PASSED]}
