"""The `bench plant swing` job: the robot simulated from a pose, free or driven by a duty cycle,
written as swing.csv (t and every output, SI) and swing.png. The CLI only parses and prints."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from bench.errors import UserInputError
from bench.files import make_dir, write_csv
from bench.plant.errors import FmuStatusError, PlantError
from bench.plant.facade import Plant
from bench.plant.locate import default_fmu_path

# the pose options and the parameters they set (degrees and deg/s on the command line)
POSE = {"theta1": "theta1_0", "theta2": "theta2_0", "omega1": "omega1_0", "omega2": "omega2_0"}
MAX_STEPS = 50_000_000
CSV_NAME, PNG_NAME = "swing.csv", "swing.png"


@dataclass(frozen=True)
class SwingSpec:
    """What to simulate. Angles in degrees, rates in deg/s (as the user gives them)."""

    theta1: float = 30.0
    theta2: float = 0.0
    omega1: float = 0.0
    omega2: float = 0.0
    duration: float = 5.0
    step: float = 1e-3
    duty: float | None = None                     # constant duty (motor enabled)
    duty_step: tuple[float, float] | None = None  # (T, U): 0 until T, then U
    parameters: Mapping[str, object] = field(default_factory=dict)  # FMU names, SI
    fmi: int = 3
    fmu: Path | None = None                       # explicit FMU (else default_fmu_path)
    every: int = 10                               # CSV row every N steps

    @property
    def driven(self) -> bool:
        return self.duty is not None or self.duty_step is not None

    @property
    def n_steps(self) -> int:
        return int(round(self.duration / self.step))

    def check(self) -> None:
        """UserInputError naming the option for a spec that cannot run."""
        if self.duration < self.step:
            raise UserInputError(f"--duration {self.duration!r}: must be at least one step "
                                 f"({self.step} s)")
        if self.n_steps > MAX_STEPS:
            raise UserInputError(f"--duration/--step: more than {MAX_STEPS:.0e} steps; use a "
                                 "larger --step")
        for name, param in POSE.items():
            if param in self.parameters:
                raise UserInputError(f"--param {param} conflicts with --{name}: use the option")

    def plant_parameters(self) -> dict[str, object]:
        out = dict(self.parameters)
        out.update({param: math.radians(getattr(self, name)) for name, param in POSE.items()})
        return out

    def title(self) -> str:
        drive = ("free swing" if not self.driven else
                 f"duty {self.duty:g}" if self.duty is not None else
                 f"duty 0 → {self.duty_step[1]:g} at {self.duty_step[0]:g} s")
        return (f"plant swing from θ1 = {self.theta1:g}°, θ2 = {self.theta2:g}°: {drive} "
                f"(FMI {self.fmi})")


@dataclass
class SwingResult:
    spec: SwingSpec
    run: dict[str, np.ndarray]   # "t" and every output
    outputs: list[str]
    parameters: dict[str, object]  # effective
    wall: float                    # s

    @property
    def e_rest(self) -> float:
        """Potential energy hanging at rest (the zero of the plot's potential energy)."""
        p = self.parameters
        return -p["g"] * (p["m1"] * p["lc1"] + p["m2"] * (p["l1"] + p["lc2"]))


def _duty_inputs(spec: SwingSpec):
    if spec.duty is not None:
        return {"motor_duty": spec.duty}
    t_step, u = spec.duty_step
    return lambda t, _out: {"motor_duty": u if t >= t_step - 1e-12 else 0.0}


def run_swing(spec: SwingSpec, progress: Callable[[float], None] | None = None) -> SwingResult:
    """Simulate ``spec``; UserInputError if the plant refuses its parameters or fails."""
    spec.check()
    fmu = default_fmu_path(spec.fmi, spec.fmu)
    try:
        plant = Plant(fmu, step=spec.step, parameters=spec.plant_parameters())
    except FmuStatusError as exc:  # the FMU refused a value: its own words name the variable
        raise UserInputError(f"the plant FMU refused the parameters: {exc.reason}") from None
    except PlantError as exc:  # unknown name or a value of the wrong type
        raise UserInputError(f"plant parameters: {exc}") from None
    t0 = time.monotonic()
    with plant:
        inputs = None
        if spec.driven:
            plant.set_inputs({"motor_enable": True})
            inputs = _duty_inputs(spec)
        try:
            run = plant.simulate(spec.n_steps * spec.step, inputs=inputs, every=spec.every,
                                 progress=progress)
        except PlantError as exc:
            raise UserInputError(f"simulation failed at t = {plant.time:.6g} s: {exc}") from None
        result = SwingResult(spec, run, list(plant.output_names), plant.parameters, 0.0)
    result.wall = time.monotonic() - t0
    return result


def write_swing(result: SwingResult, out_dir: Path, plot: bool = True) -> tuple[Path, Path | None]:
    """swing.csv (t and every output) and, with ``plot``, swing.png into ``out_dir``."""
    make_dir(out_dir)
    columns = {"t": result.run["t"], **{n: result.run[n] for n in result.outputs}}
    csv_path = write_csv(Path(out_dir) / CSV_NAME, columns, float_format="%.10g")
    png_path = None
    if plot:
        png_path = Path(out_dir) / PNG_NAME
        plot_swing(result.run, png_path, title=result.spec.title(), e_rest=result.e_rest)
    return csv_path, png_path


def summary_lines(result: SwingResult, csv_path: Path, png_path: Path | None) -> list[str]:
    run, wall, n_steps = result.run, result.wall, result.spec.n_steps
    e = run["E_kin"] + run["E_pot"]
    flags = [n for n in ("caught", "detached", "collided") if n in run and np.any(run[n] > 0.5)]
    return [
        f"simulated {run['t'][-1] - run['t'][0]:.3f} s in {wall:.2f} s wall "
        f"({n_steps / max(wall, 1e-9):,.0f} steps/s)",
        f"final   theta1 {math.degrees(run['theta1'][-1]):8.3f} deg   "
        f"theta2 {math.degrees(run['theta2'][-1]):8.3f} deg",
        f"peak    |theta1| {math.degrees(np.max(np.abs(run['theta1']))):.3f} deg   "
        f"|motor_current| {np.max(np.abs(run['motor_current'])):.3f} A   "
        f"F_orthogonal {np.max(run['F_orthogonal']):.2f} N",
        f"energy  E_kin+E_pot {e[0]:.4f} -> {e[-1]:.4f} J   E_elec {run['E_elec'][-1]:.4f} J",
        "events  " + (", ".join(f"{n} at t = {run['t'][np.argmax(run[n] > 0.5)]:.3f} s"
                                for n in flags) or "none"),
        f"wrote   {csv_path}" + (f" and {png_path}" if png_path else ""),
    ]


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
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=100)  # written whole, then renamed: never half a PNG
    plt.close(fig)
    tmp.replace(path)
