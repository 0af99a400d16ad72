"""The open-loop check: the table's torque, as duty, fed into the plant FMU.

Each 1 ms plant step gets the duty that makes the plant's motor give the table's torque (linear
between 10 ms rows) at the plant's present elbow speed: u = (τ R / (η N k_m) + k_m N ω2) / V, the
inverse of the FMU's motor model, so no controller closes any loop on the angles. The free
gripper is commanded closed `p_c · t_close` before the swing's end, so that its jaw reaches the
conductor (gripper_pos = p_c) at the table's last row, as the firmware would pre-actuate it.

Tolerance on the jaw's distance from the catch point at that instant: the plant's capture radius
(jaw_opening − d_line)/2 (34.7 mm by default: the whole conductor inside the open jaw) less the
distance the jaw travels in one 10 ms firmware tick at the catch (the close command is quantised
to the tick) — a miss below it is a catch on the robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bench.trajectory.model import Motor

OUTPUTS = ["theta1", "theta2", "omega1", "omega2", "ee_x", "ee_y", "line_dist", "line_along",
           "motor_current", "motor_torque", "F_orthogonal", "caught", "collided", "I_limit"]


@dataclass
class OpenLoopResult:
    t: np.ndarray
    run: dict
    miss: float              # m, jaw centre to the catch point at the swing's end
    closest: float           # m, closest approach over the last 100 ms
    tolerance: float         # m
    caught: bool
    collided: bool

    @property
    def ok(self) -> bool:
        return self.miss <= self.tolerance and not self.collided

    def summary(self) -> dict:
        return {"miss_m": self.miss, "closest_m": self.closest, "tolerance_m": self.tolerance,
                "caught": self.caught, "collided": self.collided, "ok": self.ok}


def tolerance(params: dict, catch_speed: float, tick: float = 0.01) -> float:
    return 0.5 * (params["jaw_opening"] - params["d_line"]) - catch_speed * tick


def run(table: dict, params: dict, catch_xy: tuple[float, float], catch_speed: float, *,
        step: float = 1e-3, close_gripper: bool = True) -> OpenLoopResult:
    """Feed `table` (t, theta1, theta2, tau; phase 1, rooted at A) into the plant FMU."""
    from bench.plant import Plant, default_fmu_path

    t_tab, tau_tab = np.asarray(table["t"]), np.asarray(table["tau"])
    T = float(t_tab[-1])
    motor = Motor.from_parameters(params)
    plant_params = {k: v for k, v in params.items()}
    plant_params.update(theta1_0=float(table["theta1"][0]), theta2_0=float(table["theta2"][0]),
                        omega1_0=0.0, omega2_0=0.0)
    p_c = 1.0 - params["d_line"] / params["jaw_opening"]
    t_cmd = T - p_c * params["t_close"]
    with Plant(default_fmu_path(fmi=3), step=step, parameters=plant_params) as plant:
        plant.set_inputs({"motor_enable": True, "motor_duty": 0.0})
        state = {"w2": 0.0}

        def inputs(t, out):
            tau = float(np.interp(t + 0.5 * step, t_tab, tau_tab))   # mid-step torque
            u = motor.duty(tau, out["omega2"]) if out else motor.duty(tau, state["w2"])
            return {"motor_duty": max(-1.0, min(1.0, u)),
                    "gripper_cmd": bool(close_gripper and t >= t_cmd - 1e-12)}
        run_ = plant.simulate(T + 0.1, inputs=_with_outputs(plant, inputs), outputs=OUTPUTS)
    t = run_["t"]
    jaw = np.hypot(run_["ee_x"] - catch_xy[0], run_["ee_y"] - catch_xy[1])
    i_end = int(np.argmin(np.abs(t - T)))
    window = (t >= T - 0.1) & (t <= T + 1e-9)
    return OpenLoopResult(t=t, run=run_, miss=float(jaw[i_end]), closest=float(jaw[window].min()),
                          tolerance=tolerance(params, catch_speed), caught=bool(run_["caught"].max()),
                          collided=bool(run_["collided"][: i_end + 1].max()))


def _with_outputs(plant, fn):
    """simulate's callback with the present omega2 (the plant's own measurement)."""
    reader = plant.output_reader(["omega2"])

    def inputs(t, _out):
        return fn(t, {"omega2": float(reader.read()[0])})
    return inputs
