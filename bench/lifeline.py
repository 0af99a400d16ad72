"""Children that end with the bench, however the bench ends: the lifeline (docs/firmware.md).

The bench holds the write end of one pipe for as long as it lives and never writes to it; each
child it starts gets the read end as ``--lifeline FD``. When the bench process ends, SIGKILL
included, the kernel closes the write end and the read end turns readable (end of file): the
child knows the bench is gone and exits. PR_SET_PDEATHSIG would fire when the *thread* that
forked ends, so a run started from a worker thread (bench serve, tests) would lose its firmware
early; a pipe belongs to the process. A bench that died before its child got going leaves the pipe
at end of file already, so there is no window in which the death is missed.

    spawn(cmd, ...)                  Popen(cmd + ["--lifeline", FD]): a child that takes the flag
    spawn(cmd, guard=True, ...)      a program that knows no lifeline, under its guard
                                     (python -m bench.lifeline --lifeline FD -- PROGRAM ...)
    spawn_watched(cmd, ...)          a program that knows no lifeline, as the bench's own child
                                     (signals reach it, not a guard), in its own process group;
                                     a watcher (python -m bench.lifeline --watch PID) ends the
                                     group when the lifeline closes
    add_argument(parser); watch(fd)  the child side, in a Python child
"""

from __future__ import annotations

import argparse
import os
import select
import signal
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

# subprocess is imported where a child is started: a child that only watches its lifeline (the
# zenoh rung's host) never loads it
if TYPE_CHECKING:
    import subprocess

FLAG = "--lifeline"
GRACE_S = 3.0   # a child's own clean-up gets this long once the bench is gone, then it is ended

_lock = threading.Lock()
_pipe: tuple[int, int] | None = None   # (read, write), kept open for this process's lifetime


def lifeline_fd() -> int:
    """The read end to hand a child (the pipe is made on first use). os.pipe's descriptors are
    not inheritable: only pass_fds hands on the read end, and no child ever holds the write end."""
    global _pipe
    with _lock:
        if _pipe is None:
            _pipe = os.pipe()
        return _pipe[0]


