"""A solved swing as the files users and the firmware read: CSV, JSON, plot.

Columns (SI, physical links as the plant outputs them, whatever gripper is the root):
t, theta1, theta2, omega1, omega2, tau. For damper-phase2 (hanging from B) the root-frame solution
is mapped back with the FMU's hand-over rule (θ1 = θ1' + θ2' − π, θ2 = −θ2', τ = −τ').
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from bench.files import write_csv, write_json
from bench.trajectory.collocation import Solution
from bench.trajectory.model import USED_PARAMETERS
from bench.trajectory.problem import Problem

COLUMNS = ("t", "theta1", "theta2", "omega1", "omega2", "tau")

CONVENTIONS = (
    "theta1: link 1 from the downward vertical at gripper A's joint (counter-clockwise +); "
    "theta2: link 2 relative to link 1; tau: elbow torque on link 2 (plant's motor_torque). "
    "Positions: the pivot frame of the plant FMU, origin at gripper A's joint at the start, "
    "x along the level line, y up; the line is the axis through (0, line_y) with slope "
    "line_slope; the free jaw is gripper B's (end of link 2) in phase 1, gripper A's "
    "(line_y across the line from A's joint) in phase 2. Start: hanging at rest from the pivot "
    "gripper, the free jaw on the line at along = -d behind the damper (swing-up: hanging "
    "straight down); catch: the free jaw on the line at along = +d past the damper (the mirror "
    "pose), crossing the line upwards at overshoot_speed.")

# the dissertation's figures this bench reports beside its own (ROBOT.md §1, §6, §9)
THESIS = {
    "damper": {"swing_time_s": 1.4, "peak_orthogonal_force_N": 130.0},
    "damper-phase2": {"swing_time_s": 1.4},
    "swing-up": {"peak_orthogonal_force_N": 265.0},
    "jumper": {"peak_orthogonal_force_N": 275.0, "energy_two_link_fixed_payload_J": 51.7},
}


@dataclass
class Trajectory:
    name: str
    columns: dict[str, np.ndarray]
    summary: dict
    root_columns: dict[str, np.ndarray] = field(repr=False, default_factory=dict)

    @classmethod
    def from_solution(cls, pb: Problem, sol: Solution, params: dict, *,
                      command: str = "", solve_time: float | None = None,
                      offset: tuple[float, float] = (0.0, 0.0)) -> "Trajectory":
        """`offset`: the root frame's origin in the plant's pivot frame (B's jaw in phase 2)."""
        x, tau, t = sol.x, sol.tau, sol.t
        root = dict(zip(COLUMNS, (t, x[0], x[1], x[2], x[3], tau)))
        derived = _derived(pb, x, tau)
        if pb.chain.rooted_at == "B":
            th1 = np.unwrap(x[0] + x[1] - math.pi)
            th1 -= 2 * math.pi * round(th1[0] / (2 * math.pi))   # start in (−π, π]
            cols = {"t": t, "theta1": th1, "theta2": -x[1],
                    "omega1": x[2] + x[3], "omega2": -x[3], "tau": -tau}
        else:
            cols = dict(root)
        ox, oy = offset
        cx, cy = pb.on_line(sol.d)
        sx, sy = pb.on_line(-sol.d) if pb.start_pose is None else (float("nan"),) * 2
        energy = float(np.trapezoid(derived["power"], t))
        summary = {
            "manoeuvre": pb.name,
            "command": command,
            "conventions": CONVENTIONS,
            "root_gripper": pb.chain.rooted_at,
            "root_point": {"x": ox, "y": oy},
            "parameters": {k: params[k] for k in USED_PARAMETERS},
            "problem": {
                "line_slope_rad": pb.slope, "obstacle": None if pb.obstacle is None else {
                    "along_from_m": pb.obstacle.a0 + ox, "along_to_m": pb.obstacle.a1 + ox,
                    "height_m": pb.obstacle.height},
                "overshoot_speed_m_s": pb.overshoot_speed,
                "obstacle_margin_m": pb.limits.obstacle_margin,
                "line_margin_m": pb.limits.line_margin,
                "swing_time_free": pb.time is None,
                "catch_distance_free": pb.catch_distance is None and pb.name != "damper-phase2",
                "limits": {"motor_voltage": pb.limits.motor_voltage,
                           "peak_current": pb.limits.peak_current, "i2t": pb.limits.i2t,
                           "hold_force": pb.limits.hold_force},
            },
            "start_pose": {"theta1": float(cols["theta1"][0]), "theta2": float(cols["theta2"][0]),
                           "jaw_x": sx + ox, "jaw_y": sy + oy},
            "catch_pose": {"theta1": float(cols["theta1"][-1]),
                           "theta2": float(cols["theta2"][-1]),
                           "omega1": float(cols["omega1"][-1]),
                           "omega2": float(cols["omega2"][-1])},
            "catch_point": {"x": cx + ox, "y": cy + oy, "along": sol.d + ox},
            "catch_distance_m": sol.d,
            "swing_time_s": sol.T,
            "cost_N2m2s": sol.cost,
            "energy_J": energy,
            "mechanical_work_J": float(np.trapezoid(np.abs(tau * x[3]), t)),
            "peak_torque_Nm": float(np.abs(tau).max()),
            "peak_current_A": float(np.abs(derived["current"]).max()),
            "peak_duty": float(np.abs(derived["duty"]).max()),
            "i2t_budget_used": float(np.trapezoid(np.maximum(
                derived["current"] ** 2 - pb.motor.I_cont ** 2, 0), t) / pb.motor.i2t_budget),
            "peak_orthogonal_force_N": float(np.abs(derived["f_orth"]).max()),
            "solver": {"method": "direct collocation, Hermite-Simpson, IPOPT (casadi)",
                       "intervals": len(t) - 1, "status": sol.status,
                       "iterations": sol.iterations, "solve_time_s": solve_time},
            "dissertation": THESIS.get(pb.name, {}),
        }
        return cls(pb.name, cols, summary, root)

    def write(self, out, *, plot: bool = True) -> None:
        from pathlib import Path
        out = Path(out)
        write_csv(out / "trajectory.csv", self.columns, float_format="%.10g")
        write_json(out / "trajectory.json", self.summary)
        if plot:
            from bench.trajectory.plot import plot_trajectory
            plot_trajectory(self, out / "trajectory.png")


def _derived(pb: Problem, x: np.ndarray, tau: np.ndarray) -> dict[str, np.ndarray]:
    ch, mo = pb.chain, pb.motor
    xs, us = ca.SX.sym("x", 4), ca.SX.sym("u")
    a = ch.accelerations(xs[0:2], xs[2:4], us)
    lam = ch.reaction(xs[0:2], xs[2:4], a)
    nx, ny = pb.normal
    f = ca.Function("d", [xs, us], [lam[0] * nx + lam[1] * ny, mo.duty(us, xs[3]),
                                    mo.power(us, xs[3]), mo.current(us)])
    fo, du, pw, cu = (np.asarray(v).ravel() for v in f.map(x.shape[1])(x, tau.reshape(1, -1)))
    return {"f_orth": fo, "duty": du, "power": pw, "current": cu}


def load(folder) -> tuple[dict[str, np.ndarray], dict]:
    """(columns, summary) of a written trajectory folder."""
    from pathlib import Path
    from bench.textfiles import read_json
    folder = Path(folder)
    data = np.genfromtxt(folder / "trajectory.csv", delimiter=",", names=True, comments="#")
    cols = {n: np.asarray(data[n], dtype=float) for n in COLUMNS}
    return cols, read_json(folder / "trajectory.json", "trajectory summary")
