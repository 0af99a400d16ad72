"""Speed as a user sees it (issue 15), each figure beside its baseline measured in the same run.

    python benchmarks/bench_user.py [--rounds 5] [--pairs 3] [--seconds 20] [--before DIR]
                                    [--campaign 1000]

1. Time to verdict: `bench run damper --firmware sil --out D` (the default archive), process
   start to exit, against `python -c "import numpy, fmpy"` run just before it: --pairs such
   pairs a round (the host's speed moves within a round), the median of the paired ratios.
   Goal: ≤ 1.5x.
2. Recorded runs at full speed: lockstep RTF from verdict.json (bench_s / wall_s, archive on, as
   users run it) of position-step-10 for --seconds of bench time at sil, process and zenoh
   (median over rounds), and of the damper (4 s) at sil (its --pairs runs a round). Goals:
   ≥ 200x sil, ≥ 30x process, ≥ 15x zenoh.
3. Campaigns (--campaign N): `bench campaign damper --samples N --uncertainty table-7.1 --seed 1`
   on 2 workers, wall time (goal: 1000 samples in <= 30 s); and the set-up a sample costs beyond
   its loop, in one worker process (CPU time per sample less the loop's, 40 samples after one to
   warm up), so the set-up's share is measured apart from the loop's speed.
Both use the environment's Python with bytecode caching allowed (as a user's install has).
Each round also times the plant's 10 ms swing doStep alone (the host's speed in that round: the
absolute RTF goals move with it, the ratios do not); the figures are printed round by round too.
--before DIR: the same commands, in the same rounds, on another checkout of the bench (e.g. the
commit before a change: `git archive` it into DIR, copy plant_fmu/dist, build its firmware), run
with this Python and PYTHONPATH=DIR, for a before/after table measured at the same load; the two
checkouts' damper runs take turns run by run, and each pair's ratio of wall_s is printed too
(a host whose speed moves by half within a minute hides a tenth in the medians of separate runs).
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


# Run in a child with the checkout on PYTHONPATH: one worker's SampleRunner, CPU time per
# sample and of its loop (Loop.run) alone; prints both in ms.
_SETUP_CHILD = """
import sys, tempfile, time
import bench.loop.engine as engine
from bench.campaign.samples import CampaignSpec, SampleRunner
from bench.campaign.uncertainty import load_uncertainty
loop = [0.0]
run = engine.Loop.run
def timed(self):
    t = time.process_time()
    try:
        return run(self)
    finally:
        loop[0] += time.process_time() - t
engine.Loop.run = timed
n = int(sys.argv[1])
runner = SampleRunner(CampaignSpec("damper", (), (), 1, "sil", load_uncertainty("table-7.1"),
                                   tempfile.mkdtemp(dir="/dev/shm")))
runner.run(0)
loop[0] = 0.0
t = time.process_time()
for i in range(1, n + 1):
    runner.run(i)
