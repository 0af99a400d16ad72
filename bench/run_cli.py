"""`bench run`, `bench run-suite`, `bench export`: scenarios against a firmware, and their records."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bench.errors import UserInputError

from bench.scenario.builtin import builtin_scenarios, load_scenario  # noqa: F401 (re-export)


def _progress(prefix: str):
    if not sys.stderr.isatty():
        return None

    def show(k, n):
        print(f"\r{prefix}: frame {k}/{n}", end="", file=sys.stderr, flush=True)
    return show


def _add_common(p: argparse.ArgumentParser) -> None:
    from bench.values import int_arg
    p.add_argument("--firmware", default=None, metavar="RUNG",
                   help="sil | process | zenoh | serial:PORT | can:INTERFACE[:CHANNEL] (default: the "
                        "scenario's [loop] rung, sil unless it says otherwise)")
    p.add_argument("--seed", type=int_arg("--seed", low=0, high=2**63 - 1), default=None,
                   help="override the scenario's seed")
    p.add_argument("--realtime", action="store_true", help="pace the run on the wall clock (default: lockstep)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override a scenario value (repeatable), e.g. --set plant.t_close=0.25")
    p.add_argument("--faults", action="append", default=[], metavar="FILE",
                   help="add the [[faults]] tables of another file (repeatable)")


def register(sub) -> None:
    p = sub.add_parser("run", help="run one scenario against a firmware and judge it",
                       description="Run a scenario (a built-in name or a path) at one rung of the "
                                   "ladder; exit 0 when the verdict passes, 1 when it fails, 2 for bad input.")
    p.add_argument("scenario", help=f"built in: {', '.join(builtin_scenarios()) or '(none yet)'}; or a .toml path")
    _add_common(p)
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="the run folder to write")
    view = p.add_mutually_exclusive_group()
    view.add_argument("--viewer", action="store_true", help="watch live in rerun's native viewer")
    view.add_argument("--serve", action="store_true",
                      help="serve rerun's web viewer on 127.0.0.1 (loopback only) and print its URL")
    from bench.values import int_arg as _int_arg
    p.add_argument("--web-port", type=_int_arg("--web-port", low=0, high=65535), default=None,
                   metavar="N", help="the web viewer's port with --serve (default: a free one)")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("run-suite", help="run several scenarios (a CI job) and write one JUnit file",
                       description="Run each scenario at the given rung; exit 0 only when every verdict passes.")
    p.add_argument("scenarios", nargs="+", help="built-in names or .toml paths")
    _add_common(p)
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="one run folder per scenario inside")
    p.add_argument("--junit", type=Path, metavar="FILE", help="write all verdicts as one JUnit XML file")
    p.set_defaults(func=cmd_run_suite)

    p = sub.add_parser("export", help="a run's channel as CSV or Parquet",
                       description="Write one channel group of a run folder as a table: t first, "
                                   "then the group's signals, one row per frame. Reads the run's "
                                   "MCAP archive (run.mcap) when it has one, else its record.npz.")
    p.add_argument("run_dir", type=Path, metavar="DIR")
    p.add_argument("--channel", default="plant",
                   help="plant | sensors | sensors_si | actuators | telemetry (default %(default)s)")
    out = p.add_mutually_exclusive_group(required=True)
    out.add_argument("--csv", type=Path, metavar="FILE", help="write CSV")
    out.add_argument("--parquet", type=Path, metavar="FILE", help="write Parquet (units in the field metadata)")
    p.set_defaults(func=cmd_export)


def _check_out(out: Path, inputs) -> None:
    """The run folder: usable, and no input of the run inside it where the run writes a file."""
    from bench.files import OutputPathError, check_output_dir
    from bench.loop.runner import RUN_FILES
    check_output_dir(out, flag="--out", inputs=inputs)
    for src in inputs:
        if src is not None and Path(src).resolve().parent == out.resolve() \
                and Path(src).name in RUN_FILES:
            raise OutputPathError(f"--out {out}: the run would write over its input {src}; "
                                  f"choose another folder")


def _print_summary(verdict, out: Path) -> None:
    from bench.verdict import summary_lines
    for line in summary_lines(verdict, out):
        print(line)


def cmd_run(args) -> int:
    from bench.loop.rungs import parse_rung
    from bench.loop.runner import run_scenario
    if args.firmware:
        parse_rung(args.firmware)
    scn = load_scenario(args.scenario, args.set, args.faults, args.seed)
    rung = args.firmware or scn["loop"]["rung"]
    _check_out(args.out, [scn.path])   # run_scenario checks the rest before it makes the folder
    dashboard = None
    if args.viewer or args.serve:
        dashboard = {"spawn": args.viewer, "serve": args.serve, "web_port": args.web_port}
    if args.web_port is not None and not args.serve:
        raise UserInputError("--web-port is for --serve")
    served = []

    def started(dash):
        if args.serve and dash.viewer is not None:
            served.append(dash)
            print(f"web viewer: {dash.viewer.url}", flush=True)

    verdict = run_scenario(scn, rung, args.out, realtime=True if args.realtime else None,
                           progress=_progress(scn.name), dashboard=dashboard, on_start=started)
    if sys.stderr.isatty():
        print(file=sys.stderr)
    _print_summary(verdict, args.out)
    if served:
        print("serving the web viewer until Ctrl-C", flush=True)
        try:
            served[0].viewer.wait()
        except KeyboardInterrupt:
            served[0].stop_viewer()
    return 0 if verdict.passed else 1


def cmd_run_suite(args) -> int:
    from bench.files import check_output_file
    from bench.loop.rungs import parse_rung
    from bench.loop.runner import preflight, run_scenario
    from bench.verdict import write_junit
    if args.firmware:
        parse_rung(args.firmware)
    scns = [load_scenario(s, args.set, args.faults, args.seed) for s in args.scenarios]
    names = [s.name for s in scns]
    if len(set(names)) != len(names):
        raise UserInputError(f"run-suite: scenario names repeat ({', '.join(names)}); each gets its own folder")
    for scn in scns:   # every scenario checked before the first run: a typo costs no suite
        preflight(scn, args.firmware or scn["loop"]["rung"])
    _check_out(args.out, [s.path for s in scns])
    if args.junit:
        check_output_file(args.junit, flag="--junit", inputs=[s.path for s in scns])
    verdicts = []
    for i, scn in enumerate(scns, 1):
        rung = args.firmware or scn["loop"]["rung"]
        print(f"[{i}/{len(scns)}] {scn.name} @ {rung}", flush=True)
        v = run_scenario(scn, rung, args.out / scn.name,
                         realtime=True if args.realtime else None)
        verdicts.append(v)
        print(f"      {'PASSED' if v.passed else 'FAILED'}: {v.full_reason()}", flush=True)
    if args.junit:
        write_junit(args.junit, verdicts)
    passed = sum(v.passed for v in verdicts)
    print(f"{passed} passed, {len(verdicts) - passed} failed")
    return 0 if passed == len(verdicts) else 1


def cmd_export(args) -> int:
    from bench.files import check_output_file, write_csv
    from bench.loop.record import RECORD_FILE, RunRecord
    from bench.loop.runner import ARCHIVE_FILE
    out = args.csv or args.parquet
    archive = args.run_dir / ARCHIVE_FILE
    from bench.loop.runner import RUN_FILES
    flag, suffix = ("--csv", ".csv") if args.csv else ("--parquet", ".parquet")
    if out.suffix.lower() != suffix:
        raise UserInputError(f"{flag} {out}: give a {suffix} file name")
    check_output_file(out, flag=flag, inputs=[args.run_dir / n for n in RUN_FILES])
    use_archive = archive.is_file()
    if use_archive and (args.run_dir / RECORD_FILE).is_file():
        from bench.record import open_archive
        use_archive = open_archive(archive).complete   # a cut-short archive: the full record
    if use_archive:
        from bench.record import export
        export(archive, args.channel, out)
    else:
        if args.parquet:
            why = "is cut short (`bench record recover` it)" if archive.is_file() else "is missing"
            raise UserInputError(f"{args.run_dir}: its {ARCHIVE_FILE} {why}; Parquet is written "
                                 "from the archive")
        rec = RunRecord.load(args.run_dir)
        if args.channel not in rec.groups():
            raise UserInputError(f"--channel {args.channel}: not in {args.run_dir} (it has "
                                 f"{', '.join(rec.groups())})")
        t, cols = rec.group(args.channel)
        write_csv(out, {"t": t, **cols}, float_format="%.17g")
    print(f"{out}: channel {args.channel} of {args.run_dir}")
    return 0
