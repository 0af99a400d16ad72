"""Run a command beside CPU hogs, as on a shared CI runner: `make test-loaded`.

    python -m tests.busy [--per-core 3] -- COMMAND ...

Starts per-core x nproc busy processes (plain spin loops at normal priority), runs COMMAND, stops
the hogs whatever happens, and exits with COMMAND's status.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys

SPIN = "while True: pass"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tests.busy", description=__doc__.split("\n")[0])
    ap.add_argument("--per-core", type=int, default=3, help="busy processes per core (default 3)")
    ap.add_argument("command", nargs=argparse.REMAINDER, help="-- COMMAND ...")
    args = ap.parse_args(argv)
    cmd = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not cmd:
        ap.error("give the command to run after --")
    n = args.per_core * (os.cpu_count() or 1)
    print(f"tests.busy: {n} busy processes ({args.per_core} per core) beside: {' '.join(cmd)}",
          file=sys.stderr, flush=True)
    hogs = [subprocess.Popen([sys.executable, "-c", SPIN]) for _ in range(n)]
    try:
        return subprocess.call(cmd)
    except KeyboardInterrupt:
        return 130
    finally:
        for h in hogs:
            h.send_signal(signal.SIGKILL)
        for h in hogs:
            h.wait()


if __name__ == "__main__":
    sys.exit(main())
