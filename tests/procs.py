"""Shared by the tests of processes the bench starts: find them in /proc, wait for them to go.

A process is named by (pid, start time), so a pid the kernel hands out again is not mistaken for
the one we saw; a zombie counts as gone (it runs nothing, and init reaps it).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GONE_WITHIN_S = 10.0   # "within a few seconds", generous for a loaded CI runner


def _stat(pid: int) -> tuple[str, str] | None:
    """(state, start time) of ``pid``, or None once it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()   # after "pid (comm) "
    return fields[0], fields[19]


def descendants(pid: int) -> dict[int, tuple[str, str]]:
    """{pid: (start time, command line)} of every living descendant of ``pid``."""
    out, todo = {}, [pid]
    while todo:
        try:
            tasks = list(Path(f"/proc/{todo.pop()}/task").iterdir())
        except OSError:   # gone meanwhile
            continue
        for task in tasks:
            try:
                kids = [int(k) for k in (task / "children").read_text().split()]
            except OSError:
                continue
            for kid in kids:
                st = _stat(kid)
                try:
                    cmd = Path(f"/proc/{kid}/cmdline").read_bytes().replace(b"\0", b" ")
                except OSError:
                    continue
                if st is not None and st[0] not in "ZX":
                    out[kid] = (st[1], cmd.decode(errors="replace").strip())
                    todo.append(kid)
    return out


def alive(pid: int, start: str) -> bool:
    st = _stat(pid)
    return st is not None and st[1] == start and st[0] not in "ZX"


def bench(*args: str, **popen) -> subprocess.Popen:
    """A `python -m bench ...` process, importing this tree."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "bench", *args], cwd=ROOT, env=env,
                            stdin=subprocess.DEVNULL, **popen)


def wait_for_descendant(proc: subprocess.Popen, needle: str, timeout: float = 60.0) -> int:
    """The pid of the first descendant of ``proc`` whose command line contains ``needle``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for pid, (_, cmd) in descendants(proc.pid).items():
            if needle in cmd:
                return pid
        if proc.poll() is not None:
            raise AssertionError(f"the bench exited ({proc.returncode}) before starting {needle}")
        time.sleep(0.05)
    raise AssertionError(f"no {needle} under the bench after {timeout:g} s")


def left_behind(kids: dict[int, tuple[str, str]], within: float = GONE_WITHIN_S) -> list[str]:
    """The command lines of ``kids`` still alive after ``within`` s (then killed, so that a
    failing test leaves nothing running either)."""
    deadline = time.monotonic() + within
    while time.monotonic() < deadline and any(alive(p, s) for p, (s, _) in kids.items()):
        time.sleep(0.05)
    left = [f"{p} {c}" for p, (s, c) in kids.items() if alive(p, s)]
    for p, (s, _) in kids.items():
        if alive(p, s):
            os.kill(p, signal.SIGKILL)
    return left


def sigkill_and_reap(proc: subprocess.Popen) -> None:
    proc.kill()
    proc.wait(timeout=10)
