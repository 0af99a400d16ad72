"""The scenario flags every runner shares: `--set SECTION.KEY=VALUE` and `--faults FILE`."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_override_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the repeatable --set and --faults flags (parsed by `scenario_from_args`)."""
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="override one scenario value (repeatable), checked like the file's, "
                             "e.g. --set plant.t_close=0.25 (docs/scenarios.md)")
    parser.add_argument("--faults", action="append", default=[], type=Path, metavar="TOML",
                        help="add the [[faults]] tables of another file (repeatable)")


def scenario_from_args(path, args: argparse.Namespace):
    """load(path) with the --set overrides and each --faults file's faults, resolved once."""
    from bench.scenario.model import load

    return load(path, getattr(args, "set", None) or (), getattr(args, "faults", None) or ())
