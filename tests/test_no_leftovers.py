"""Nothing left behind: a bench killed with SIGKILL takes every process it started with it (the
lifeline, bench/lifeline.py and docs/firmware.md), whatever it was running."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time

import pytest

from tests.procs import (GONE_WITHIN_S, ROOT, bench, descendants, left_behind, sigkill_and_reap,
                         wait_for_descendant)

pytestmark = pytest.mark.timeout(240)


def _kill_and_check(proc: subprocess.Popen) -> None:
    kids = descendants(proc.pid)
    assert kids, "the bench had started nothing"
    sigkill_and_reap(proc)
    left = left_behind(kids)
    assert not left, f"still running {GONE_WITHIN_S:g} s after the bench was killed: {left}"


def _wait_for_frames(proc: subprocess.Popen, mcap, stderr, timeout: float = 60.0) -> None:
    """Until the run's archive grows: the firmware is up and answering frames (a firmware
    killed at its start would end for want of a port, lifeline or not)."""
    deadline = time.monotonic() + timeout
    while not (mcap.is_file() and mcap.stat().st_size > 100_000):
        assert proc.poll() is None and time.monotonic() < deadline, \
            f"the run did not get going: {stderr.read_text()[-2000:]}"
        time.sleep(0.05)


@pytest.mark.parametrize("rung, program", [("process", "brachiator_fw"),
                                           ("zenoh", "bench.loop.zenoh_firmware")])
def test_a_killed_run_takes_its_firmware_with_it(tmp_path, rung, program):
    err = open(tmp_path / "bench.stderr", "w")
    # a loaded runner must not lose the firmware before the kill: generous answer timeouts
    proc = bench("run", "damper", "--firmware", rung, "--set", "scenario.duration=600",
                 "--set", "loop.answer_timeout=30", "--set", "loop.handshake_timeout=30",
                 "--out", str(tmp_path / "run"), stdout=subprocess.DEVNULL, stderr=err)
    try:
        wait_for_descendant(proc, program)
        _wait_for_frames(proc, tmp_path / "run" / "run.mcap", tmp_path / "bench.stderr")
        _kill_and_check(proc)
    finally:
        if proc.poll() is None:
            sigkill_and_reap(proc)
        err.close()


def test_a_killed_link_test_takes_its_echo_peer_with_it(tmp_path):
    """A Zenoh echo peer reconnects for ever; the serial and CAN ones end when their pty relay
    (whose stop pipe is a lifeline of its own) goes with the bench."""
    proc = bench("link", "test", "--transport", "zenoh", "--frames", "20000", "--rate", "200",
                 "--json-out", str(tmp_path / "link.json"), stdout=subprocess.DEVNULL,
                 stderr=subprocess.PIPE, text=True)
    try:
        wait_for_descendant(proc, "bench.transports.echo")
        for line in proc.stderr:   # frames going both ways
            if " back" in line and not line.rstrip().endswith(" 0 back"):
                break
        _kill_and_check(proc)
    finally:
        if proc.poll() is None:
            sigkill_and_reap(proc)


def test_a_killed_viewer_command_takes_rerun_with_it(tmp_path):
    run = tmp_path / "run"
    done = subprocess.run([sys.executable, "-m", "bench", "run", "damper", "--out", str(run)],
                          cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)),
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    proc = bench("view", str(run), "--serve", "--web-port", "0", stdout=subprocess.PIPE,
                 stderr=subprocess.DEVNULL, text=True)
    try:
        for line in proc.stdout:   # printed once rerun listens
            if line.startswith("web viewer:"):
                break
        wait_for_descendant(proc, "rerun")
        _kill_and_check(proc)
    finally:
        if proc.poll() is None:
            sigkill_and_reap(proc)


# A parent that starts the `process` rung from a worker thread which then ends (as bench serve
# and tests do), prints the firmware's pid, and waits to be killed.
_THREAD_PARENT = textwrap.dedent("""
    import pathlib, tempfile, threading, time
    from bench.loop.rungs import open_rung
    links, work = [], pathlib.Path(tempfile.mkdtemp())
    th = threading.Thread(target=lambda: links.append(open_rung("process", {}, work)))
    th.start(); th.join()
    while "ready on" not in (work / "firmware.stderr").read_text():   # its port is open
        time.sleep(0.05)
    print(links[0].process.pid, flush=True)
    time.sleep(600)
""")


def test_a_firmware_outlives_the_thread_that_started_it_not_the_process():
    """PR_SET_PDEATHSIG would fire when the starting thread ends; the lifeline is the process."""
    proc = subprocess.Popen([sys.executable, "-c", _THREAD_PARENT], cwd=ROOT,
                            stdout=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONPATH=str(ROOT)))
    try:
        pid = int(proc.stdout.readline())
        time.sleep(1.0)
        kids = descendants(proc.pid)
        assert pid in kids, "the firmware died with the thread that started it"
        sigkill_and_reap(proc)
        left = left_behind(kids)
        assert not left, f"still running after the process that started them died: {left}"
    finally:
        if proc.poll() is None:
            sigkill_and_reap(proc)


def _cpu_s(pid: int) -> float:
    fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def test_a_hung_up_firmware_waits_without_spinning():
    """brachiator_fw run by hand (no lifeline) on a pty whose far side is gone waits for it to
    come back: it used to spin on the end of file at a third of a core."""
    from bench.firmware import firmware_paths
    from bench.transports.pty import LinkedPty

    link = LinkedPty()
    proc = subprocess.Popen([str(firmware_paths()["brachiator_fw"]), "--port", link.a_path],
                            stdin=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        assert "ready on" in proc.stderr.readline()
        link.close()   # the relay and our ends of the pair: nobody on the far side
        time.sleep(0.5)
        before = _cpu_s(proc.pid)
        time.sleep(3.0)
        assert _cpu_s(proc.pid) - before < 0.1, "it spins while the port is hung up"
        proc.terminate()
        assert proc.wait(timeout=10) == 0
        assert "hung up; waiting" in proc.stderr.read()
    finally:
        link.close()
        if proc.poll() is None:
            sigkill_and_reap(proc)


def test_the_guard_stops_its_program_when_the_lifeline_closes():
    """`python -m bench.lifeline` runs a program that knows no lifeline (rerun): it passes a
    SIGTERM on and dies as its program did, and stops the program once the lifeline closes."""
    def guarded(r):
        return subprocess.Popen([sys.executable, "-m", "bench.lifeline", "--lifeline", str(r),
                                 "--", "sleep", "60"], cwd=ROOT, pass_fds=(r,),
                                env=dict(os.environ, PYTHONPATH=str(ROOT)))

    r, w = os.pipe()
    guard = None
    try:
        guard = guarded(r)
        sleeper = wait_for_descendant(guard, "sleep 60")
        guard.terminate()   # passed on: sleep dies of it, and the guard of the same
        assert guard.wait(timeout=GONE_WITHIN_S) == -15
        guard = guarded(r)
        sleeper = wait_for_descendant(guard, "sleep 60")
        kids = descendants(guard.pid)
        os.close(w)
        w = -1
        assert guard.wait(timeout=GONE_WITHIN_S) == -15
        assert not left_behind(kids), f"sleep {sleeper} outlived the lifeline"
    finally:
        os.close(r)
        if w >= 0:
            os.close(w)
        if guard is not None and guard.poll() is None:
            sigkill_and_reap(guard)
