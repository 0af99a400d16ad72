"""`bench plant ...`: parse the arguments, run the library's job (bench.plant.swing), print."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from bench.console import add_verbosity
from bench.errors import UserInputError
from bench.values import int_arg, number_arg, parse_assignments, parse_number


def _duty_step(text: str) -> tuple[float, float]:
    """argparse type of --duty-step T:U."""
    t, sep, u = text.partition(":")
    try:
        if not sep:
            raise ValueError
        t_step, duty = parse_number(t, "T"), parse_number(u, "U")
    except (ValueError, UserInputError):
        raise argparse.ArgumentTypeError(f"{text!r}: expected T:U, e.g. --duty-step 0.5:0.3") \
            from None
    if t_step < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: T must be a time >= 0 s")
    if not -1.0 <= duty <= 1.0:
        raise argparse.ArgumentTypeError(f"{text!r}: duty {duty:g} is outside [-1, 1]")
    return t_step, duty


def register(subparsers) -> None:
    from bench.files import output_arg
    plant = subparsers.add_parser(
        "plant", help="simulate the robot plant FMU on its own",
        description="Run the robot plant FMU (plant_fmu/dist, or $BENCH_PLANT_FMU_DIR, or "
                    "--fmu) without firmware.")
    sub = plant.add_subparsers(dest="plant_command", metavar="ACTION")
    sub.required = True

    swing = sub.add_parser(
        "swing", help="simulate a free or motor-driven swing, write CSV and PNG",
        description="Simulate the robot from a pose, free (motor disabled) or driven by a "
                    "duty cycle, and write swing.csv (t and every output, SI units) and "
                    "swing.png to --out.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    angle = lambda flag: number_arg(flag, low=-1e4, high=1e4)  # noqa: E731
    swing.add_argument("--theta1", type=angle("--theta1"), default=30.0, metavar="DEG",
                       help="initial angle of link 1 from the downward vertical")
    swing.add_argument("--theta2", type=angle("--theta2"), default=0.0, metavar="DEG",
                       help="initial elbow angle (link 2 relative to link 1)")
    swing.add_argument("--omega1", type=angle("--omega1"), default=0.0, metavar="DEG_S",
                       help="initial rate of theta1, deg/s")
    swing.add_argument("--omega2", type=angle("--omega2"), default=0.0, metavar="DEG_S",
                       help="initial rate of theta2, deg/s")
    swing.add_argument("--duration", type=number_arg("--duration", low=0, low_open=True),
                       default=5.0, metavar="S", help="simulated time")
    swing.add_argument("--step", type=number_arg("--step", low=0, high=1.0, low_open=True),
                       default=1e-3, metavar="S", help="communication step")
    drive = swing.add_mutually_exclusive_group()
    drive.add_argument("--duty", type=number_arg("--duty", low=-1.0, high=1.0), metavar="U",
                       help="constant duty cycle in [-1, 1] (enables the motor); "
                            "without --duty/--duty-step the motor is disabled (free swing)")
    drive.add_argument("--duty-step", type=_duty_step, metavar="T:U",
                       help="duty 0 until T seconds, then U (enables the motor)")
    swing.add_argument("--params", type=Path, metavar="FILE",
                       help="load FMU parameters from a parameter file (.toml/.json, e.g. the "
                            "params.toml a `bench sysid` estimate writes); --param wins over it")
    swing.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                       help="override an FMU parameter (SI units; repeatable; see `bench plant "
                            "info`)")
    _fmu_options(swing)
    swing.add_argument("--every", type=int_arg("--every", low=1), default=10, metavar="N",
                       help="write every N-th communication step to the CSV")
    swing.add_argument("--out", type=output_arg("--out"), default=Path("runs/swing"), metavar="DIR",
                       help="output folder")
    swing.add_argument("--no-plot", action="store_true", help="write the CSV only")
    add_verbosity(swing)
    swing.set_defaults(func=cmd_swing)

    info = sub.add_parser(
        "info", help="list the plant FMU's variables with units and defaults",
        description="List the plant FMU's parameters, inputs and outputs.")
    _fmu_options(info)
    info.add_argument("--causality", choices=("parameter", "input", "output"),
                      help="list only this kind of variable")
    add_verbosity(info)
    info.set_defaults(func=cmd_info)


def _fmu_options(parser) -> None:
    parser.add_argument("--fmi", type=int, choices=(2, 3), default=3, help="FMU version to use")
    parser.add_argument("--fmu", type=Path, metavar="PATH",
                        help="the plant FMU (.fmu or extracted folder) to use instead of the "
                             "built one ($BENCH_PLANT_FMU_DIR or plant_fmu/dist)")


def _progress(duration: float):
    t0 = time.monotonic()
    last = [0.0]

    def show(fraction: float) -> None:
        now = time.monotonic()
        if now - last[0] > 1.0 and now - t0 > 1.0:
            last[0] = now
            print(f"bench plant swing: {100 * fraction:5.1f} % of {duration:g} s simulated",
                  file=sys.stderr, flush=True)
    return show


def cmd_swing(args) -> int:
    from bench import plant_params
    from bench.files import check_output_dir
    from bench.plant.swing import SwingSpec, run_swing, summary_lines, write_swing

    check_output_dir(args.out, flag="--out", inputs=[args.params, args.fmu])
    params = plant_params.load(args.params) if args.params else {}
    # values stay text: the plant converts each per its type (and names the variable)
    params.update(parse_assignments(args.param, "--param", convert=lambda text, _where: text,
                                    example="NAME=VALUE, e.g. --param Fc1=0.2"))
    spec = SwingSpec(theta1=args.theta1, theta2=args.theta2, omega1=args.omega1,
                     omega2=args.omega2, duration=args.duration, step=args.step, duty=args.duty,
                     duty_step=args.duty_step, parameters=params, fmi=args.fmi, fmu=args.fmu,
                     every=args.every)
    result = run_swing(spec, progress=_progress(args.duration))
    csv_path, png_path = write_swing(result, args.out, plot=not args.no_plot)
    print("\n".join(summary_lines(result, csv_path, png_path)))
    return 0


def cmd_info(args) -> int:
    from bench.plant import PlantError, default_fmu_path, read_variables

    fmu = default_fmu_path(args.fmi, args.fmu)
    try:
        variables = read_variables(fmu)
    except PlantError:
        raise
    except Exception as exc:  # a broken FMU file is the user's build, not a bug here
        raise UserInputError(f"cannot read {fmu}: {exc}") from None
    print(f"{fmu}  (FMI {args.fmi})")
    for causality in ("parameter", "input", "output"):
        if args.causality and causality != args.causality:
            continue
        rows = [v for v in variables.values() if v.causality == causality]
        print(f"\n{causality}s ({len(rows)}):")
        print(f"  {'name':<16} {'type':<8} {'unit':<10} {'default':>10}  description")
        for v in rows:
            default = "" if v.start is None else v.start
            print(f"  {v.name:<16} {v.type:<8} {v.unit or '':<10} {default:>10}  "
                  f"{v.description or ''}")
    return 0
