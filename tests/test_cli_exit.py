"""The `bench` command ends without the interpreter's teardown (bench.cli.entry), yet as a
normal exit would: atexit handlers run, stdout and stderr reach a pipe whole, the exit code is
the command's, and a thread still at work (not a daemon) is waited for."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

PROBE = """
import atexit, os, sys, threading, time
atexit.register(lambda: os.write(2, b"atexit ran\\n"))   # (straight to the fd: flushes nothing)
import bench.cli as cli
real, returned = cli.main, threading.Event()
def main(*args):
    try:
        return real(*args)
    finally:
        returned.set()
cli.main = main
if "thread" in sys.argv[1:2]:    # a thread that finishes its work only after main() returned
    sys.argv.pop(1)
    threading.Thread(target=lambda: (returned.wait(), time.sleep(0.2), print("thread done"))).start()
cli.entry()
"""


def _bench(*args):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}   # a pipe buffers
    return subprocess.run([sys.executable, "-c", PROBE, *args], cwd=REPO, capture_output=True,
                          text=True, timeout=120, env=env)


def test_an_error_keeps_its_code_and_message_and_atexit_runs(tmp_path):
    r = _bench("run", "no-such-scenario", "--out", str(tmp_path / "r"))
    assert r.returncode == 2, r
    assert "no-such-scenario: not a built-in scenario" in r.stderr
    assert r.stdout == "" and r.stderr.endswith("atexit ran\n")
    r = _bench("run", "damper")      # argparse's own exit
    assert r.returncode == 2 and "the following arguments are required: --out" in r.stderr


def test_a_long_output_reaches_the_pipe_whole():
    r = _bench("--help")
    want = subprocess.run([sys.executable, "-m", "bench", "--help"], cwd=REPO,
                          capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 == want.returncode
    assert r.stdout == want.stdout and len(want.stdout) > 500 and "atexit ran" in r.stderr


def test_a_run_passes_with_its_output_and_files(tmp_path):
    r = _bench("run", "damper", "--out", str(tmp_path / "r"))
    assert r.returncode == 0, r.stderr
    assert "PASSED" in r.stdout and r.stdout.rstrip().splitlines()[-1].startswith("run folder:")
    assert "atexit ran" in r.stderr
    assert (tmp_path / "r" / "verdict.json").stat().st_size > 0


def test_a_thread_still_at_work_is_waited_for(tmp_path):
    r = _bench("thread", "run", "no-such-scenario", "--out", str(tmp_path / "r"))
    assert r.returncode == 2
    assert "thread done" in r.stdout and "atexit ran" in r.stderr
