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
--before DIR: the same commands, in the same rounds, on another checkout of the bench (e.g. the
commit before a change: `git archive` it into DIR, copy plant_fmu/dist, build its firmware), run
with this Python and PYTHONPATH=DIR, for a before/after table measured at the same load.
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


def _wall(cmd, where: Path = ROOT) -> float:
    env = ENV if where == ROOT else {**ENV, "PYTHONPATH": str(where)}
    t0 = time.perf_counter()
    done = subprocess.run(cmd, cwd=where, env=env, stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True)
    if done.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(map(str, cmd))}: exit {done.returncode}: {done.stderr}")
    return time.perf_counter() - t0


def _run(tmp: Path, name: str, scenario: str, rung: str, sets=(), where: Path = ROOT) -> dict:
    out = tmp / name
    shutil.rmtree(out, ignore_errors=True)
    cmd = [*BENCH, "run", scenario, "--firmware", rung, "--out", str(out)]
    for s in sets:
        cmd += ["--set", s]
    wall = _wall(cmd, where)
    v = json.loads((out / "verdict.json").read_text())
    return {"process_s": wall, "rtf": v["bench_s"] / v["wall_s"], "wall_s": v["wall_s"]}


def _round(tmp: Path, where: Path, seconds: float, got: dict) -> None:
    d = _run(tmp, "d", "damper", "sil", where=where)
    got.setdefault("verdict_s", []).append(d["process_s"])
    got.setdefault("damper", []).append(d["rtf"])
    for rung in GOALS:
        got.setdefault(rung, []).append(_run(tmp, rung, "position-step-10", rung,
                                             [f"scenario.duration={seconds}"], where)["rtf"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--before", type=Path, metavar="DIR", help="another checkout to compare")
    args = ap.parse_args(argv)
    for where in (ROOT, *([args.before] if args.before else [])):
        subprocess.run([sys.executable, "-m", "compileall", "-q", "bench", "protocols", "firmware",
                        "dashboards"], cwd=where, env=ENV, stdout=subprocess.DEVNULL)
    base: list = []
    now: dict = {}
    before: dict = {}
    with tempfile.TemporaryDirectory(prefix="bench-user-") as tmp:
        tmp = Path(tmp)
        _wall([sys.executable, "-c", "import numpy, fmpy"])      # warm the page cache
        _run(tmp, "warm", "damper", "sil")
        for _ in range(args.rounds):
            base.append(_wall([sys.executable, "-c", "import numpy, fmpy"]))
            _round(tmp, ROOT, args.seconds, now)
            if args.before:
                _round(tmp, args.before, args.seconds, before)
    med = statistics.median
    b = med(base)
    print(f"medians of {args.rounds} interleaved rounds, load average {os.getloadavg()[0]:.1f}")
    print()
    cols = ["before", "now"] if args.before else ["now"]
    print("| figure | " + " | ".join(cols) + " | goal |")
    print("|---|" + "---:|" * len(cols) + "---|")
    rows = [(f"time to verdict, `bench run damper --firmware sil`, ÷ `python -c \"import numpy, "
             f"fmpy\"` ({b:.2f} s, same rounds)", "verdict_s", lambda v: f"{med(v):.2f} s = {med(v) / b:.2f}x",
             "≤ 1.5x"),
            ("RTF from verdict.json, damper (4 s) at sil, archive on", "damper",
             lambda v: f"{med(v):.0f}x", "≥ 200x")]
    rows += [(f"RTF from verdict.json, position-step-10 ({args.seconds:g} s) at {r}, archive on", r,
              lambda v: f"{med(v):.0f}x", f"≥ {g:g}x") for r, g in GOALS.items()]
    for label, key, fmt, goal in rows:
        cells = ([fmt(before[key])] if args.before else []) + [fmt(now[key])]
        print(f"| {label} | " + " | ".join(cells) + f" | {goal} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
