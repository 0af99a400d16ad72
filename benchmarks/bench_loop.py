"""The closed loop's speed, per rung, as ratios (issue 9's figures).

    python benchmarks/bench_loop.py [--seconds 20] [--rounds 3]

1. Lockstep real-time factor (bench seconds per wall second) of the position-step-10 scenario at
   sil, process (pty) and zenoh, and each as a fraction of its medium's limit measured in the same
   run: the bare ping-pong rate of the same medium (a byte echo in its own process, one frame-sized
   message in flight), converted to a real-time factor at 100 Hz frames.
   `sil (Python path)` is sil with the native lane off (bench/loop/lane.py), its reference.
2. Where a frame's wall time goes (lane, plant, sensors, codec, link, firmware, record), from the loop's
   own profile, and the loop thread's own CPU time per frame (`cpu`: what the bench's Python
   costs, less sensitive than wall time to other jobs on a shared machine).
3. Real time at 100 Hz: tick lateness p50 / p99 / max of the loop beside a bare sleep loop paced
   the same way, in the same run.
Figures are medians over rounds; a markdown table is printed (docs/PERFORMANCE.md keeps it).

    python benchmarks/bench_loop.py --instructions [--before DIR] [--rungs sil,process]

4. Instead of 1-3: x86 instructions per frame of the bench's process (valgrind's cachegrind), a
   figure other jobs on a shared machine do not move: `run_scenario` of position-step-10 at a
   rung, the archive on and off, for 1 s and 7 s of bench time, the difference ÷ 600 frames
   (start-up and set-up cancel out). --before DIR: the same for another checkout (PYTHONPATH=DIR).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.loop.engine import Loop, LoopConfig  # noqa: E402
from bench.loop.plant_side import PlantSide  # noqa: E402
from bench.loop.rungs import open_rung  # noqa: E402
from bench.firmware.settings import firmware_config  # noqa: E402
from bench.plant import Plant, default_fmu_path  # noqa: E402
from bench.scenario.builtin import load_scenario  # noqa: E402
from protocols import codec, frames, serial_framing  # noqa: E402

RATE = 100.0


def run_loop(rung: str, seconds: float, realtime: bool = False, lane: bool | None = None):
    scn = load_scenario("position-step-10", [f"scenario.duration={seconds}"])
    plant = Plant(default_fmu_path(), step=scn.plant_step, parameters=scn.plant_parameters,
                  inputs={"gripper_cmd": True})
    with tempfile.TemporaryDirectory() as tmp:
        link = open_rung(rung, firmware_config(scn.firmware), tmp)
        try:
            cfg = LoopConfig(frame_rate=RATE, duration=seconds, realtime=realtime)
            loop = Loop(PlantSide(plant, scn.sensor_suite(), 1 / RATE), link, cfg, lane=lane)
            cpu0 = time.thread_time()
            result = loop.run()
            result.cpu_s = time.thread_time() - cpu0   # the loop thread's own CPU time
        finally:
            link.close()
            plant.close()
    if result.lost:
        raise SystemExit(f"bench_loop: {rung}: {result.reason}")
    return result


def frame_payload() -> bytes:
    vals = {n: 0 for n in codec.signals("sensors")}
    return frames.pack(codec.encode("sensors", vals))


def bare_pty_rate(n: int) -> float:
    """Ping-pong messages/s over the process rung's medium (one pty, this process on its master
    end: bench.transports.pty.DirectPty) to a bare byte echo in its own process on the slave;
    messages the size of an encoded sensor packet."""
    import os
    import select

    from bench.transports.linktest import EchoProcess, echo_command
    from bench.transports.pty import DirectPty
    size = len(serial_framing.encode_packet(frame_payload()))
    msg = bytes(range(1, size + 1))

    def exchange(limit: float) -> bool:
        os.write(pty.fd, msg)
        got = 0
        while got < size:
            if not select.select([pty.fd], [], [], limit)[0]:
                return False
            got += len(os.read(pty.fd, 65536))
        return True

    with DirectPty() as pty:
        echo = EchoProcess(echo_command("serial", {"port": pty.path}, bare=True))
        try:
            for _ in range(100):   # until the echo has opened its end (it flushes on open)
                if exchange(0.05):
                    break
            while select.select([pty.fd], [], [], 0.1)[0]:
                os.read(pty.fd, 65536)
            t0 = time.perf_counter()
            for _ in range(n):
                exchange(5.0)
            return n / (time.perf_counter() - t0)
        finally:
            echo.stop()


def bare_zenoh_rate(n: int) -> float:
    import threading

    import zenoh

    from bench.transports.echo import BARE_ZENOH_KEYS
    from bench.transports.linktest import EchoProcess, echo_command
    from bench.transports.endpoints import free_tcp_port
    from bench.transports.zenohlink import open_session
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    session = open_session([endpoint], [])
    echo = EchoProcess(echo_command("zenoh", {"endpoint": endpoint, "mode": "connect"}, bare=True))
    got = threading.Event()
    pub = session.declare_publisher(BARE_ZENOH_KEYS[0], congestion_control=zenoh.CongestionControl.BLOCK,
                                    express=True)
    sub = session.declare_subscriber(BARE_ZENOH_KEYS[1], lambda s: got.set())
    payload = frame_payload()
    try:
        for _ in range(200):
            pub.put(payload)
            if got.wait(0.1):
                break
        time.sleep(0.2)
        got.clear()
        t0 = time.perf_counter()
        for _ in range(n):
            pub.put(payload)
            got.wait(1.0)
            got.clear()
        return n / (time.perf_counter() - t0)
    finally:
        sub.undeclare()
        pub.undeclare()
        session.close()
        echo.stop()


def bare_sleep_lateness(n: int) -> np.ndarray:
    dt = 1 / RATE
    t0 = time.monotonic()
    late = []
    for k in range(n):
        tick = t0 + k * dt
        d = tick - time.monotonic()
        if d > 0:
            time.sleep(d)
        late.append(time.monotonic() - tick)
        # the loop's frame work would go here; the bare loop only sleeps
    return np.array(late)


_RUN = """
import sys, tempfile
from pathlib import Path
from bench.run import run_scenario
from bench.scenario.builtin import load_scenario
rung, seconds, record = sys.argv[1], sys.argv[2], sys.argv[3] == "on"
with tempfile.TemporaryDirectory() as tmp:
    run_scenario(load_scenario("position-step-10", [f"scenario.duration={seconds}"]), rung,
                 Path(tmp) / "run", record=record)
