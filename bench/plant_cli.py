"""`bench plant ...`: simulate the plant FMU on its own (swing) and list its variables (info)."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from bench.errors import UserError


def register(subparsers) -> None:
    plant = subparsers.add_parser(
        "plant", help="simulate the robot plant FMU on its own",
        description="Run the robot plant FMU (plant_fmu/dist) without firmware.")
    sub = plant.add_subparsers(dest="plant_command", metavar="ACTION")
    sub.required = True

    swing = sub.add_parser(
        "swing", help="simulate a free or motor-driven swing, write CSV and PNG",
        description="Simulate the robot from a pose, free (motor disabled) or driven by a "
                    "duty cycle, and write swing.csv (t and every output, SI units) and "
                    "swing.png to --out.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    swing.add_argument("--theta1", type=float, default=30.0, metavar="DEG",
                       help="initial angle of link 1 from the downward vertical")
    swing.add_argument("--theta2", type=float, default=0.0, metavar="DEG",
                       help="initial elbow angle (link 2 relative to link 1)")
    swing.add_argument("--omega1", type=float, default=0.0, metavar="DEG_S",
                       help="initial rate of theta1, deg/s")
    swing.add_argument("--omega2", type=float, default=0.0, metavar="DEG_S",
                       help="initial rate of theta2, deg/s")
    swing.add_argument("--duration", type=float, default=5.0, metavar="S", help="simulated time")
    swing.add_argument("--step", type=float, default=1e-3, metavar="S",
                       help="communication step")
    drive = swing.add_mutually_exclusive_group()
    drive.add_argument("--duty", type=float, metavar="U",
                       help="constant duty cycle in [-1, 1] (enables the motor); "
                            "without --duty/--duty-step the motor is disabled (free swing)")
    drive.add_argument("--duty-step", metavar="T:U",
                       help="duty 0 until T seconds, then U (enables the motor)")
    swing.add_argument("--params", type=Path, metavar="FILE",
                       help="load FMU parameters from a parameter file (.toml/.json, e.g. the "
                            "params.toml a `bench sysid` estimate writes); --param wins over it")
    swing.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                       help="override an FMU parameter (SI units; repeatable; see `bench plant "
                            "info`)")
    swing.add_argument("--fmi", type=int, choices=(2, 3), default=3, help="FMU version to use")
    swing.add_argument("--every", type=int, default=10, metavar="N",
                       help="write every N-th communication step to the CSV")
    swing.add_argument("--out", type=Path, default=Path("runs/swing"), metavar="DIR",
                       help="output folder")
    swing.add_argument("--no-plot", action="store_true", help="write the CSV only")
    swing.set_defaults(func=cmd_swing)

    info = sub.add_parser(
        "info", help="list the plant FMU's variables with units and defaults",
        description="List the plant FMU's parameters, inputs and outputs.")
    info.add_argument("--fmi", type=int, choices=(2, 3), default=3, help="FMU version to read")
    info.add_argument("--causality", choices=("parameter", "input", "output"),
                      help="list only this kind of variable")
    info.set_defaults(func=cmd_info)


# --- helpers ----------------------------------------------------------------------------------

def _fmu_path(fmi: int) -> Path:
    from bench.plant import FmuNotFoundError, default_fmu_path

    try:
        return default_fmu_path(fmi)
    except FmuNotFoundError as exc:
        raise UserError(str(exc)) from None


def parse_params(items: list[str]) -> dict[str, str]:
    """NAME=VALUE strings -> dict; values stay strings (the plant converts per type)."""
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        name, value = name.strip(), value.strip()
        if not sep or not name or not value:
            raise UserError(f"--param {item!r}: expected NAME=VALUE, e.g. --param Fc1=0.2")
        if name in out:
            raise UserError(f"--param {name} given twice")
        out[name] = value
    return out


def parse_duty_step(text: str) -> tuple[float, float]:
    t, sep, u = text.partition(":")
    try:
        if not sep:
            raise ValueError
        t_step, duty = float(t), float(u)
    except ValueError:
        raise UserError(f"--duty-step {text!r}: expected T:U, e.g. --duty-step 0.5:0.3") from None
    if not (math.isfinite(t_step) and t_step >= 0):
        raise UserError(f"--duty-step {text!r}: T must be a time >= 0 s")
    _check_duty(duty, "--duty-step")
    return t_step, duty


def _check_duty(u: float, flag: str) -> None:
    if not (math.isfinite(u) and -1.0 <= u <= 1.0):
        raise UserError(f"{flag}: duty {u!r} is outside [-1, 1]")


def _check_args(args) -> None:
    for flag in ("theta1", "theta2", "omega1", "omega2"):
        if not math.isfinite(getattr(args, flag)):
            raise UserError(f"--{flag} must be a finite number")
    if not (math.isfinite(args.step) and 0 < args.step <= 1.0):
        raise UserError(f"--step {args.step!r}: must be in (0, 1] s")
    if not (math.isfinite(args.duration) and args.duration >= args.step):
        raise UserError(f"--duration {args.duration!r}: must be at least one step ({args.step} s)")
    if args.duration / args.step > 5e7:
        raise UserError("--duration/--step: more than 5e7 steps; use a larger --step")
    if args.every < 1:
        raise UserError(f"--every {args.every}: must be >= 1")
    if args.duty is not None:
        _check_duty(args.duty, "--duty")


# --- swing ------------------------------------------------------------------------------------

def _load_params_file(path: Path) -> dict[str, float]:
    from bench.plant import FmuNotFoundError
    from bench.plant_params import ParameterFileError, load
    try:
        return load(path)
    except (ParameterFileError, FmuNotFoundError) as exc:  # the names come from the built FMU
        raise UserError(str(exc)) from None


def cmd_swing(args) -> int:
    from bench.plant import FmuStatusError, Plant, PlantError

    _check_args(args)
    params = _load_params_file(args.params) if args.params else {}
    params.update(parse_params(args.param))
    pose = {"theta1_0": math.radians(args.theta1), "theta2_0": math.radians(args.theta2),
            "omega1_0": math.radians(args.omega1), "omega2_0": math.radians(args.omega2)}
    for name in pose:
        if name in params:
            raise UserError(f"--param {name} conflicts with --{name[:-2]}: use the option")
    params.update(pose)
    duty_step = parse_duty_step(args.duty_step) if args.duty_step else None
    driven = args.duty is not None or duty_step is not None

    fmu = _fmu_path(args.fmi)
    try:
        plant = Plant(fmu, step=args.step, parameters=params)
    except FmuStatusError as exc:  # the FMU refused a value: its own words name the variable
        raise UserError(f"the plant FMU refused the parameters: {exc.reason}") from None
    except PlantError as exc:  # unknown name or a value of the wrong type
        raise UserError(f"plant parameters: {exc}") from None
    n_steps = int(round(args.duration / args.step))
    t0 = time.monotonic()
    last = [0.0]

    def progress(fraction):
        now = time.monotonic()
        if now - last[0] > 1.0 and now - t0 > 1.0:
            last[0] = now
            print(f"bench plant swing: {100 * fraction:5.1f} % of {args.duration:g} s simulated",
                  file=sys.stderr, flush=True)

    with plant:
        inputs = None
        if driven:
            plant.set_inputs({"motor_enable": True})
            if args.duty is not None:
                inputs = {"motor_duty": args.duty}
            else:
                t_step, u = duty_step
                inputs = lambda t, _out, ts=t_step, u=u: {"motor_duty": u if t >= ts - 1e-12 else 0.0}
        try:
            run = plant.simulate(n_steps * args.step, inputs=inputs, every=args.every,
                                 progress=progress)
        except PlantError as exc:
            raise UserError(f"simulation failed at t = {plant.time:.6g} s: {exc}") from None
        names = list(plant.output_names)
        prm = plant.parameters
        e_rest = -prm["g"] * (prm["m1"] * prm["lc1"] + prm["m2"] * (prm["l1"] + prm["lc2"]))
    wall = time.monotonic() - t0

    out_dir = args.out
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {out_dir}: cannot create the folder ({exc.strerror})") from None
    csv_path = out_dir / "swing.csv"
    table = np.column_stack([run["t"]] + [run[n] for n in names])
    np.savetxt(csv_path, table, delimiter=",", header=",".join(["t"] + names), comments="",
               fmt="%.10g")
    png_path = None
    if not args.no_plot:
        png_path = out_dir / "swing.png"
        plot_swing(run, png_path, title=_title(args, duty_step), e_rest=e_rest)
    _summary(run, csv_path, png_path, wall, n_steps)
    return 0


def _title(args, duty_step) -> str:
    drive = ("free swing" if args.duty is None and duty_step is None else
             f"duty {args.duty:g}" if args.duty is not None else
             f"duty 0 → {duty_step[1]:g} at {duty_step[0]:g} s")
    return (f"plant swing from θ1 = {args.theta1:g}°, θ2 = {args.theta2:g}°: {drive} "
            f"(FMI {args.fmi})")


def _summary(run, csv_path, png_path, wall, n_steps) -> None:
    e = run["E_kin"] + run["E_pot"]
    print(f"simulated {run['t'][-1] - run['t'][0]:.3f} s in {wall:.2f} s wall "
          f"({n_steps / max(wall, 1e-9):,.0f} steps/s)")
    print(f"final   theta1 {math.degrees(run['theta1'][-1]):8.3f} deg   "
          f"theta2 {math.degrees(run['theta2'][-1]):8.3f} deg")
    print(f"peak    |theta1| {math.degrees(np.max(np.abs(run['theta1']))):.3f} deg   "
          f"|motor_current| {np.max(np.abs(run['motor_current'])):.3f} A   "
          f"F_orthogonal {np.max(run['F_orthogonal']):.2f} N")
    print(f"energy  E_kin+E_pot {e[0]:.4f} -> {e[-1]:.4f} J   E_elec {run['E_elec'][-1]:.4f} J")
    flags = [n for n in ("caught", "detached", "collided") if n in run and np.any(run[n] > 0.5)]
    print("events  " + (", ".join(f"{n} at t = {run['t'][np.argmax(run[n] > 0.5)]:.3f} s"
                                  for n in flags) or "none"))
    print(f"wrote   {csv_path}" + (f" and {png_path}" if png_path else ""))


def plot_swing(run: dict, path: Path, title: str = "", e_rest: float = 0.0) -> None:
    """Angles, rates, motor, line force, energies (potential minus ``e_rest``, hanging at rest)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = run["t"]
    fig, axes = plt.subplots(5, 1, figsize=(10, 13), sharex=True)
    ax = axes[0]
    ax.plot(t, np.degrees(run["theta1"]), label="θ1")
    ax.plot(t, np.degrees(run["theta2"]), label="θ2")
    ax.set_ylabel("angle [deg]")
    ax = axes[1]
    ax.plot(t, run["omega1"], label="ω1")
    ax.plot(t, run["omega2"], label="ω2")
    ax.set_ylabel("rate [rad/s]")
    ax = axes[2]
    ax.plot(t, run["motor_current"], color="tab:red", label="motor current [A]")
    ax.set_ylabel("current [A]")
    twin = ax.twinx()
    twin.plot(t, run["motor_torque"], color="tab:purple", label="joint torque [N m]")
    twin.set_ylabel("torque [N m]")
    lines = ax.get_lines() + twin.get_lines()
    ax.legend(lines, [ln.get_label() for ln in lines], loc="upper right", fontsize="small")
    ax = axes[3]
    ax.plot(t, run["F_parallel"], label="parallel")
    ax.plot(t, run["F_orthogonal"], label="orthogonal")
    ax.set_ylabel("line force [N]")
    ax = axes[4]
    ax.plot(t, run["E_kin"], label="kinetic")
    ax.plot(t, run["E_pot"] - e_rest, label="potential (above rest)")
    ax.plot(t, run["E_kin"] + run["E_pot"] - e_rest, label="mechanical", color="k", lw=1)
    ax.plot(t, run["E_elec"], label="electrical (drawn)")
    ax.set_ylabel("energy [J]")
    ax.set_xlabel("t [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if ax is not axes[2]:
            ax.legend(loc="upper right", fontsize="small")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


# --- info -------------------------------------------------------------------------------------

def cmd_info(args) -> int:
    from bench.plant import read_variables

    fmu = _fmu_path(args.fmi)
    try:
        variables = read_variables(fmu)
    except Exception as exc:  # a broken FMU file is the user's build, not a bug here
        raise UserError(f"cannot read {fmu}: {exc}") from None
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