def python_env(env: dict | None = None) -> dict:
    """``env`` (default: ours) for a Python child that imports bench from where we did."""
    env = dict(os.environ if env is None else env)
    root = str(Path(__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    return env


def spawn(cmd: list[str], *, guard: bool = False, **popen) -> subprocess.Popen:
    """Start ``cmd`` with the lifeline; ``popen`` are subprocess.Popen's keywords. With ``guard``
    the program needs no --lifeline of its own: a small Python guard starts it, passes signals on,
    and stops it (SIGTERM, then SIGKILL after GRACE_S) when the lifeline closes."""
    fd = lifeline_fd()
    if guard:
        cmd = [sys.executable, "-m", "bench.lifeline", FLAG, str(fd), "--", *cmd]
        popen["env"] = python_env(popen.get("env"))
    else:
        cmd = [*cmd, FLAG, str(fd)]
    popen["pass_fds"] = (*popen.get("pass_fds", ()), fd)
    import subprocess
    return subprocess.Popen(cmd, **popen)


def spawn_watched(cmd: list[str], **popen) -> subprocess.Popen:
    """Start ``cmd`` (which takes no --lifeline) directly, in a new session and process group, so
    the bench's signals (kill and freeze faults) reach the program itself and, through its group,
    whatever it starts. A watcher process on the lifeline ends that group when the bench is
    gone; it exits by itself when the program does."""
    import subprocess
    child = subprocess.Popen(cmd, start_new_session=True, **popen)
    try:
        spawn([sys.executable, "-m", "bench.lifeline", "--watch", str(child.pid)],
              stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, env=python_env())
    except BaseException:
        child.kill()
        child.wait()
        raise
    return child


def signal_group(child: subprocess.Popen, sig: int) -> None:
    """``sig`` to a spawn_watched program's process group (the program and its children)."""
    try:
        os.killpg(child.pid, sig)
    except ProcessLookupError:
        pass


# -- the child side ------------------------------------------------------------------------------
def _fd_arg(text: str) -> int:
    try:
        fd = int(text)
        os.fstat(fd)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a file descriptor number: {text!r}") from None
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"{text} is not an open file descriptor "
                                         f"({exc.strerror})") from None
    return fd


def add_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(FLAG, type=_fd_arg, default=None, metavar="FD",
                        help="exit when descriptor FD (the bench's lifeline pipe) reaches end of "
                             "file: the process that started this one is gone")


def gone(fd: int, timeout: float | None = 0.0) -> bool:
    """True once the lifeline is readable (end of file: the bench is gone), within ``timeout``."""
    return bool(select.select([fd], [], [], timeout)[0])


def watch(fd: int | None, prog: str) -> None:
    """In a Python child: once the lifeline closes, SIGTERM this process (its own handler, if any,
    cleans up) and end it for good after GRACE_S. No-op without a lifeline."""
    if fd is None:
        return

    def wait() -> None:
        gone(fd, None)
        print(f"{prog}: the bench is gone (lifeline closed); exiting", file=sys.stderr, flush=True)
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(GRACE_S)
        os._exit(1)

    threading.Thread(target=wait, name="lifeline", daemon=True).start()


# -- the guard: `python -m bench.lifeline --lifeline FD -- PROGRAM ARGS...` ----------------------
def _stop(child: subprocess.Popen) -> None:
    import subprocess
    child.terminate()
    try:
        child.wait(GRACE_S)
    except subprocess.TimeoutExpired:
        child.kill()
        child.wait()


def _watch_group(pid: int, fd: int) -> int:
    """Until process `pid` exits (its pidfd turns readable, zombie included) or the lifeline
    closes; then SIGTERM its group, and SIGKILL it after GRACE_S."""
    try:
        pidfd = os.pidfd_open(pid)
    except ProcessLookupError:
        return 0
    ready = select.select([pidfd, fd], [], [])[0]
    if pidfd in ready:
        return 0
    for sig in (signal.SIGCONT, signal.SIGTERM):   # a frozen program cannot act on SIGTERM
        try:
            os.killpg(pid, sig)
        except ProcessLookupError:
            return 0
    if not select.select([pidfd], [], [], GRACE_S)[0]:
        try:
            os.killpg(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return 0


def _guard(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.lifeline",
                                 description="Run PROGRAM until it exits or the lifeline closes.")
    add_argument(ap)
    ap.add_argument("--watch", type=int, metavar="PID",
                    help="instead of starting PROGRAM: end process PID's group when the "
                         "lifeline closes; return when PID exits")
    ap.add_argument("program", nargs=argparse.REMAINDER, help="-- PROGRAM [ARGS...]")
    args = ap.parse_args(argv)
    if args.watch is not None:
        if args.lifeline is None:
            ap.error(f"--watch needs {FLAG} FD")
        return _watch_group(args.watch, args.lifeline)
    cmd = args.program[1:] if args.program[:1] == ["--"] else args.program
    if args.lifeline is None or not cmd:
        ap.error(f"needs {FLAG} FD and a PROGRAM")
    import subprocess
    try:
        child = subprocess.Popen(cmd)
    except OSError as exc:
        print(f"bench.lifeline: error: cannot start {cmd[0]}: {exc.strerror or exc}",
              file=sys.stderr)
        return 127
    for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):   # passed on, not acted on
        signal.signal(sig, lambda signum, frame: child.send_signal(signum))
    while child.poll() is None:
        if gone(args.lifeline, 0.2):
            _stop(child)
    if child.returncode < 0:   # die of the same signal, so our parent sees what the program saw
        if -child.returncode != signal.SIGKILL:
            signal.signal(-child.returncode, signal.SIG_DFL)
        os.kill(os.getpid(), -child.returncode)
    return child.returncode & 0xFF


if __name__ == "__main__":
    sys.exit(_guard(sys.argv[1:]))
