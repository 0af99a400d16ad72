"""The `bench` command: one sub-command group per concern.

Each module in COMMAND_MODULES exposes ``register(subparsers)``, adding its sub-command(s) with
``set_defaults(func=...)``; ``func(args)`` returns the process exit code.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import os
import sys

# numpy's OpenBLAS starts a thread per core when numpy is imported (before any command runs); the
# bench's matrices are small (a sensor frame's map, a fit's normal equations), so its threads buy
# nothing and cost every command ≈ 9 ms of start-up, and a campaign's workers a thread per core
# each. A setting of the user's own wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from bench import __version__  # noqa: E402

# Each command's module, by the command names it registers: `bench CMD` imports only CMD's module
# (a run never pays for sysid's, the dashboard's or the optimiser's imports); `bench --help`, a
# bad command and the docs get every module. tests/test_cli_docs.py checks this table.
COMMANDS = {
    "plant": "bench.plant_cli",
    "sensors": "bench.sensors_cli",
    "sysid": "bench.sysid.cli",
    "link": "bench.link_cli",
    "run": "bench.run_cli", "run-suite": "bench.run_cli", "export": "bench.run_cli",
    "trajectory": "bench.trajectory.cli",
    "record": "bench.record.cli",
    "replay": "bench.replay_cli",
    "serve": "bench.serve_cli",
    "view": "bench.view_cli",
    "campaign": "bench.campaign.cli",
    "c-sources": "bench.csources_cli",
}
COMMAND_MODULES = list(dict.fromkeys(COMMANDS.values()))


from bench.errors import BenchError, UserError  # noqa: F401  (UserError kept for old imports)


def _command(argv: list[str] | None) -> str | None:
    """The command named on the command line (its first word that is no option), if known."""
    words = sys.argv[1:] if argv is None else argv
    first = next((w for w in words if not w.startswith("-")), None)
    return first if first in COMMANDS else None


def build_parser(argv: list[str] | None = None, *, full: bool = True) -> argparse.ArgumentParser:
    """The `bench` parser: with every command, or (full=False) with only the module of the
    command `argv` names (every module when it names none it knows)."""
    parser = argparse.ArgumentParser(
        prog="bench",
        description="HIL test bench for the two-link brachiating power-line inspection robot.",
    )
    parser.add_argument("--version", action="version", version=f"bench {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    command = None if full else _command(argv)
    for name in ([COMMANDS[command]] if command else COMMAND_MODULES):
        importlib.import_module(name).register(sub)
    return parser


def _terminate(signum, frame):
    """SIGTERM and SIGHUP unwind like Ctrl-C, so every `finally` runs: viewers, firmware
    processes, Zenoh sessions and archives are closed, not orphaned."""
    raise KeyboardInterrupt


def _parse(argv: list[str] | None) -> argparse.Namespace:
    """The parsed command line, its command's module imported with the cyclic collector paused:
    start-up allocates the modules' objects (~10^5, none of them garbage), and the collector's
    passes over them cost a run ~25 ms of CPU. What is loaded then is frozen (gc.freeze: later
    passes skip it) while the command runs; see main for when it is thawed."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        return build_parser(argv, full=False).parse_args(argv)
    finally:
        gc.freeze()
        if enabled:
            gc.enable()


def main(argv: list[str] | None = None) -> int:
    import signal
    import threading
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, _terminate)
    try:
        args = _parse(argv)
        try:
            return int(args.func(args) or 0)
        except BenchError as exc:
            print(f"bench: error: {exc}", file=sys.stderr)
            return exc.exit_code
        except BrokenPipeError:  # `bench ... | head`: the reader left; not an error of ours
            sys.stderr.close()
            return 0
        except OSError as exc:   # a disk, a device or a file system that failed under the work
            where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
            print(f"bench: error: {where}{exc.strerror or exc}", file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            print("bench: interrupted", file=sys.stderr)
            return 130
    finally:
        # A call with its own argv (a program or a test running commands in-process) thaws
        # what start-up froze; the process's own command line (argv None: `bench ...`, `python
        # -m bench`) ends the process, whose last collection then skips it (~10 ms a run).
        if argv is not None:
            gc.unfreeze()


def entry() -> None:
    """The `bench` command and `python -m bench`: main() on the process's own command line,
    then the process ends without the interpreter's teardown (freeing every module and object
    it holds: ≈ 25 ms of a `bench run`, a tenth of its time to verdict). By then every file the
    command wrote is closed; atexit handlers still run and stdio is flushed. A thread still
    alive that is not a daemon gets the normal exit, which waits for it."""
    try:
        code = main()
    except SystemExit as exc:   # argparse's --help and usage errors
        code = exc.code
    import threading
    if any(t.is_alive() and not t.daemon for t in threading.enumerate()
           if t is not threading.main_thread()):
        sys.exit(code)
    if code is None:
        code = 0
    elif not isinstance(code, int):   # sys.exit("message"), as the interpreter prints it
        print(code, file=sys.stderr)
        code = 1
    import atexit
    atexit._run_exitfuncs()   # (what the interpreter's exit would run first)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):   # a reader gone (`bench ... | head`), a closed stream
            pass
    os._exit(code & 0xFF)

