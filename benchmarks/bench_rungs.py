"""Where a recorded run's wall time goes at the rungs with a firmware process (issue 15).

    python benchmarks/bench_rungs.py [--rounds 3] [--seconds 10] [--rungs process,zenoh] [--before DIR]

For each rung, `run_scenario` of position-step-10 for --seconds of bench time, archive on (as
`bench run` does), split into the runner's `open_rung` (the firmware process started, and waited
for until it hears the bench), the handshake, the loop (handshake included) and `link.close`,
beside the RTF from the verdict (bench_s / wall_s) and the CPU time per frame of the bench's
process (all its threads) and of its children (the firmware, a relay, the zenoh host; reaped
children's RUSAGE_CHILDREN), which other jobs on a shared machine move less than wall time.
One child process per run; rounds interleave the rungs and, with --before DIR (another checkout,
run with PYTHONPATH=DIR), the checkouts. Medians over rounds, as a markdown table.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}

# One run in a child with the checkout on PYTHONPATH; prints one JSON line.
_CHILD = r"""
import json, resource, sys, tempfile, time
from pathlib import Path
import bench.loop.conversation as conversation
import bench.loop.engine as engine
import bench.run as runner
from bench.scenario.builtin import load_scenario
t = {}

def timed(name, fn):
    def wrapped(*a, **k):
        t0 = time.monotonic()
        try:
            return fn(*a, **k)
        finally:
            t[name] = t.get(name, 0.0) + time.monotonic() - t0
    return wrapped

open_rung = runner.open_rung
def opened(*a, **k):
    link = timed("open", open_rung)(*a, **k)
    link.close = timed("close", link.close)
    return link
runner.open_rung = opened
engine.Loop.run = timed("loop", engine.Loop.run)
conversation.Conversation.handshake = timed("handshake", conversation.Conversation.handshake)

def cpu(who):
    r = resource.getrusage(who)
    return r.ru_utime + r.ru_stime

rung, seconds = sys.argv[1], float(sys.argv[2])
runner.run_scenario(load_scenario("position-step-10", ["scenario.duration=0.5"]), rung,
                    Path(tempfile.mkdtemp(dir="/dev/shm")))   # imports and caches warm
t.clear()
s0, c0 = cpu(resource.RUSAGE_SELF), cpu(resource.RUSAGE_CHILDREN)
v = runner.run_scenario(load_scenario("position-step-10", [f"scenario.duration={seconds}"]),
                        rung, Path(tempfile.mkdtemp(dir="/dev/shm")))
s1, c1 = cpu(resource.RUSAGE_SELF), cpu(resource.RUSAGE_CHILDREN)
frames = v.bench_s * 100
print(json.dumps({**{k: x * 1e3 for k, x in t.items()}, "rtf": v.bench_s / v.wall_s,
                  "wall": v.wall_s * 1e3, "bench_cpu": (s1 - s0) / frames * 1e6,
                  "children_cpu": (c1 - c0) / frames * 1e6, "failed": v.run_failed}))
"""

COLUMNS = (("open", "open_rung ms"), ("handshake", "handshake ms"), ("loop", "loop ms"),
           ("close", "close ms"), ("wall", "wall_s ms"), ("rtf", "RTF"),
           ("bench_cpu", "bench CPU µs/frame"), ("children_cpu", "children CPU µs/frame"))


def one_run(where: Path, rung: str, seconds: float) -> dict:
    env = ENV if where == ROOT else {**ENV, "PYTHONPATH": str(where)}
    done = subprocess.run([sys.executable, "-c", _CHILD, rung, str(seconds)], cwd=where, env=env,
                          capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"bench_rungs: {rung} in {where}: {done.stderr.strip()[-400:]}")
    got = json.loads(done.stdout.strip().splitlines()[-1])
    if got["failed"]:
        raise SystemExit(f"bench_rungs: {rung} in {where}: the run failed")
    return got


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rungs", default="process,zenoh")
    ap.add_argument("--before", type=Path, metavar="DIR", help="another checkout to compare")
    args = ap.parse_args(argv)
    trees = [("now", ROOT), *([("before", args.before.resolve())] if args.before else [])]
    rungs = args.rungs.split(",")
    got: dict = {}
    for rnd in range(args.rounds):
        print(f"[bench_rungs] round {rnd + 1}/{args.rounds}", file=sys.stderr, flush=True)
        for rung in rungs:
            for label, where in trees:
                got.setdefault((rung, label), []).append(one_run(where, rung, args.seconds))
    print(f"medians of {args.rounds} interleaved rounds, position-step-10 for {args.seconds:g} s, "
          f"archive on, load average {os.getloadavg()[0]:.1f}\n")
    print("| rung | checkout | " + " | ".join(h for _, h in COLUMNS) + " |")
    print("|---|---|" + "---:|" * len(COLUMNS))
    for rung in rungs:
        for label, _ in reversed(trees):
            runs = got[(rung, label)]
            cells = [statistics.median(r.get(k, 0.0) for r in runs) for k, _ in COLUMNS]
            print(f"| {rung} | {label} | " + " | ".join(
                f"{c:.1f}x" if k == "rtf" else f"{c:.0f}" for (k, _), c in zip(COLUMNS, cells))
                + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
