"""Speed as a user sees it (issue 15), each figure beside its baseline measured in the same run.

    python benchmarks/bench_user.py [--rounds 5] [--seconds 20]

1. Time to verdict: `bench run damper --firmware sil --out D` (the default archive), process
   start to exit, against `python -c "import numpy, fmpy"`, alternating over --rounds (medians).
   Goal: ≤ 1.5x.
2. Recorded runs at full speed: lockstep RTF from verdict.json (bench_s / wall_s, archive on, as
   users run it) of position-step-10 for --seconds of bench time at sil, process and zenoh
   (median over rounds), and of the damper (4 s) at sil. Goals: ≥ 200x sil, ≥ 30x process,
   ≥ 15x zenoh.
Both use the environment's Python with bytecode caching allowed (as a user's install has).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCH = [sys.executable, "-m", "bench"]
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
GOALS = {"sil": 200.0, "process": 30.0, "zenoh": 15.0}


def _wall(cmd) -> float:
    t0 = time.perf_counter()
    done = subprocess.run(cmd, cwd=ROOT, env=ENV, stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True)
    if done.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(map(str, cmd))}: exit {done.returncode}: {done.stderr}")
    return time.perf_counter() - t0


def _run(tmp: Path, name: str, scenario: str, rung: str, sets=()) -> dict:
    out = tmp / name
    shutil.rmtree(out, ignore_errors=True)
    cmd = [*BENCH, "run", scenario, "--firmware", rung, "--out", str(out)]
    for s in sets:
        cmd += ["--set", s]
    wall = _wall(cmd)
    v = json.loads((out / "verdict.json").read_text())
    return {"process_s": wall, "rtf": v["bench_s"] / v["wall_s"], "wall_s": v["wall_s"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=20.0)
    args = ap.parse_args(argv)
    subprocess.run([sys.executable, "-m", "compileall", "-q", "bench", "protocols", "firmware",
                    "dashboards"], cwd=ROOT, env=ENV, stdout=subprocess.DEVNULL)
    base, run, rtf = [], [], {r: [] for r in GOALS}
    damper_rtf = []
    with tempfile.TemporaryDirectory(prefix="bench-user-") as tmp:
        tmp = Path(tmp)
        _wall([sys.executable, "-c", "import numpy, fmpy"])      # warm the page cache
        _run(tmp, "warm", "damper", "sil")
        for _ in range(args.rounds):
            base.append(_wall([sys.executable, "-c", "import numpy, fmpy"]))
            d = _run(tmp, "d", "damper", "sil")
            run.append(d["process_s"])
            damper_rtf.append(d["rtf"])
            for rung in GOALS:
                rtf[rung].append(_run(tmp, rung, "position-step-10", rung,
                                      [f"scenario.duration={args.seconds}"])["rtf"])
    b, r = statistics.median(base), statistics.median(run)
    load = os.getloadavg()[0]
    print(f"medians of {args.rounds} interleaved rounds, load average {load:.1f}")
    print()
    print("| figure | measured | baseline (same run) | ratio | goal |")
    print("|---|---:|---:|---:|---|")
    print(f"| time to verdict: `bench run damper --firmware sil` | {r:.2f} s | "
          f"`python -c \"import numpy, fmpy\"` {b:.2f} s | {r / b:.2f}x | ≤ 1.5x |")
    print(f"| RTF, damper (4 s) at sil, archive on | {statistics.median(damper_rtf):.0f}x | "
          f"— | — | ≥ 200x |")
    for rung, goal in GOALS.items():
        print(f"| RTF, position-step-10 ({args.seconds:g} s) at {rung}, archive on | "
              f"{statistics.median(rtf[rung]):.0f}x | — | — | ≥ {goal:g}x |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
