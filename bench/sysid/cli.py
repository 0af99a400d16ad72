"""`bench sysid <experiment> [simulate|estimate] ...`: parse the arguments, run, print.

Every experiment comes from bench.sysid.registry and is run through bench.sysid.run; this module
only builds the parsers and prints what a run returns (progress goes to stderr). See docs/sysid.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bench.console import QUIET, add_verbosity, verbosity
from bench.errors import UserInputError
from bench.values import int_arg


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows a default only where there is one worth showing."""

    def _get_help_string(self, action):
        if action.default in (None, [], False) or "default:" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


def register(subparsers) -> None:
    from bench.files import output_arg
    from bench.sysid.registry import EXPERIMENTS
    from bench.sysid.run import MAX_STARTS
    sysid = subparsers.add_parser(
        "sysid", help="system identification: estimate plant parameters from logs",
        description="System-identification experiments (ROBOT.md §10). Each one can simulate "
                    "itself on the bench (`simulate`) or estimate from a log (`estimate`, the "
                    "default). Logs are CSV: t in seconds, then the columns named in docs/sysid.md.")
    sub = sysid.add_subparsers(dest="experiment", metavar="EXPERIMENT")
    sub.required = True
    for name, exp in EXPERIMENTS.items():
        p = sub.add_parser(name, help=exp.help, description=exp.help + ". ACTION is `estimate` "
                           "(default: fit --log) or `simulate` (write a log and its truth to --out).",
                           formatter_class=_HelpFormatter)
        p.add_argument("action", nargs="?", choices=("estimate", "simulate"), default="estimate",
                       help="what to do")
        g = p.add_argument_group("estimate")
        g.add_argument("--log", type=Path, metavar="FILE", help="log to estimate from (CSV)")
        g.add_argument("--json-out", type=output_arg("--json-out"), metavar="OUT",
                       help="write the estimates as JSON here")
        p.add_argument("--json", action="store_true",
                       help="print the result (estimates; simulate: the truth) as JSON on stdout "
                            "instead of text")
        g.add_argument("--params", type=Path, metavar="FILE",
                       help="plant parameter file (TOML/JSON) applied before fitting")
        g.add_argument("--allow-partial", action="store_true",
                       help="fit a partial run archive (.mcap cut short, or of a run that did "
                            "not end); without it that is an error (exit 1)")
        g.add_argument("--accept-poor-fit", action="store_true",
                       help="exit 0 and write params.toml even when the fit fails its quality "
                            "check (the failure is still reported)")
        if exp.multistart:
            g.add_argument("--starts", type=int_arg("--starts", low=1, high=MAX_STARTS),
                           default=3, metavar="N",
                           help=f"multi-start count (1..{MAX_STARTS}; each start is a full fit)")
        c = p.add_argument_group("both")
        c.add_argument("--out", type=output_arg("--out"), metavar="DIR",
                       help="output folder: estimate writes estimates.json, report.md, PNGs and "
                            "params.toml; simulate writes the log and truth.json (required there)")
        c.add_argument("--seed", type=int_arg("--seed", low=0, high=2**32 - 1), default=None,
                       metavar="N", help="random seed, 0..2^32-1 (simulate: sensor noise, "
                                         "default 1; estimate: multi-start points, default 0)")
        c.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                       help="override a plant parameter (SI; repeatable)")
        s = p.add_argument_group("simulate")
        s.add_argument("--truth", action="append", default=[], metavar="NAME=VALUE",
                       help="true value of an estimated parameter (repeatable)")
        exp.add_arguments(p, g, s)
        add_verbosity(p)
        p.set_defaults(func=run)


def run(args) -> int:
    from bench.sysid import run as runner
    from bench.sysid.registry import EXPERIMENTS
    exp = EXPERIMENTS[args.experiment]
    say = (lambda _m: None) if verbosity(args) == QUIET else (lambda m: print(m, file=sys.stderr, flush=True))
    if args.action == "simulate":
        if args.out is None:
            raise UserInputError("simulate needs --out DIR")
        if args.log is not None:
            raise UserInputError("simulate writes a log; --log is for estimate")
        outcome = runner.simulate(exp, args, seed=1 if args.seed is None else args.seed)
    else:
        if args.log is None:
            raise UserInputError(f"estimate needs --log FILE (or use `bench sysid {exp.name} "
                                 "simulate`)")
        if args.truth:
            raise UserInputError("--truth is for simulate")
        outcome = runner.estimate(exp, args, seed=0 if args.seed is None else args.seed,
                                  progress=say, accept_poor_fit=args.accept_poor_fit)
    if args.json:      # stdout holds the JSON alone; the text goes to stderr as a note
        from bench.files import dumps_json
        for line in outcome.lines:
            say(line)
        sys.stdout.write(dumps_json(outcome.doc or {}))
    else:
        for line in outcome.lines:
            print(line)
    if outcome.failure is not None:
        raise outcome.failure
    return 0
