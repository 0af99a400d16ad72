"""The C echo firmware (firmware/echo) against the Python echo peer, over the same pty serial link.

    python benchmarks/bench_firmware_echo.py [--frames 5000] [--paced 1000] [--rounds 3]

Both peers answer byte-identical packets (tests/test_firmware_echo.py), so the bench's side is the
same; what differs is the peer process. Per round and peer, on a fresh LinkedPty (relay in its own
process, as a UART driver would be):
  * unpaced: `bench link test`'s loop with --frames frames as fast as the link takes them
    (frames/s, bounded by the Python bench at the other end);
  * paced: --paced frames at 1 kHz (round-trip p50 / p99);
  * the peer's CPU time (user + system, from /proc) per echoed frame over both runs: the
    load-independent figure.
Peers alternate within each round so load from other processes hits both alike; the figures are
the medians over rounds and the ratios are C / Python (baseline = Python echo, same process run).
Prints a markdown table (the figures in docs/PERFORMANCE.md).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.transports import open_transport  # noqa: E402
from bench.transports.linktest import run_link_test  # noqa: E402
from bench.transports.pty import LinkedPty  # noqa: E402
from firmware.build import build  # noqa: E402

_TICK = os.sysconf("SC_CLK_TCK")


def _cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / _TICK  # utime, stime


def one(cmd: list[str], frames: int, paced: int, seed: int) -> dict:
    with LinkedPty(relay="process") as link:
        proc = subprocess.Popen(cmd + [link.a_path], cwd=ROOT, stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            line = proc.stderr.readline()
            if "ready" not in line:
                raise SystemExit(f"{cmd[0]} did not start: {line}")
            cpu0 = _cpu_s(proc.pid)
            with open_transport("serial", role="bench", port=link.b_path) as t:
                fast = run_link_test(t, frames, seed=seed)
                slow = run_link_test(t, paced, rate_hz=1000.0, seed=seed + 1)
            cpu = _cpu_s(proc.pid) - cpu0
        finally:
            proc.terminate()
            proc.wait(timeout=10)
    for r in (fast, slow):
        if r["lost"] or r["corrupt"]:
            raise SystemExit(f"{cmd[0]}: frames lost or corrupt: {r}")
    return {"fps": fast["frames_per_s"], "p50": slow["rtt_p50_ms"], "p99": slow["rtt_p99_ms"],
            "cpu_us": cpu / (fast["received"] + slow["received"]) * 1e6}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=5000, help="unpaced frames per run")
    ap.add_argument("--paced", type=int, default=1000, help="frames at 1 kHz per run")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    print("building the firmware ...", file=sys.stderr, flush=True)
    exe = build()["echo_posix"]
    peers = {"Python echo (bench.transports.echo), baseline":
             [sys.executable, "-m", "bench.transports.echo", "--transport", "serial", "--port"],
             "C echo firmware (echo_posix)": [str(exe)]}
    runs: dict[str, list[dict]] = {name: [] for name in peers}
    for r in range(args.rounds):
        for name, cmd in peers.items():
            print(f"round {r + 1}/{args.rounds}: {name}", file=sys.stderr, flush=True)
            runs[name].append(one(cmd, args.frames, args.paced, seed=r))
    med = {name: {k: statistics.median(x[k] for x in rs) for k in rs[0]}
           for name, rs in runs.items()}
    base = med[next(iter(peers))]
    print(f"\n{args.rounds} rounds; {args.frames} frames unpaced + {args.paced} at 1 kHz per "
          "round; medians\n")
    print("| peer | unpaced frames/s | rtt p50 ms @1 kHz | rtt p99 ms @1 kHz | peer CPU µs/frame "
          "| CPU vs baseline |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, m in med.items():
        print(f"| {name} | {m['fps']:,.0f} | {m['p50']:.3f} | {m['p99']:.3f} | "
              f"{m['cpu_us']:.1f} | {m['cpu_us'] / base['cpu_us']:.3f}x |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
