"""The `bench` command: one sub-command group per concern.

Each module in COMMAND_MODULES exposes ``register(subparsers)``, adding its sub-command(s) with
``set_defaults(func=...)``; ``func(args)`` returns the process exit code.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from bench import __version__

COMMAND_MODULES = [
    "bench.plant_cli",
    "bench.sensors.cli",
    "bench.sysid.cli",
    "bench.link_cli",
    "bench.run_cli",
    "bench.trajectory.cli",
    "bench.record.cli",
    "bench.replay_cli",
    "bench.serve_cli",
    "bench.view_cli",
    "bench.campaign.cli",
]


from bench.errors import BenchError, UserError  # noqa: F401  (UserError kept for old imports)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="bench",
        description="HIL test bench for the two-link brachiating power-line inspection robot.",
    )
    parser.add_argument("--version", action="version", version=f"bench {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def _terminate(signum, frame):
    """SIGTERM and SIGHUP unwind like Ctrl-C, so every `finally` runs: viewers, firmware
    processes, Zenoh sessions and archives are closed, not orphaned."""
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    import signal
    import threading
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, _terminate)
    args = build_parser().parse_args(argv)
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
