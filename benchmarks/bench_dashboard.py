"""The live dashboard's cost per loop frame, as ratios against the same loop with logging off, run
interleaved in the same process (best of rounds).

    python benchmarks/bench_dashboard.py [--rounds 3] [--serve]

A lockstep run against the Python firmware over inproc at 100 Hz and at 1 kHz plant rows, with
RerunListener (every row batched into columns, the robot drawn every frame, run.rrd written) and
without. `--serve` adds a run streaming to the web viewer's gRPC proxy on 127.0.0.1 as well (no
browser attached). Closing the .rrd (flush + `rerun rrd optimize`) is a once-per-run cost, timed
apart. A markdown table is printed (docs/PERFORMANCE.md keeps it).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def loop_run(rate: float, duration: float, rrd_dir: Path | None = None, serve: bool = False):
    from benchmarks.loop_timing import timed_loop
    from dashboards import RerunListener

    def dashboard(suite):
        return RerunListener(rrd_dir, serve=serve, web_port=0 if serve else None,
                             scales=suite.scales)
    per_frame, close_s, lst = timed_loop(rate, duration, dashboard if rrd_dir else None)
    if lst:
        lst.stop_viewer()
    return per_frame, close_s


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--serve", action="store_true", help="also stream to the web viewer's proxy")
    args = ap.parse_args()
    print(f"\n## Live dashboard per frame (lockstep, Python firmware over inproc; best of "
          f"{args.rounds} interleaved rounds)\n")
    print("| frame rate | frames | logging | wall/frame, off | wall/frame, on | cost | close (flush + optimize) |")
    print("|---|---:|---|---:|---:|---:|---:|")
    variants = [("run.rrd", False)] + ([("run.rrd + web proxy", True)] if args.serve else [])
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for rate, duration in ((100.0, 10.0), (1000.0, 5.0)):
            for label, serve in variants:
                off, on, close = [], [], []
                for i in range(args.rounds):
                    off.append(loop_run(rate, duration)[0])
                    per, c = loop_run(rate, duration, tmp / f"r{rate:.0f}_{i}_{int(serve)}", serve)
                    on.append(per)
                    close.append(c)
                a, b = min(off), min(on)
                print(f"| {rate:.0f} Hz | {int(rate * duration)} | {label} | {a * 1e6:.0f} µs | "
                      f"{b * 1e6:.0f} µs | +{(b - a) * 1e6:.0f} µs ({b / a:.2f}x; "
                      f"{(b - a) * rate * 100:.1f} % of real time) | "
                      f"{statistics.median(close) * 1e3:.0f} ms |", flush=True)


if __name__ == "__main__":
    main()
