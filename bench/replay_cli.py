"""`bench replay DIR --firmware RUNG`: a recorded run's sensor frames fed to a firmware open-loop,
its answers compared with the recording frame by frame (docs/replay.md)."""

from __future__ import annotations

import sys
from pathlib import Path

from bench.console import add_verbosity


def register(sub) -> None:
    from bench.files import output_arg
    p = sub.add_parser(
        "replay", help="feed a run's recorded sensor frames to a firmware and compare its answers",
        description="Replay the SENSORS frames of a run folder (its run.mcap; a partial one "
                    "with --allow-partial) to the firmware at RUNG, open-loop and in lockstep, and compare "
                    "its ACTUATORS frames with the recorded ones, frame by frame. Exit 0 when "
                    "they match, 1 when they differ (the first difference is named) or the run's "
                    "record is partial, 2 for bad input. A firmware regression check for CI.")
    p.add_argument("run_dir", type=Path, metavar="DIR", help="a run folder written by bench run")
    p.add_argument("--firmware", required=True, metavar="RUNG",
                   help="sil | process | zenoh | qemu | exec:CMD | serial:PORT | can:INTERFACE[:CHANNEL]")
    p.add_argument("--set", action="append", default=[], metavar="firmware.KEY=VALUE",
                   help="change one of the recorded firmware settings (repeatable), e.g. "
                        "--set firmware.gains.kp=30")
    p.add_argument("--telemetry", action="store_true",
                   help="compare the TELEMETRY frames too (estimates, references, state)")
    p.add_argument("--json-out", type=output_arg("--json-out"), metavar="FILE",
                   help="write the comparison as JSON")
    p.add_argument("--json", action="store_true",
                   help="print the comparison as JSON on stdout instead of text")
    p.add_argument("--allow-partial", action="store_true",
                   help="replay a partial archive (cut short, or of a run that did not end) when "
                        "the run has nothing whole; without it that is an error (exit 1)")
    add_verbosity(p)
    p.set_defaults(func=cmd_replay)


def cmd_replay(args) -> int:
    from bench.files import check_output_file, dumps_json, write_json
    from bench.loop.rungs import parse_rung
    from bench.replay import replay

    parse_rung(args.firmware)
    if args.json_out:
        from bench.run import RUN_FILES   # every file of the run folder is an input
        check_output_file(args.json_out, flag="--json-out",
                          inputs=[args.run_dir / n for n in RUN_FILES])
    kinds = ("actuators", "telemetry") if args.telemetry else ("actuators",)
    result = replay(args.run_dir, args.firmware, args.set, kinds=kinds,
                    allow_partial=args.allow_partial)
    if args.json_out:
        write_json(args.json_out, result.to_json())
    if args.json:
        sys.stdout.write(dumps_json(result.to_json()))
    else:
        print(result.summary())
    return 0 if result.matches else 1
