"""A small, independent plant for the firmware tests (no tests here; imported by them).

ROBOT.md §2 (double pendulum, Appendix A.1 matrices), §4 (Coulomb + viscous friction with a linear
ramp below omega_th) and §5 (tau = eta (sigma u - psi w), current clipped at I_peak) integrated
with RK4 at 1 ms, written from the sheet, not from the firmware's C. It produces the plant
outputs bench.sensors reads, and a closed loop drives the firmware core through its wire API
with counts from bench.sensors.SensorSuite.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from protocols import codec, frames

P = {"m1": 4.071, "m2": 2.188, "l1": 0.798, "l2": 1.0, "lc1": 0.379, "lc2": 0.634,
     "I1": 0.1085, "I2": 0.1829, "g": 9.81, "Fc1": 0.255, "fv1": 0.15, "Fc2": 0.3, "fv2": 0.25,
     "omega_th": 0.01, "k_m": 0.0277, "N": 74.0, "R": 0.39, "V": 48.0, "eta": 0.72,
     "I_peak": 15.0}


def mass_h(p, x, coulomb=True):
    th1, th2, w1, w2 = x
    c2, s2 = math.cos(th2), math.sin(th2)
    m11 = p["I1"] + p["I2"] + p["m1"] * p["lc1"] ** 2 + p["m2"] * (
        p["l1"] ** 2 + p["lc2"] ** 2 + 2 * p["l1"] * p["lc2"] * c2)
    m12 = p["I2"] + p["m2"] * (p["lc2"] ** 2 + p["l1"] * p["lc2"] * c2)
    m22 = p["I2"] + p["m2"] * p["lc2"] ** 2
    k = p["m2"] * p["l1"] * p["lc2"] * s2
    g1 = (p["m1"] * p["lc1"] + p["m2"] * p["l1"]) * p["g"] * math.sin(th1) \
        + p["m2"] * p["lc2"] * p["g"] * math.sin(th1 + th2)
    g2 = p["m2"] * p["lc2"] * p["g"] * math.sin(th1 + th2)

    def fric(w, fc, fv):
        f = fv * w
        if coulomb:
            f += fc * (math.copysign(1.0, w) if abs(w) >= p["omega_th"] else w / p["omega_th"])
        return f

    h1 = -k * w2 * w1 - k * (w1 + w2) * w2 + g1 + fric(w1, p["Fc1"], p["fv1"])
    h2 = k * w1 * w1 + g2 + fric(w2, p["Fc2"], p["fv2"])
    return np.array([[m11, m12], [m12, m22]]), np.array([h1, h2])


def accelerations(p, x, tau, coulomb=True):
    m, h = mass_h(p, x, coulomb)
    return np.linalg.solve(m, np.array([0.0, tau]) - h)


def motor(p, u, enable, w2):
    if not enable:
        return 0.0, 0.0
    u = min(1.0, max(-1.0, u))
    i = (p["V"] * u - p["N"] * p["k_m"] * w2) / p["R"]
    i = min(p["I_peak"], max(-p["I_peak"], i))
    return i, p["eta"] * p["N"] * p["k_m"] * i


def imu_outputs(p, x, acc):
    """Specific force (COM acceleration - gravity) in each link frame, and the link rates."""
    th1, th2, w1, w2 = x
    a1, a2 = acc
    u1, n1 = np.array([math.sin(th1), -math.cos(th1)]), np.array([math.cos(th1), math.sin(th1)])
    phi = th1 + th2
    u2, n2 = np.array([math.sin(phi), -math.cos(phi)]), np.array([math.cos(phi), math.sin(phi)])
    grav = np.array([0.0, -p["g"]])
    acc1 = p["lc1"] * (a1 * n1 - w1 ** 2 * u1)
    elbow = p["l1"] * (a1 * n1 - w1 ** 2 * u1)
    acc2 = elbow + p["lc2"] * ((a1 + a2) * n2 - (w1 + w2) ** 2 * u2)
    f1, f2 = acc1 - grav, acc2 - grav
    return {"imu1_fx": f1 @ u1, "imu1_fy": f1 @ n1, "imu1_wz": w1,
            "imu2_fx": f2 @ u2, "imu2_fy": f2 @ n2, "imu2_wz": w1 + w2}


@dataclass
class Plant:
    x: np.ndarray
    p: dict = field(default_factory=lambda: dict(P))
    coulomb: bool = True
    u: float = 0.0
    enable: bool = False
    tau_direct: float | None = None  # bypass the motor: apply this elbow torque
    gripper: float = 0.0
    clamped: bool = False  # held at its pose (the thesis's clamp/gripper) until the gripper opens

    def torque(self, x):
        if self.tau_direct is not None:
            return 0.0, self.tau_direct
        return motor(self.p, self.u, self.enable, x[3])

    def deriv(self, x):
        _, tau = self.torque(x)
        a = accelerations(self.p, x, tau, self.coulomb)
        return np.array([x[2], x[3], a[0], a[1]])

    def advance(self, dt, h=1e-3):
        if self.clamped:
            if self.gripper >= 0.5:
                return
            self.clamped = False
        n = max(1, int(round(dt / h)))
        h = dt / n
        for _ in range(n):
            k1 = self.deriv(self.x)
            k2 = self.deriv(self.x + 0.5 * h * k1)
            k3 = self.deriv(self.x + 0.5 * h * k2)
            k4 = self.deriv(self.x + h * k3)
            self.x = self.x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    def outputs(self):
        i, tau = self.torque(self.x)
        acc = np.zeros(2) if self.clamped and self.gripper >= 0.5 else \
            accelerations(self.p, self.x, tau, self.coulomb)
        out = {"theta1": self.x[0], "theta2": self.x[1], "motor_current": i,
               "gripper_pos": self.gripper, "line_dist": 0.5, "line_along": 0.0}
        out.update(imu_outputs(self.p, self.x, acc))
        return out


def sensor_payload(counts: dict, t_us: int, seq: int) -> bytes:
    values = dict(counts)
    values["bench_time_us"] = t_us % (1 << 32)
    values["seq"] = seq
    return frames.pack(codec.encode("sensors", values))


def decode(payload: bytes) -> dict:
    return codec.decode(frames.unpack(payload))[1]


def control_payload(message: str, **values) -> bytes:
    return frames.pack(codec.encode("control", {"message": message, **values}))


def closed_loop(core, plant: Plant, suite, seconds: float, period: float = 0.01,
                start_at: float | None = 0.0, t0: float = 0.0, seq0: int = 0,
                on_frame=None) -> dict[str, np.ndarray]:
    """Run the core against the plant in lockstep for `seconds`; START at `start_at` (s).

    Returns arrays per frame: t, true state, estimate, and the decoded actuator/telemetry."""
    log: dict[str, list] = {k: [] for k in (
        "t", "theta1", "theta2", "omega1", "omega2", "est_theta1", "est_theta2", "est_omega1",
        "est_omega2", "duty", "enable", "gripper", "state", "torque", "ref_theta2", "pot",
        "enc", "seq_echo")}
    n = int(round(seconds / period))
    started = start_at is None
    for k in range(n):
        t = t0 + k * period
        if not started and t >= t0 + start_at:
            core.control(control_payload("START", start_mode=0))
            started = True
        out = plant.outputs()
        counts = suite.sample(out, t)
        replies = core.step(sensor_payload(counts, int(round(t * 1e6)), seq0 + k))
        act, tel = decode(replies[0][1]), decode(replies[1][1])
        plant.u, plant.enable = act["motor_duty"], bool(act["motor_enable"])
        plant.gripper = act["gripper_cmd"]
        x = plant.x
        for key, val in (("t", t), ("theta1", x[0]), ("theta2", x[1]), ("omega1", x[2]),
                         ("omega2", x[3]), ("est_theta1", tel["est_theta1"]),
                         ("est_theta2", tel["est_theta2"]), ("est_omega1", tel["est_omega1"]),
                         ("est_omega2", tel["est_omega2"]), ("duty", act["motor_duty"]),
                         ("enable", act["motor_enable"]), ("gripper", act["gripper_cmd"]),
                         ("state", tel["fsm_state"]), ("torque", tel["ctrl_torque"]),
                         ("ref_theta2", tel["ref_theta2"]), ("pot", counts["pot_adc"]),
                         ("enc", counts["enc_counts"]), ("seq_echo", act["seq"])):
            log[key].append(val)
        if on_frame is not None:
            on_frame(k, core, plant)
        plant.advance(period)
    return {k: np.asarray(v) for k, v in log.items()}
