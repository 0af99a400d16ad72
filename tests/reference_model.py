"""An independent numpy/scipy implementation of the plant equations, for checking the FMU.

Written from ../shared/ROBOT.md (§2 dynamics and reaction force, §4 friction, §5 actuator, §6
gripper), not from plant_fmu/c. Where ROBOT.md leaves a form open, this follows the choice written
down in docs/plant_fmu.md (friction ramp, current limit, stiction): see the notes at each function.

State x = [theta1, theta2, omega1, omega2]; angles as in ROBOT.md §2 (theta1 from the downward
vertical, theta2 relative); x right, y up, origin at the pivot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

# ROBOT.md §3 (Table 3.4, Table 6.2) and §5 (Table 3.5, §6.3 measured limits), §6 gripper.
ROBOT_DEFAULTS = {
    "m1": 4.071, "m2": 2.188, "l1": 0.798, "l2": 1.0, "lc1": 0.379, "lc2": 0.634,
    "I1": 0.1085, "I2": 0.1829, "g": 9.81,
    "Fc1": 0.255, "fv1": 0.15, "Fc2": 0.3, "fv2": 0.25,
    "k_m": 0.0277, "N_gear": 74.0, "V_supply": 48.0, "I_peak": 15.0, "I_cont": 3.7,
    "line_y": 0.05, "F_hold_max": 180.0, "jaw_opening": 0.108,
    # §6: 133 ms from open to the semi-closed catch on the 38.6 mm conductor (thesis §4.1.2);
    # t_close is the servo's full stroke, of which that is the part 1 - 38.6/108
    "t_close": 0.133 / (1.0 - 0.0386 / 0.108),
}

# Forms ROBOT.md leaves open; defaults only for running this module alone (tests pass the FMU's).
OPEN_DEFAULTS = {
    "Fs1": 0.0, "Fs2": 0.0, "omega_th": 0.01, "R_m": 0.39, "eta_gear": 0.72, "t_peak": 0.75,
    "line_slope": 0.0, "elbow_locked": False, "theta1_0": 0.0, "theta2_0": 0.0,
    "omega1_0": 0.0, "omega2_0": 0.0, "h_internal": 0.25e-3,
}


@dataclass
class Model:
    """Parameters plus the pure functions of the equations of motion."""

    p: dict = field(default_factory=dict)

    def __post_init__(self):
        full = dict(ROBOT_DEFAULTS)
        full.update(OPEN_DEFAULTS)
        full.update(self.p)
        self.p = full
        for k, v in full.items():
            setattr(self, k, v)

    # --- ROBOT.md §2 ------------------------------------------------------------------------
    def mass_matrix(self, th2: float) -> np.ndarray:
        c2 = math.cos(th2)
        m2, l1, lc1, lc2 = self.m2, self.l1, self.lc1, self.lc2
        m11 = self.I1 + self.I2 + self.m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2)
        m12 = self.I2 + m2 * (lc2**2 + l1 * lc2 * c2)
        m22 = self.I2 + m2 * lc2**2
        return np.array([[m11, m12], [m12, m22]])

    def coriolis_matrix(self, th2: float, w1: float, w2: float) -> np.ndarray:
        h = self.m2 * self.l1 * self.lc2 * math.sin(th2)
        return np.array([[-h * w2, -h * (w1 + w2)], [h * w1, 0.0]])

    def gravity(self, th1: float, th2: float) -> np.ndarray:
        g = self.g
        s12 = math.sin(th1 + th2)
        g2 = self.m2 * self.lc2 * g * s12
        g1 = (self.m1 * self.lc1 + self.m2 * self.l1) * g * math.sin(th1) + g2
        return np.array([g1, g2])

    # --- ROBOT.md §4: Coulomb + viscous, continuous ramp below omega_th --------------------------
    def friction(self, w1: float, w2: float) -> np.ndarray:
        th = self.omega_th
        return np.array([
            self.Fc1 * min(1.0, max(-1.0, w1 / th)) + self.fv1 * w1,
            self.Fc2 * min(1.0, max(-1.0, w2 / th)) + self.fv2 * w2,
        ])

    # --- ROBOT.md §5: DC motor + gearbox, quasi-static current, controller limit -------------
    def sigma(self) -> float:
        """Stall torque at u = 1 before the gearbox losses: N k_m V / R."""
        return self.N_gear * self.k_m * self.V_supply / self.R_m

    def psi(self) -> float:
        """Back-EMF torque per rad/s: N^2 k_m^2 / R."""
        return self.N_gear**2 * self.k_m**2 / self.R_m

    def motor(self, u: float, enable: bool, w2: float, i_limit: float) -> tuple[float, float]:
        """(current, joint torque): tau = eta (sigma u - psi w) = eta N k_m I, I limited."""
        if not enable:
            return 0.0, 0.0
        u = min(1.0, max(-1.0, u))
        i = (self.V_supply * u - self.k_m * self.N_gear * w2) / self.R_m
        i = min(i_limit, max(-i_limit, i))
        return i, self.eta_gear * self.N_gear * self.k_m * i

    # --- the equations of motion -----------------------------------------------------------
    def accelerations(self, x: np.ndarray, tau: float) -> np.ndarray:
        th1, th2, w1, w2 = x
        if self.elbow_locked:
            m11 = self.mass_matrix(th2)[0, 0]
            g1 = self.gravity(th1, th2)[0]
            f1 = self.friction(w1, 0.0)[0]
            return np.array([-(g1 + f1) / m11, 0.0])
        rhs = (np.array([0.0, tau]) - self.coriolis_matrix(th2, w1, w2) @ np.array([w1, w2])
               - self.gravity(th1, th2) - self.friction(w1, w2))
        (m11, m12), (_, m22) = self.mass_matrix(th2)
        det = m11 * m22 - m12 * m12  # 2x2: Cramer's rule, cheaper than a LAPACK call
        return np.array([(m22 * rhs[0] - m12 * rhs[1]) / det, (m11 * rhs[1] - m12 * rhs[0]) / det])

    def derivative(self, x: np.ndarray, tau: float) -> np.ndarray:
        a = self.accelerations(x, tau)
        return np.array([x[2], x[3], a[0], a[1]])

    # --- kinematics, reaction force, IMU, energy --------------------------------------------
    def _com_kinematics(self, x, acc):
        """Positions and accelerations of both COMs."""
        th1, th2, w1, w2 = x
        a1, a2 = acc
        p12, w12, a12 = th1 + th2, w1 + w2, a1 + a2

        def point(L, phi, w, a):
            s, c = math.sin(phi), math.cos(phi)
            pos = L * np.array([s, -c])
            accel = L * (a * np.array([c, s]) + w * w * np.array([-s, c]))
            return pos, accel

        pe, ae = point(self.l1, th1, w1, a1)           # elbow
        p1, ac1 = point(self.lc1, th1, w1, a1)         # COM 1
        q2, aq2 = point(self.lc2, p12, w12, a12)       # COM 2 relative to the elbow
        return p1, ac1, pe + q2, ae + aq2

    def reaction(self, x, acc) -> tuple[float, float, float, float]:
        """Force of the line on the robot: (Fx, Fy, parallel, orthogonal), ROBOT.md §2/A.2.

        total mass x COM acceleration = F_line + gravity, so F_line = sum m_i (a_i - g_vec).
        """
        _, ac1, _, ac2 = self._com_kinematics(x, acc)
        f = self.m1 * ac1 + self.m2 * ac2 + (self.m1 + self.m2) * self.g * np.array([0.0, 1.0])
        phi = self.line_slope
        along = np.array([math.cos(phi), math.sin(phi)])
        normal = np.array([-math.sin(phi), math.cos(phi)])
        return float(f[0]), float(f[1]), float(f @ along), float(f @ normal)

    def imu(self, x, acc) -> dict:
        """Specific force (a - g_vec) at each COM in its link frame, and the absolute rates."""
        _, ac1, _, ac2 = self._com_kinematics(x, acc)
        out = {}
        for i, (a, phi, w) in enumerate(((ac1, x[0], x[2]), (ac2, x[0] + x[1], x[2] + x[3])), 1):
            f = a + np.array([0.0, self.g])
            ex = np.array([math.sin(phi), -math.cos(phi)])
            ey = np.array([math.cos(phi), math.sin(phi)])
            out[f"imu{i}_fx"], out[f"imu{i}_fy"], out[f"imu{i}_wz"] = f @ ex, f @ ey, w
        return out

    def energies(self, x) -> tuple[float, float]:
        """(kinetic, potential with zero at the pivot height)."""
        th1, th2, w1, w2 = x
        w = np.array([w1, w2])
        e_kin = 0.5 * w @ self.mass_matrix(th2) @ w
        y1 = -self.lc1 * math.cos(th1)
        y2 = -self.l1 * math.cos(th1) - self.lc2 * math.cos(th1 + th2)
        return float(e_kin), float(self.g * (self.m1 * y1 + self.m2 * y2))

    def end_effector(self, x) -> tuple[float, float]:
        th1, th2 = x[0], x[1]
        return (self.l1 * math.sin(th1) + self.l2 * math.sin(th1 + th2),
                -(self.l1 * math.cos(th1) + self.l2 * math.cos(th1 + th2)))

    # --- linearisation about the bottom ----------------------------------------------------
    def linear_modes(self) -> tuple[np.ndarray, np.ndarray]:
        """(angular frequencies, mode shapes as columns) of M(0)^-1 K at theta = 0."""
        g, m1, m2, l1, lc1, lc2 = self.g, self.m1, self.m2, self.l1, self.lc1, self.lc2
        k = g * np.array([[m1 * lc1 + m2 * l1 + m2 * lc2, m2 * lc2], [m2 * lc2, m2 * lc2]])
        lam, vec = np.linalg.eig(np.linalg.solve(self.mass_matrix(0.0), k))
        order = np.argsort(lam.real)
        return np.sqrt(lam.real[order]), vec.real[:, order]

    def initial_state(self) -> np.ndarray:
        w2 = 0.0 if self.elbow_locked else self.omega2_0
        return np.array([self.theta1_0, self.theta2_0, self.omega1_0, w2], dtype=float)


def rk4_step(f, x: np.ndarray, h: float) -> np.ndarray:
    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


class RK4Plant:
    """Fixed-step RK4 of the reference model with internal sub-steps, inputs held per step.

    The controller's I2t budget (docs/plant_fmu.md): z' = I^2 - I_cont^2, z clamped to
    [0, z_max] with z_max = (I_peak^2 - I_cont^2) t_peak; the limit is I_peak while z < z_max,
    else I_cont, sampled once per sub-step. z and the drawn electrical energy
    E' = (R I + k_m N omega2) I are integrated with the state: y = [x, z, E].
    """

    def __init__(self, model: Model, step: float = 1e-3):
        self.m = model
        self.step_size = step
        self.n_sub = max(1, math.ceil(step / model.h_internal - 1e-9))
        self.y = np.concatenate([model.initial_state(), [0.0, 0.0]])
        self.t = 0.0
        self.i_limit = model.I_peak
        self.u, self.enable = 0.0, False

    @property
    def x(self) -> np.ndarray:
        return self.y[:4]

    def _f(self, y):
        m = self.m
        i, tau = m.motor(self.u, self.enable, y[3], self.i_limit)
        dx = m.derivative(y[:4], tau)
        power = (m.R_m * i + m.k_m * m.N_gear * y[3]) * i
        return np.array([dx[0], dx[1], dx[2], dx[3], i * i - m.I_cont**2, power])

    def step(self):
        h = self.step_size / self.n_sub
        m = self.m
        z_max = (m.I_peak**2 - m.I_cont**2) * m.t_peak
        for _ in range(self.n_sub):
            self.i_limit = m.I_peak if self.y[4] < z_max else m.I_cont
            self.y = rk4_step(self._f, self.y, h)
            self.y[4] = min(z_max, max(0.0, self.y[4]))
        self.t += self.step_size

    def outputs(self) -> dict:
        m, x = self.m, self.x
        i, tau = m.motor(self.u, self.enable, x[3], self.i_limit)
        acc = m.accelerations(x, tau)
        fx, fy, fpar, forth = m.reaction(x, acc)
        e_kin, e_pot = m.energies(x)
        ee_x, ee_y = m.end_effector(x)
        out = {"theta1": x[0], "theta2": x[1], "omega1": x[2], "omega2": x[3],
               "alpha1": acc[0], "alpha2": acc[1], "motor_current": i, "motor_torque": tau,
               "F_x": fx, "F_y": fy, "F_parallel": fpar, "F_orthogonal": forth,
               "E_kin": e_kin, "E_pot": e_pot, "ee_x": ee_x, "ee_y": ee_y,
               "E_elec": self.y[5], "P_elec": (m.R_m * i + m.k_m * m.N_gear * x[3]) * i,
               "I_limit": self.i_limit}
        out.update(m.imu(x, acc))
        return out


def simulate_ivp(model: Model, duration: float, duty=None, enable: bool = False,
                 t_eval=None, rtol: float = 1e-10, atol: float = 1e-12):
    """Adaptive (DOP853) solution for smooth cases: no stiction, no current limiting.

    ``duty(t)`` the duty cycle (None = 0); returns the scipy OdeResult (``.t``, ``.y``).
    """
    def f(t, x):
        u = 0.0 if duty is None else duty(t)
        return model.derivative(x, model.motor(u, enable, x[3], math.inf)[1])

    return solve_ivp(f, (0.0, duration), model.initial_state(), method="DOP853",
                     t_eval=t_eval, rtol=rtol, atol=atol, max_step=1e-3)