"""


def instructions(where: Path, rung: str, seconds: float, record: str) -> int:
    """Instructions of one `run_scenario` in a fresh process under cachegrind."""
    import os
    import re
    import subprocess
    env = {**os.environ, "PYTHONHASHSEED": "0", "PYTHONPATH": str(where)}
    done = subprocess.run(["valgrind", "--tool=cachegrind", "--cache-sim=no",
                           "--cachegrind-out-file=/dev/null", sys.executable, "-c", _RUN, rung,
                           str(seconds), record], cwd=where, env=env, capture_output=True, text=True)
    found = re.search(r"I\s+refs:\s+([\d,]+)", done.stderr)
    if done.returncode != 0 or not found:
        raise SystemExit(f"bench_loop: valgrind at {rung} in {where}: {done.stderr[-500:]}")
    return int(found.group(1).replace(",", ""))


def main_instructions(args) -> int:
    trees = [("now", ROOT)] + ([("before", args.before)] if args.before else [])
    print("### x86 instructions per frame of the bench's process (cachegrind; 7 s minus 1 s of "
          "position-step-10, ÷ 600)\n")
    print("| rung | archive | " + " | ".join(name for name, _ in trees) + " |")
    print("|---|---|" + "---:|" * len(trees))
    for rung in args.rungs.split(","):
        for record in ("on", "off"):
            cells = []
            for _, where in trees:
                n = instructions(where, rung, 7, record) - instructions(where, rung, 1, record)
                cells.append(f"{n / 600 / 1e3:.0f} k")
            print(f"| {rung} | {record} | " + " | ".join(cells) + " |")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="bench seconds per lockstep run")
    ap.add_argument("--realtime-seconds", type=float, default=10.0)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--pings", type=int, default=3000)
    ap.add_argument("--instructions", action="store_true",
                    help="instructions per frame under valgrind instead (4. above)")
    ap.add_argument("--before", type=Path, metavar="DIR", help="with --instructions: another checkout")
    ap.add_argument("--rungs", default="sil,process", help="with --instructions: rungs, comma-separated")
    args = ap.parse_args()
    if args.instructions:
        return main_instructions(args)
    rungs = ("sil", "sil (Python path)", "process", "zenoh")
    rtf = {r: [] for r in rungs}
    prof = {r: [] for r in rungs}
    limit = {"process": [], "zenoh": []}
    for rnd in range(args.rounds):
        print(f"[bench_loop] round {rnd + 1}/{args.rounds}", file=sys.stderr, flush=True)
        for r in rungs:
            python = r.endswith("(Python path)")
            res = run_loop(r.split()[0], args.seconds, lane=False if python else None)
            loop_s = sum(res.profile.values())
            rtf[r].append(res.realtime_factor)
            prof[r].append({k: v / res.frames * 1e6 for k, v in res.profile.items()}
                           | {"frame": loop_s / res.frames * 1e6,
                              "cpu": res.cpu_s / res.frames * 1e6})
        limit["process"].append(bare_pty_rate(args.pings) / RATE)
        limit["zenoh"].append(bare_zenoh_rate(args.pings) / RATE)
    med = lambda xs: statistics.median(xs)
    print("\n### Lockstep real-time factor at 100 Hz frames "
          f"(position-step-10, {args.seconds:g} s bench time, median of {args.rounds})\n")
    print("| rung | real-time factor | medium's bare ping-pong limit (as RTF) | fraction of the limit |")
    print("|---|---|---|---|")
    for r in rungs:
        lim = med(limit[r]) if r in limit else None
        print(f"| {r} | {med(rtf[r]):.0f}x | " + (f"{lim:.0f}x | {med(rtf[r]) / lim:.2f} |" if lim else "in-process, no medium | - |"))
    print("\n### Where a frame's wall time goes (µs per frame, median)\n")
    keys = ("lane", "plant", "sensors", "codec", "link", "firmware", "record", "frame", "cpu")
    print("| rung | " + " | ".join(keys) + " |")
    print("|---|" + "---|" * len(keys))
    for r in rungs:
        row = {k: med([p[k] for p in prof[r]]) for k in keys}
        print(f"| {r} | " + " | ".join(f"{row[k]:.1f}" for k in keys) + " |")
    print(f"\n### Real time at 100 Hz ({args.realtime_seconds:g} s, sil): tick lateness, ms\n")
    res = run_loop("sil", args.realtime_seconds, realtime=True)
    loop_late = np.asarray(res.record.timing["tick_lateness_s"]) * 1e3
    bare = bare_sleep_lateness(len(loop_late)) * 1e3
    print("| loop | p50 | p99 | max |")
    print("|---|---|---|---|")
    for name, late in (("bench loop (sil)", loop_late), ("bare sleep loop", bare)):
        print(f"| {name} | {np.percentile(late, 50):.3f} | {np.percentile(late, 99):.3f} | {late.max():.3f} |")
    print(f"\np99 ratio loop / bare: {np.percentile(loop_late, 99) / np.percentile(bare, 99):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
