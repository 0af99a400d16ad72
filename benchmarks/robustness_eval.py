"""The thesis's robustness study (Table 7.1, §7.3) on the damper swing, at the sil rung.

    .venv/bin/python benchmarks/robustness_eval.py --samples 1000 --seed 0 --workers 2
    .venv/bin/python benchmarks/robustness_eval.py --samples 1000 --set firmware.config.ctrl_mode=0

Each sample draws every Table 7.1 parameter independently and uniformly between eq 7.21's lower
and eq 7.20's upper limit, p (1 ± u): masses ±2 %, centres of mass ±15 %, inertias ±15 %,
friction coefficients ±30 %; the start angles ±5° (absolute) about the scenario's [start] pose,
the pose at release (held there by the plant's start clamp, `start_held`). A start pose whose
free jaw would sit more than the jaw's catch radius above the line is put back and drawn again:
the robot cannot be held there (link 2 would pass through the conductor; about 36 % of the box).
A sample passes when the damper scenario's verdict passes (caught, no
collision, peak orthogonal force below 180 N, firmware DONE, swing time). A stop-gap until
`bench campaign` (the same table) replaces it; kept small on purpose.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

# Table 7.1: relative spreads by plant parameter, and the start angles' absolute spread
RELATIVE = {"m1": 0.02, "m2": 0.02, "lc1": 0.15, "lc2": 0.15, "I1": 0.15, "I2": 0.15,
            "Fc1": 0.30, "Fc2": 0.30, "fv1": 0.30, "fv2": 0.30, "Fs1": 0.30, "Fs2": 0.30}
START_DEG = 5.0
SCENARIO = "damper"


def start_feasible(p: dict, theta1: float, theta2: float) -> bool:
    """Can the free gripper be held at this pose at the release? Not with its jaw centre further
    above the line axis than the jaw can hold the conductor ((jaw_opening - d_line)/2): there
    link 2 or the gripper's body would pass through the conductor."""
    y = -(p["l1"] * math.cos(theta1) + p["l2"] * math.cos(theta1 + theta2))
    return y - p["line_y"] <= 0.5 * (p["jaw_opening"] - p["d_line"])


def samples(n: int, seed: int, base: dict, start: dict) -> tuple[list[dict], int]:
    """n points of the Table 7.1 box as --set assignments (plant.X, start.thetaN), and how many
    draws were put back because their start pose is not one the robot can be held in."""
    rng = np.random.default_rng(seed)
    out, rejected = [], 0
    while len(out) < n:
        point = {f"plant.{k}": base[k] * rng.uniform(1 - u, 1 + u) for k, u in RELATIVE.items()}
        for k in ("theta1", "theta2"):
            point[f"start.{k}"] = start[k] + math.radians(rng.uniform(-START_DEG, START_DEG))
        if start_feasible(base, point["start.theta1"], point["start.theta2"]):
            out.append(point)
        else:
            rejected += 1
    return out, rejected


def run_one(job) -> dict:
    """One sample at sil: its verdict's pass, reason and measurements."""
    from bench.loop.runner import run_scenario
    from bench.record.reader import load_run
    from bench.scenario.builtin import load_scenario

    index, point, extra = job
    sets = [f"{k}={v!r}" for k, v in point.items()] + list(extra)
    with tempfile.TemporaryDirectory(prefix="robust-") as tmp:
        v = run_scenario(load_scenario(SCENARIO, sets), "sil", Path(tmp) / "run")
        rec = load_run(Path(tmp) / "run")
        dist, pos = rec.channel("plant.line_dist")[1], rec.channel("plant.gripper_pos")[1]
        closing = np.flatnonzero((pos[1:] > pos[:-1]) & (pos[1:] >= 0.6425))
        # where the free jaw was when its gripper reached the conductor's width (+ below the line)
        at_close = float(dist[closing[0] + 1]) if closing.size else None
    values = {m.measurement.name: (m.value if not isinstance(m.value, float) or math.isfinite(m.value)
                                   else None) for m in v.measurements}
    return {"index": index, "passed": v.passed, "reason": v.full_reason(),
            "failed": v.failed_names(), "values": values, "point": point,
            "jaw_dist_at_close": at_close}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="applied to every sample after its point, e.g. firmware.config.ctrl_mode=0")
    ap.add_argument("--json", type=Path, help="write every sample's result here")
    args = ap.parse_args(argv)

    from bench.plant import parameter_defaults
    from bench.scenario.builtin import load_scenario

    scn = load_scenario(SCENARIO, args.set)
    base = {**parameter_defaults(), **scn.plant_parameters}
    points, rejected = samples(args.samples, args.seed, base, scn.start)
    jobs = [(i, p, args.set) for i, p in enumerate(points)]
    t0, results = time.monotonic(), []
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for r in pool.map(run_one, jobs, chunksize=4):
            results.append(r)
            if len(results) % 50 == 0:
                ok = sum(x["passed"] for x in results)
                print(f"  {len(results)}/{len(jobs)}: {ok} passed ({time.monotonic() - t0:.0f} s)",
                      file=sys.stderr)
    passed = sum(r["passed"] for r in results)
    causes = Counter(name for r in results for name in r["failed"])
    peak = max((r["values"].get("peak_orthogonal_force") or 0.0) for r in results)
    print(f"{SCENARIO} at sil, Table 7.1, seed {args.seed}, {' '.join(args.set) or 'as shipped'}: "
          f"{passed}/{len(results)} passed ({passed / len(results):.1%}); failing measurements "
          f"{dict(causes) or 'none'}; largest peak orthogonal force {peak:.1f} N; "
          f"{time.monotonic() - t0:.0f} s; {rejected} draws put back (start pose through the line)")
    for r in [r for r in results if not r["passed"]][:10]:
        print(f"  sample {r['index']}: {r['reason']}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
