"""`bench trajectory MANOEUVRE --out DIR`: the optimal swing, its files, its open-loop check."""

from __future__ import annotations

import argparse
import shlex
import time
from pathlib import Path

from bench.errors import RunFailure, UserInputError
from bench.values import number_arg, parse_assignments, parse_number

HELP = """Solve the minimum-integral-of-torque-squared swing (eq 3.2) for the plant's parameters
by direct collocation (casadi + IPOPT), with the motor's torque-speed line, the measured current
limits (I_peak for t_peak, I_cont), the gripper's hold force, the damper as a clearance constraint
and the line 0.05 m above the pivot. Writes trajectory.csv (t, theta1, theta2, omega1, omega2,
tau; SI), trajectory.json and trajectory.png to --out, then feeds the torque open-loop into the
plant FMU and checks that the free gripper reaches the catch point (phase-1 manoeuvres)."""


# The open-loop check gates single swings (the damper's 1.3 s); a pumped swing-up is reported only.
GATED_SWING_S = 2.0


def register(subparsers) -> None:
    from bench.console import add_verbosity
    from bench.files import output_arg
    from bench.trajectory.names import SCENARIOS

    p = subparsers.add_parser("trajectory", help="optimal swing trajectories (direct collocation)",
                              description=HELP,
                              formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("manoeuvre", choices=SCENARIOS, help="which swing")
    p.add_argument("--out", type=output_arg("--out"), required=True, metavar="DIR", help="output folder")
    p.add_argument("--params", type=Path, metavar="FILE",
                   help="plant parameter file (.toml/.json, e.g. an identified params.toml)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="override one plant parameter (SI; repeatable; wins over --params)")
    p.add_argument("--time", type=number_arg("--time", low=0.05, high=20.0), metavar="S",
                   help="set the swing time (rounded to the 10 ms tick); default: free")
    p.add_argument("--catch-distance", type=number_arg("--catch-distance", low=0.05, high=10.0),
                   metavar="M", help="set d, the catch point's distance along the line from the "
                                     "pivot (start at -d); default: free")
    p.add_argument("--overshoot-speed", type=number_arg("--overshoot-speed", low=0.0, high=2.0),
                   default=0.1, metavar="M_S",
                   help="designed speed of the free jaw across the line at the catch")
    p.add_argument("--slope", type=number_arg("--slope", low=-80.0, high=80.0), metavar="DEG",
                   help="line slope (default: the plant's line_slope; jumper: 45)")
    p.add_argument("--c-dir", type=output_arg("--c-dir"), metavar="DIR",
                   help="damper only: also write the firmware's traj_damper.c / traj_tables.h")
    p.add_argument("--no-check", action="store_true", help="skip the open-loop plant check")
    p.add_argument("--no-plot", action="store_true", help="write CSV and JSON only")
    add_verbosity(p)
    p.set_defaults(func=cmd_trajectory)


def command_line(args) -> str:
    """The canonical command that reproduces this run (written into the outputs)."""
    parts = ["bench", "trajectory", args.manoeuvre, "--out", str(args.out)]
    for flag, value in (("--params", args.params), ("--time", args.time),
                        ("--catch-distance", args.catch_distance), ("--slope", args.slope),
                        ("--c-dir", args.c_dir)):
        if value is not None:
            parts += [flag, str(value)]
    parts += [f"--param={item}" for item in args.param]
    if args.overshoot_speed != 0.1:
        parts += ["--overshoot-speed", str(args.overshoot_speed)]
    return " ".join(shlex.quote(p) for p in parts)


def _overrides(args) -> dict[str, float]:
    from bench.plant import FmuNotFoundError
    from bench.plant_params import ParameterFileError, known_parameters, load

    out: dict[str, float] = {}
    try:
        if args.params:
            out.update(load(args.params))
        names = known_parameters()
    except (ParameterFileError, FmuNotFoundError) as exc:
        raise UserInputError(str(exc)) from None
    for name, value in parse_assignments(args.param, "--param",
                                         convert=lambda v, w: parse_number(v, w)).items():
        if name not in names:
            raise UserInputError(f"--param {name}: not a plant parameter (see `bench plant info`)")
        out[name] = value
    return out


def cmd_trajectory(args) -> int:
    from bench.console import progress
    from bench.files import check_output_dir, make_dir
    from bench.trajectory import export_c, openloop, scenarios, solve
    from bench.trajectory.report import Trajectory

    check_output_dir(args.out, inputs=[args.params])
    if args.c_dir is not None:
        if args.manoeuvre != "damper":
            raise UserInputError("--c-dir: the firmware compiles in the damper table only")
        check_output_dir(args.c_dir, flag="--c-dir", inputs=[args.params, args.out])
    p = scenarios.parameters(_overrides(args))
    command = command_line(args)
    t0 = time.perf_counter()
    pb = scenarios.build(args.manoeuvre if args.manoeuvre != "damper-phase2" else "damper", p,
                         time=None if args.manoeuvre == "damper-phase2" else args.time,
                         catch_distance=args.catch_distance,
                         overshoot_speed=args.overshoot_speed, slope_deg=args.slope)
    show = progress(args, f"trajectory {args.manoeuvre}")
    sol = solve.solve(pb, progress=show)
    offset = (0.0, 0.0)
    if args.manoeuvre == "damper-phase2":
        offset = pb.on_line(sol.d)
        pb = scenarios.phase2(pb, p, (float(sol.x[0, -1]), float(sol.x[1, -1])), sol.d,
                              time=args.time)
        sol = solve.solve(pb, progress=show)
    elapsed = time.perf_counter() - t0
    eff = scenarios.effective_parameters(pb, p)
    traj = Trajectory.from_solution(pb, sol, eff, command=command, solve_time=elapsed,
                                    offset=offset)
    check = None
    if not args.no_check and pb.chain.rooted_at == "A":
        cp = traj.summary["catch_point"]
        check = openloop.run(traj.columns, eff, (cp["x"], cp["y"]), pb.overshoot_speed)
        traj.summary["open_loop"] = check.summary()
    make_dir(args.out)
    traj.write(args.out, plot=not args.no_plot)
    if args.c_dir is not None:
        make_dir(args.c_dir, flag="--c-dir")
        export_c.write(args.c_dir, args.out, command)
    s = traj.summary
    print(f"{args.manoeuvre}: swing {s['swing_time_s']:.2f} s, catch at d = "
          f"{s['catch_distance_m']:.3f} m, cost {s['cost_N2m2s']:.2f} N²m²s, energy "
          f"{s['energy_J']:.1f} J, peak torque {s['peak_torque_Nm']:.2f} N m, peak orthogonal "
          f"force {s['peak_orthogonal_force_N']:.0f} N, solved in {elapsed:.1f} s")
    if check is not None:
        print(f"open loop in the plant FMU: jaw {check.miss * 1e3:.1f} mm from the catch point "
              f"(tolerance {check.tolerance * 1e3:.1f} mm), caught={check.caught}, "
              f"collided={check.collided}")
        if not check.ok and s["swing_time_s"] > GATED_SWING_S:
            print(f"  (not a gate: an open-loop swing of {s['swing_time_s']:.1f} s, pumped over "
                  f"several cycles, diverges from any small model difference; the firmware "
                  f"tracks it closed-loop)")
        elif not check.ok:
            raise RunFailure(f"open-loop check failed: the free jaw ends {check.miss * 1e3:.1f} mm "
                             f"from the catch point (tolerance {check.tolerance * 1e3:.1f} mm)"
                             + (", and the robot hit the line or damper" if check.collided
                                else ""))
    print(f"wrote {args.out}/trajectory.csv, trajectory.json"
          + ("" if args.no_plot else ", trajectory.png"))
    return 0