print((time.process_time() - t) / n * 1e3, loop[0] / n * 1e3)
"""


def _sample_setup(where: Path, samples: int = 40) -> tuple[float, float]:
    """(CPU ms per sample, of which the loop's) in one worker of `where`'s bench."""
    env = {**ENV, "PYTHONPATH": str(where)}
    done = subprocess.run([sys.executable, "-c", _SETUP_CHILD, str(samples)], cwd=where, env=env,
                          capture_output=True, text=True, check=True)
    total, loop = map(float, done.stdout.split())
    return total, loop


def _campaign(tmp: Path, where: Path, samples: int) -> float:
    out = tmp / "campaign"
    shutil.rmtree(out, ignore_errors=True)
    return _wall([*BENCH, "campaign", "damper", "--samples", str(samples), "--uncertainty",
                  "table-7.1", "--seed", "1", "--workers", "2", "--out", str(out), "-q"], where)


# The host's speed in the same rounds (a shared machine's swings by 1.5-2x within an hour): the
# plant's 10 ms swing doStep, timed alone in a child (benchmarks/bench_plant.py's DoStepRun).
_HOST_CHILD = """
import statistics, sys
sys.path.insert(0, "benchmarks")
from bench_plant import SWING, DoStepRun
from bench.plant import default_fmu_path
run = DoStepRun("swing", default_fmu_path(3), dict(SWING), {})
run.run(50)
print(statistics.median(run.run(300)))
"""


def _host_us() -> float:
    done = subprocess.run([sys.executable, "-c", _HOST_CHILD], cwd=ROOT, env=ENV,
                          capture_output=True, text=True, check=True)
    return float(done.stdout.strip().splitlines()[-1])


def _round(tmp: Path, trees, seconds: float, pairs: int) -> None:
    """One round: `pairs` times, each tree's damper run right after a baseline run (a paired
    ratio each: the host's speed moves within a round), the trees taking turns run by run (so
    a before/after ratio is paired too); then position-step-10 once per rung and tree. A
    round's figures are appended to each tree's `got` as lists (the round's samples)."""
    rounds = {id(got): ([], [], [], []) for _, got in trees}
    for i in range(pairs):
        for where, got in (trees if i % 2 == 0 else trees[::-1]):   # (each first by turns)
            ttv, verdict, damper, base = rounds[id(got)]
            base.append(_wall([sys.executable, "-c", "import numpy, fmpy"]))
            d = _run(tmp, "d", "damper", "sil", where=where)
            verdict.append(d["process_s"])
            ttv.append(d["process_s"] / base[-1])
            damper.append(d["rtf"])
    for where, got in trees:
        for key, v in zip(("ttv", "verdict_s", "damper", "base"), rounds[id(got)]):
            got.setdefault(key, []).append(v)
    for rung in GOALS:
        for where, got in trees:
            got.setdefault(rung, []).append(_run(tmp, rung, "position-step-10", rung,
                                                 [f"scenario.duration={seconds}"], where)["rtf"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--before", type=Path, metavar="DIR", help="another checkout to compare")
    ap.add_argument("--pairs", type=int, default=3, metavar="K",
                    help="damper runs a round, each paired with a baseline run (default 3)")
    ap.add_argument("--campaign", type=int, default=0, metavar="N",
                    help="also time a campaign of N samples and a sample's set-up")
    args = ap.parse_args(argv)
    for where in (ROOT, *([args.before] if args.before else [])):
        subprocess.run([sys.executable, "-m", "compileall", "-q", "bench", "protocols", "firmware",
                        "dashboards", "plant_fmu"], cwd=where, env=ENV, stdout=subprocess.DEVNULL)
    host: list = []
    now: dict = {}
    before: dict = {}
    with tempfile.TemporaryDirectory(prefix="bench-user-") as tmp:
        tmp = Path(tmp)
        _wall([sys.executable, "-c", "import numpy, fmpy"])      # warm the page cache
        _run(tmp, "warm", "damper", "sil")
        trees = ((ROOT, now), *([(args.before, before)] if args.before else []))
        for _ in range(args.rounds):
            host.append(_host_us())
            _round(tmp, trees, args.seconds, args.pairs)
        for r in range(args.rounds if args.campaign else 0):
            for where, got in trees:
                total, loop = _sample_setup(where)
                got.setdefault("setup", []).append(total - loop)
                got.setdefault("sample", []).append(total)
                if r == 0:      # a whole campaign once per checkout: ~45 s for 1000 samples
                    got.setdefault("campaign", []).append(_campaign(tmp, where, args.campaign))
    med = statistics.median

    def every(got, key):   # a paired figure's samples, every round's
        return [x for r in got[key] for x in r]
    b = med([x for got in (now, before) if got for x in every(got, "base")])
    print(f"medians of {args.rounds} interleaved rounds, load average {os.getloadavg()[0]:.1f}; "
          f"the host's speed: the plant's 10 ms swing doStep took {med(host):.1f} µs in these "
          f"rounds ({min(host):.1f}-{max(host):.1f}; 7-8 µs on this 2-core machine idle, "
          f"docs/PERFORMANCE.md), so absolute RTFs scale with it")
    print()
    cols = ["before", "now"] if args.before else ["now"]
    print("| figure | " + " | ".join(cols) + " | goal |")
    print("|---|" + "---:|" * len(cols) + "---|")
    rows = [(f"time to verdict, `bench run damper --firmware sil` (median of its runs), ÷ `python "
             f"-c \"import numpy, fmpy\"` run just before each ({b:.2f} s): the median ratio",
             lambda g: f"{med(every(g, 'verdict_s')):.2f} s, {med(every(g, 'ttv')):.2f}x",
             "≤ 1.5x"),
            ("RTF from verdict.json, damper (4 s) at sil, archive on",
             lambda g: f"{med(every(g, 'damper')):.0f}x", "≥ 200x")]
    rows += [(f"RTF from verdict.json, position-step-10 ({args.seconds:g} s) at {r}, archive on",
              lambda g, r=r: f"{med(g[r]):.0f}x", f"≥ {goal:g}x") for r, goal in GOALS.items()]
    if args.campaign:
        rows += [("a campaign sample's CPU time, one worker (damper at sil)",
                  lambda g: f"{med(g['sample']):.1f} ms", "—"),
                 ("… of it set-up beyond the sample's loop",
                  lambda g: f"{med(g['setup']):.1f} ms", "—"),
                 (f"{args.campaign} Table 7.1 damper samples, local engine, 2 workers",
                  lambda g: f"{med(g['campaign']):.1f} s", f"≤ {30 * args.campaign / 1000:g} s")]
    for label, fmt, goal in rows:
        cells = ([fmt(before)] if args.before else []) + [fmt(now)]
        print(f"| {label} | " + " | ".join(cells) + f" | {goal} |")
    if args.before:   # each damper run of this tree against the other's run just before it
        pairs = [b / a for a, b in zip(every(now, "damper"), every(before, "damper"))]
        q = statistics.quantiles(pairs, n=4) if len(pairs) > 1 else pairs * 3
        print(f"\ndamper at sil, each run's wall_s ÷ that of the other tree's run beside it "
              f"(now ÷ before, {len(pairs)} pairs, each tree first by turns): median "
              f"{med(pairs):.3f}, quartiles {q[0]:.3f}–{q[2]:.3f}")
    print("\nround by round (the host's speed moves the absolute figures together):")
    for i in range(args.rounds):
        for name, got in trees:
            tag = "" if not args.before else (" now" if got is now else " before")
            print(f"  round {i + 1}{tag}: doStep {host[i]:.1f} µs, time to verdict "
                  f"{' '.join(f'{x:.2f}x' for x in got['ttv'][i])}, damper "
                  f"{' '.join(f'{x:.0f}x' for x in got['damper'][i])}, "
                  f"position-step-10 " + " / ".join(f"{got[r][i]:.0f}x" for r in GOALS)
                  + f" ({' / '.join(GOALS)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
