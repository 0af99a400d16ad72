"""`bench run`, `bench run-suite`, `bench export`: scenarios against a firmware, and their records."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from bench.errors import BenchError, UserInputError

from bench.scenario.builtin import builtin_scenarios, load_scenario  # noqa: F401 (re-export)


def _add_common(p: argparse.ArgumentParser) -> None:
    from bench.console import add_verbosity
    from bench.values import int_arg
    add_verbosity(p)
    p.add_argument("--firmware", default=None, metavar="RUNG",
                   help="sil | process | zenoh | qemu | exec:CMD | serial:PORT | can:INTERFACE[:CHANNEL] (default: the "
                        "scenario's [loop] rung, sil unless it says otherwise)")
    p.add_argument("--seed", type=int_arg("--seed", low=0, high=2**63 - 1), default=None,
                   help="override the scenario's seed")
    p.add_argument("--realtime", action="store_true", help="pace the run on the wall clock (default: lockstep)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override a scenario value (repeatable), e.g. --set plant.t_close=0.25")
    p.add_argument("--faults", action="append", default=[], metavar="FILE",
                   help="add the [[faults]] tables of another file (repeatable)")
    p.add_argument("--replace", action="store_true",
                   help="replace an earlier run in the run folder(s): its files are deleted first "
                        "(refused for a folder that holds anything else)")
    p.add_argument("--rrd", action="store_true",
                   help="also write run.rrd, rerun's recording, from the run's archive after the "
                        "run (`bench view DIR` makes it when asked; --viewer/--serve write it live)")


def register(sub) -> None:
    from bench.console import add_verbosity
    from bench.files import output_arg
    p = sub.add_parser("run", help="run one scenario against a firmware and judge it",
                       description="Run a scenario (a built-in name or a path) at one rung of the "
                                   "ladder; exit 0 when the verdict passes, 1 when it fails, 2 for bad input.")
    p.add_argument("scenario", help=f"built in: {', '.join(builtin_scenarios()) or '(none yet)'}; or a .toml path")
    _add_common(p)
    p.add_argument("--out", required=True, type=output_arg("--out"), metavar="DIR",
                   help="the run folder to write: a new or empty folder (or, with --replace, an "
                        "earlier run's)")
    view = p.add_mutually_exclusive_group()
    view.add_argument("--viewer", action="store_true", help="watch live in rerun's native viewer")
    view.add_argument("--serve", action="store_true",
                      help="serve rerun's web viewer on 127.0.0.1 (loopback only) and print its URL")
    from bench.values import int_arg as _int_arg
    p.add_argument("--web-port", type=_int_arg("--web-port", low=0, high=65535), default=None,
                   metavar="N",
                   help="the web viewer's port with --serve (default: 9090; 0: a free one)")
    p.add_argument("--junit", type=output_arg("--junit"), metavar="FILE",
                   help="also write the verdict as JUnit XML here, outside the run folder (every "
                        "outcome writes it: bad input and a failed set-up as an <error>)")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("run-suite", help="run several scenarios (a CI job) and write one JUnit file",
                       description="Run each scenario at the given rung; exit 0 only when every verdict passes.")
    p.add_argument("scenarios", nargs="+", help="built-in names or .toml paths")
    _add_common(p)
    p.add_argument("--out", required=True, type=output_arg("--out"), metavar="DIR",
                   help="one run folder per scenario inside (DIR/NAME)")
    p.add_argument("--junit", type=output_arg("--junit"), metavar="FILE",
                   help="write all verdicts as one JUnit XML file, whatever the outcome (interrupted: "
                        "the finished runs and an <error> for the unfinished one; bad input or a "
                        "failed set-up: an <error>)")
    p.set_defaults(func=cmd_run_suite)

    p = sub.add_parser("export", help="a run's channel as CSV or Parquet",
                       description="Write one channel group of a run folder as a table: t first, "
                                   "then the group's signals, one row per frame, from the run's "
                                   "MCAP archive (run.mcap).")
    p.add_argument("run_dir", type=Path, metavar="DIR")
    p.add_argument("--channel", default="plant",
                   help="plant | sensors | sensors_si | actuators | telemetry (default %(default)s)")
    out = p.add_mutually_exclusive_group(required=True)
    out.add_argument("--csv", type=output_arg("--csv"), metavar="FILE",
                     help="write CSV (types and units in FILE-metadata.json beside it)")
    out.add_argument("--parquet", type=output_arg("--parquet"), metavar="FILE",
                     help="write Parquet (units in the field metadata)")
    p.add_argument("--allow-partial", action="store_true",
                   help="export a partial archive (cut short, or of a run that did not end) when "
                        "the run has nothing whole; without it that is an error (exit 1)")
    add_verbosity(p)
    p.set_defaults(func=cmd_export)


def _print_summary(verdict, out: Path) -> None:
    from bench.verdict import summary_lines
    for line in summary_lines(verdict, out):
        print(line)


def cmd_run(args) -> int:
    from bench.loop.rungs import parse_rung
    from bench.run import check_run_folder, run_scenario, scenario_inputs
    name, rung, folder = _scenario_label(args.scenario), args.firmware or "?", None
    t0 = time.monotonic()
    report = _junit_target(args.junit, [args.scenario, *args.faults], [args.out])
    try:
        if args.firmware:
            parse_rung(args.firmware)
        scn = load_scenario(args.scenario, args.set, args.faults, args.seed)
        name, rung = scn.name, args.firmware or scn["loop"]["rung"]
        if args.junit:
            report = None    # until it is checked against every file the scenario reads
            _check_junit(args.junit, scenario_inputs(scn), [args.out])
            report = args.junit
        folder = check_run_folder(args.out, scenario_inputs(scn), replace=args.replace)
        verdict = _run_one(args, scn, rung)
    except (BenchError, OSError) as exc:   # every outcome writes a report: this one an <error>
        from bench.verdict.report import RunError
        error = RunError(name, rung, type(exc).__name__, str(exc), time.monotonic() - t0)
        # the run folder's junit.xml once this run has claimed the folder: its scenario.toml
        # written, no verdict (an earlier run's is deleted first with --replace)
        claimed = folder is not None and (folder / "scenario.toml").is_file() and \
            not (folder / "verdict.json").exists()
        for path in [report, folder / "junit.xml" if claimed else None]:
            _write_junit_quietly(path, [], [error])
        raise
    if args.junit:
        from bench.verdict import write_junit
        write_junit(args.junit, [verdict])
    return 0 if verdict.passed else 1


def _run_one(args, scn, rung):
    from bench.run import run_scenario
    dashboard = None
    if args.viewer or args.serve:
        from dashboards.viewer import announce      # the URL as soon as the viewer listens
        dashboard = {"spawn": args.viewer, "serve": args.serve, "web_port": args.web_port,
                     "on_viewer": announce}
    if args.web_port is not None and not args.serve:
        raise UserInputError("--web-port is for --serve")
    served = []

    def started(dash):
        if args.serve and dash.viewer is not None:
            served.append(dash)

    from bench.console import frame_progress, progress
    verdict = run_scenario(scn, rung, args.out, replace=args.replace,
                           realtime=True if args.realtime else None,
                           progress=frame_progress(progress(args, f"run {scn.name} @ {rung}")),
                           dashboard=dashboard, on_start=started, rrd=args.rrd)
    _print_summary(verdict, args.out)
    if served:
        print("serving the web viewer until Ctrl-C", flush=True)
        try:
            served[0].viewer.wait()
        except KeyboardInterrupt:
            served[0].stop_viewer()
    return verdict


def _scenario_label(text: str) -> str:
    """A scenario's name before it is loaded (a built-in name, or a file's stem)."""
    return Path(text).stem if text.endswith(".toml") else text


def _check_junit(junit: Path, inputs, folders) -> None:
    """The JUnit file is no input, and not inside a run folder (a run writes its own files
    there, and --replace deletes them)."""
    from bench.files import OutputPathError, check_output_file
    check_output_file(junit, flag="--junit", inputs=inputs)
    inside = [f for f in folders if junit.resolve().is_relative_to(Path(f).resolve())]
    if inside:
        raise OutputPathError(f"--junit {junit}: inside the run folder {inside[0]}; "
                              f"put it beside the run folders (e.g. {Path(inside[0]).parent / 'junit.xml'})")


def _junit_target(junit: Path | None, inputs, folders) -> Path | None:
    """`junit` when a report may be written there before the scenarios are read (none of the
    named inputs, not in a run folder), else None."""
    if junit is None:
        return None
    try:
        _check_junit(junit, [Path(p) for p in inputs], folders)
    except BenchError:
        return None
    return junit


def _write_junit_quietly(path, verdicts, errors) -> None:
    """The report of a run that ended in an error; the error itself is what the command
    reports, so a report that cannot be written says nothing more."""
    if path is None:
        return
    from bench.verdict import write_junit
    try:
        write_junit(path, verdicts, errors=errors)
    except OSError:
        pass


def _check_suite_outputs(args, scns) -> None:
    """Every scenario's run folder and the JUnit file, before the first run: a clash costs no
    suite."""
    from bench.run import check_run_folder, scenario_inputs
    inputs = [p for scn in scns for p in scenario_inputs(scn)]
    folders = [check_run_folder(args.out / scn.name, inputs, replace=args.replace) for scn in scns]
    if args.junit:
        _check_junit(args.junit, inputs, folders)


def cmd_run_suite(args) -> int:
    from bench.loop.rungs import parse_rung
    from bench.run import preflight, run_scenario
    from bench.console import frame_progress, progress
    from bench.verdict import write_junit
    from bench.verdict.report import RunError
    verdicts: list = []
    name, rung, t0 = (_scenario_label(args.scenarios[0]) if args.scenarios else "suite",
                      args.firmware or "?", time.monotonic())
    report = _junit_target(args.junit, [*args.scenarios, *args.faults],
                           [args.out / _scenario_label(s) for s in args.scenarios])
    try:
        if args.firmware:
            parse_rung(args.firmware)
        scns = []
        for s in args.scenarios:
            name = _scenario_label(s)
            scns.append(load_scenario(s, args.set, args.faults, args.seed))
        names = [s.name for s in scns]
        if len(set(names)) != len(names):
            raise UserInputError(f"run-suite: scenario names repeat ({', '.join(names)}); each gets its own folder")
        for scn in scns:   # every scenario checked before the first run: a typo costs no suite
            name, rung = scn.name, args.firmware or scn["loop"]["rung"]
            preflight(scn, rung)
        report = None      # until it is checked against every file the scenarios read
        _check_suite_outputs(args, scns)
        report = args.junit
        rungs = [args.firmware or scn["loop"]["rung"] for scn in scns]
        for i, scn in enumerate(scns):
            name, rung, t0 = scn.name, rungs[i], time.monotonic()
            print(f"[{i + 1}/{len(scns)}] {scn.name} @ {rungs[i]}", flush=True)
            show = progress(args, f"run-suite [{i + 1}/{len(scns)}] {scn.name} @ {rungs[i]}")
            verdicts.append(run_scenario(scn, rungs[i], args.out / scn.name, replace=args.replace,
                                         realtime=True if args.realtime else None,
                                         progress=frame_progress(show), rrd=args.rrd))
            v = verdicts[-1]
            print(f"      {'PASSED' if v.passed else 'FAILED'}: {v.full_reason()}", flush=True)
            name = None    # between scenarios: none is unfinished
    except KeyboardInterrupt:   # Ctrl-C or SIGTERM: CI still gets what finished
        if args.junit:
            cut = [RunError(name, rung, "Interrupted", "interrupted", time.monotonic() - t0,
                            "the suite was interrupted (Ctrl-C or SIGTERM) while this scenario "
                            "ran")] if name else []
            write_junit(args.junit, verdicts, errors=cut)
            print(f"{args.junit}: {len(verdicts)} finished" +
                  (f", {name} interrupted" if cut else ""), file=sys.stderr)
        raise
    except (BenchError, OSError) as exc:   # bad input or a set-up that failed: an <error> too
        _write_junit_quietly(report, verdicts, [RunError(name or "suite", rung,
                             type(exc).__name__, str(exc), time.monotonic() - t0)])
        raise
    if args.junit:
        write_junit(args.junit, verdicts)
    passed = sum(v.passed for v in verdicts)
    print(f"{passed} passed, {len(verdicts) - passed} failed")
    return 0 if passed == len(verdicts) else 1


def cmd_export(args) -> int:
    from bench.loop.schema import RUN_FILES
    from bench.files import csv_metadata_path
    from bench.record.export import check_outputs, write_group
    from bench.record.reader import open_run
    out = args.csv or args.parquet
    flag, suffix = ("--csv", ".csv") if args.csv else ("--parquet", ".parquet")
    if out.suffix.lower() != suffix:
        raise UserInputError(f"{flag} {out}: give a {suffix} file name")
    check_outputs(out, flag, [args.run_dir / n for n in RUN_FILES])
    run = open_run(args.run_dir, allow_partial=args.allow_partial)
    if run.partial:
        print(f"bench: warning: {run.partial}; exporting what there is", file=sys.stderr)
    if args.channel not in run.record.groups():
        raise UserInputError(f"--channel {args.channel}: not in {run.path} (it has "
                             f"{', '.join(run.record.groups())})")
    write_group(run.record, run.path, args.channel, out)
    print(f"{out}: channel {args.channel} of {args.run_dir}" + (" (partial)" if run.partial else "")
          + (f"; its columns' types and units in {csv_metadata_path(out)}" if args.csv else ""))
    return 0
