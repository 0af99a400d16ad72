"""The live dashboard's costs: per loop frame, and the time to the first view.

    python benchmarks/bench_dashboard.py [--rounds 3] [--serve]            # cost per frame
    python benchmarks/bench_dashboard.py --first-view [--load 3] [--rounds 2]

Per frame: a lockstep run against the Python firmware over inproc at 100 Hz and at 1 kHz plant
rows, with RerunListener (every row batched into columns, the robot drawn every frame, run.rrd
written) and without, interleaved in the same process (best of rounds). `--serve` adds a run
streaming to the web viewer's gRPC proxy on 127.0.0.1 as well (no browser attached). Closing the
.rrd (flush + `rerun rrd optimize`) is a once-per-run cost, timed apart.

First view (`--first-view`): each command that serves the web viewer is started, and as soon as it
prints its URL a headless rerun client (tests.dashboard_clients.StreamSaver) and Debian's headless
Chromium open it. Measured from the command's start: the URL, the last byte of the run at the
client (all the data is in a viewer; the client's own start included), the viewer's first frame
(any screenshot not blank: rerun's own start, before any data shows) and the first screenshot
showing the data (the robot's links in the robot panel; the baseline's line colour); also the CPU
seconds the rerun server and Chromium used until then. The baseline is rerun's minimal example
served the same way: one scalar series (400 points) logged into an empty web viewer. `--load N`
runs N busy processes per core beside it all (as tests/busy.py). Interleaved rounds; the median is
printed. A markdown table each time (docs/PERFORMANCE.md keeps them).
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


def per_frame(args) -> None:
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


# -- the first view ----------------------------------------------------------------------------------
BASELINE_POINTS = 400


def baseline_child() -> None:
    """rerun's minimal example served the bench's way: an empty web viewer on 127.0.0.1, then
    one scalar series (in the dashboard's truth colour) over gRPC; serves until ended."""
    from dashboards import layout as L
    from dashboards import viewer as V
    proc = V.start_web(web_port=0)
    V.announce(proc)
    import numpy as np
    import rerun as rr
    rec = rr.RecordingStream("baseline")
    rec.set_sinks(rr.GrpcSink(proc.grpc_url))
    rec.log("scalar", rr.SeriesLines(colors=[L.TRUTH], widths=[3.0]), static=True)
    t = np.arange(BASELINE_POINTS) * 0.01
    rec.send_columns("scalar", indexes=[rr.TimeColumn("t", duration=t)],
                     columns=rr.Scalars.columns(scalars=np.sin(3.0 * t)))
    rec.flush()
    rec.disconnect()
    proc.wait()


def files_child(run_dir: str) -> None:
    """Before the fix, for comparison: the web viewer given run.rrd and the blueprint as files to
    load itself (rerun's server then spins a core while it serves)."""
    import dashboards
    from dashboards import viewer as V
    from dashboards.replay import run_parameters
    with tempfile.TemporaryDirectory() as tmp:
        rbl = Path(tmp) / "dashboard.rbl"
        dashboards.blueprint(run_parameters(run_dir)).save(dashboards.APP_ID, str(rbl))
        web, grpc = V.free_port(), V.free_port()
        proc = V.ViewerProcess([V.rerun_program(), "--serve-web", "--bind", V.HOST, "--port",
                                str(grpc), "--web-viewer-port", str(web),
                                str(Path(run_dir) / dashboards.RRD_FILE), str(rbl)],
                               grpc, web, "rerun web viewer (files)")
        V.announce(proc)
        proc.wait()


def first_view(cmd: list[str], seen, tmp: Path, timeout: float) -> dict:
    """One command: seconds from its start to the URL, to all data at a client, to the first
    view; the rerun server's CPU seconds until that view."""
    import threading
    import time
    from urllib.parse import urlparse
    from tests.dashboard_clients import (Browser, StreamSaver, chromium_path, cpu_seconds,
                                         grpc_url_of, rerun_serving, robot_pixels, served_command)
    chromium = chromium_path()
    if chromium is None:
        sys.exit("bench_dashboard: --first-view needs Debian's chromium (make setup)")
    with served_command(cmd, cwd=ROOT) as served:
        url = served.wait_url(timeout)
        grpc = grpc_url_of(url)
        saver = StreamSaver(grpc, tmp / "got.rrd")
        sizes: list[tuple[float, int]] = []
        stop = threading.Event()

        def watch():
            while not stop.is_set():
                sizes.append((time.monotonic(), saver.size()))
                time.sleep(0.05)
        watcher = threading.Thread(target=watch, daemon=True)
        watcher.start()
        browser = Browser(chromium)
        painted: list[float] = []     # when the viewer first drew anything (its own start)

        def seen_or_painted(png):
            if not painted and robot_pixels(png)[0] > 10:
                painted.append(time.monotonic())
            return seen(png)
        try:
            browser.open(url)
            _, at = browser.wait_for(seen_or_painted, timeout)
            server = rerun_serving(urlparse(grpc).port)
            cpu = cpu_seconds(server) if server else 0.0
            browser_cpu = browser.cpu_seconds()
        finally:
            browser.close()
            stop.set()
            watcher.join()
            saver.stop()
    final = max((n for _, n in sizes), default=0)    # before the saver's own end of file
    data = next((t for t, n in sizes if n >= final and n > 0), None)
    since = served.t0
    return {"url": served.url_t - since, "data": None if data is None else data - since,
            "painted": painted[0] - since if painted else None,
            "view": None if at is None else at - since, "cpu": cpu, "browser": browser_cpu}


def first_view_cases(tmp: Path) -> list[tuple[str, list[str], object]]:
    """(label, command, seen(png)) for the baseline and each way the bench serves a run."""
    from dashboards import layout as L
    from tests.dashboard_clients import bench_command, colour_pixels, robot_pixels
    from bench.run import run_scenario
    from bench.scenario import load
    recorded, bare = tmp / "recorded", tmp / "bare"
    run_scenario(load(ROOT / "scenarios" / "damper.toml"), "sil", recorded, rrd=True)
    run_scenario(load(ROOT / "scenarios" / "damper.toml"), "sil", bare)
    me = [sys.executable, str(Path(__file__).resolve())]

    def robot(png):
        std, links = robot_pixels(png)
        return std > 10 and links >= 30
    return [
        ("baseline: rerun's minimal example (one scalar) into an empty web viewer",
         me + ["--baseline-child"], lambda png: colour_pixels(png, L.TRUTH) >= 30),
        ("before: the web viewer given run.rrd + dashboard.rbl to load (its server spins)",
         me + ["--files-child", str(recorded)], robot),
        ("`bench view DIR --serve` (run.rrd sent over gRPC)",
         bench_command("view", str(recorded), "--serve", "--web-port", "0"), robot),
        ("`bench view DIR --serve`, no run.rrd (logged into the viewer)",
         ["FRESH", str(bare)], robot),
        ("`bench run damper --firmware sil --serve` (live, lockstep)",
         ["LIVE", str(tmp / "live")], robot),
    ]


def _command(cmd: list[str], round_no: int) -> list[str]:
    """FRESH and LIVE need a new folder each round (a run.rrd to make, a run folder to write)."""
    import shutil
    from tests.dashboard_clients import bench_command
    if cmd[0] == "FRESH":
        bare = Path(cmd[1])
        (bare / "run.rrd").unlink(missing_ok=True)
        return bench_command("view", str(bare), "--serve", "--web-port", "0")
    if cmd[0] == "LIVE":
        out = Path(f"{cmd[1]}{round_no}")
        shutil.rmtree(out, ignore_errors=True)
        return bench_command("run", "damper", "--firmware", "sil", "--serve", "--web-port", "0",
                             "--out", str(out), "-q")
    return cmd


def _median(values) -> str:
    got = [v for v in values if v is not None]
    if not got:
        return "never"
    text = f"{statistics.median(got):.1f} s"
    return text if len(got) == len(values) else f"{text} ({len(values) - len(got)} never)"


def first_views(args) -> None:
    import os
    import subprocess
    n_hogs = args.load * (os.cpu_count() or 1)
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n_hogs)]
    try:
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            cases = first_view_cases(tmp)
            results = {label: [] for label, _, _ in cases}
            for r in range(args.rounds):
                for label, cmd, seen in cases:
                    got = first_view(_command(cmd, r), seen, tmp, args.timeout)
                    results[label].append(got)
                    print(f"  round {r + 1}: {label}: " + ", ".join(
                        f"{k} {v if v is None or isinstance(v, dict) else round(v, 1)}"
                        for k, v in got.items()), file=sys.stderr, flush=True)
    finally:
        for h in hogs:
            h.kill()
        for h in hogs:
            h.wait()
    load = f"{args.load} busy processes per core beside it" if args.load else "no added load"
    print(f"\n## Time to the first view ({load}; median of {args.rounds} interleaved rounds; "
          f"seconds from the command's start)\n")
    print("| served | URL printed | all data at a client | viewer's first frame | first view "
          "of the data | CPU until then: rerun server | Chromium (of it software GPU) |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for label, rows in results.items():
        print(f"| {label} | {_median([x['url'] for x in rows])} | "
              f"{_median([x['data'] for x in rows])} | {_median([x['painted'] for x in rows])} | "
              f"{_median([x['view'] for x in rows])} | "
              f"{_median([x['cpu'] for x in rows])} | "
              f"{_median([sum(x['browser'].values()) for x in rows])} "
              f"({_median([x['browser']['gpu'] for x in rows])}) |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=None, help="per frame: 3; first view: 2")
    ap.add_argument("--serve", action="store_true", help="per frame: also stream to the web viewer's proxy")
    ap.add_argument("--first-view", action="store_true", help="time to the first view instead")
    ap.add_argument("--load", type=int, default=0, metavar="N",
                    help="first view: N busy processes per core beside it")
    ap.add_argument("--timeout", type=float, default=240.0, help="first view: give up after (s)")
    ap.add_argument("--baseline-child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--files-child", metavar="DIR", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.baseline_child:
        return baseline_child()
    if args.files_child:
        return files_child(args.files_child)
    if args.first_view:
        args.rounds = args.rounds or 2
        return first_views(args)
    args.rounds = args.rounds or 3
    per_frame(args)


if __name__ == "__main__":
    main()
