"""The robot hanging from its root gripper, as casadi expressions (ROBOT.md §2, §4, §5).

The same physics as the plant FMU (docs/plant_fmu.md): ROBOT.md's M, C, G with the pivot friction
F1 on θ1 and the elbow friction F2 on θ2, the motor τ = η N k_m I with I = (u V − k_m N ω2) / R,
and the line's force on the root gripper λ = m a_COM − m g⃗. Two departures, both for a smooth NLP:
the Coulomb ramp is tanh(ω/ω_th) (the plant's linear ramp of the same slope at 0, equal beyond
a few ω_th), and stiction (Fs1, Fs2) is not modelled (the robot must not stop mid-swing anyway).

`Chain` describes the chain seen from its root: for phase 1 the plant's own parameters; after a
hand-over to gripper B, `Chain.rerooted()` swaps the links as the FMU does (m1' = m2, l1' = l2,
lc1' = l2 − lc2, ...; θ1' = θ1 + θ2 + π, θ2' = −θ2, τ' = −τ).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import casadi as ca

# plant parameters the optimiser reads (names of the FMU's variable table)
CHAIN_PARAMETERS = ("m1", "m2", "l1", "l2", "lc1", "lc2", "I1", "I2", "g", "Fc1", "Fc2", "fv1",
                    "fv2", "omega_th")
MOTOR_PARAMETERS = ("k_m", "R_m", "N_gear", "eta_gear", "V_supply", "I_peak", "I_cont", "t_peak")
WORLD_PARAMETERS = ("line_y", "line_slope", "jaw_opening", "d_line", "t_close", "obstacle_x",
                    "obstacle_length", "obstacle_height", "F_hold_max", "Fs1", "Fs2")
USED_PARAMETERS = CHAIN_PARAMETERS + MOTOR_PARAMETERS + WORLD_PARAMETERS


@dataclass(frozen=True)
class Chain:
    """Two links hanging from the root gripper's joint at the origin (SI units)."""

    m1: float
    m2: float
    l1: float
    l2: float
    lc1: float
    lc2: float
    I1: float
    I2: float
    g: float
    Fc1: float
    Fc2: float
    fv1: float
    fv2: float
    omega_th: float
    rooted_at: str = "A"

    @classmethod
    def from_parameters(cls, p: dict) -> "Chain":
        return cls(**{k: float(p[k]) for k in CHAIN_PARAMETERS})

    def rerooted(self) -> "Chain":
        """The same robot hanging from the other gripper (the FMU's hand-over mapping)."""
        return replace(self, m1=self.m2, m2=self.m1, l1=self.l2, l2=self.l1,
                       lc1=self.l2 - self.lc2, lc2=self.l1 - self.lc1, I1=self.I2, I2=self.I1,
                       rooted_at="B" if self.rooted_at == "A" else "A")

    @property
    def mass(self) -> float:
        return self.m1 + self.m2

    # --- kinematics (root joint at the origin, y up) -------------------------------------
    def elbow(self, q):
        return ca.vertcat(self.l1 * ca.sin(q[0]), -self.l1 * ca.cos(q[0]))

    def tip(self, q):
        """The far end of link 2: gripper B's jaw centre when rooted at A."""
        a = q[0] + q[1]
        return self.elbow(q) + ca.vertcat(self.l2 * ca.sin(a), -self.l2 * ca.cos(a))

    def link_point(self, q, link: int, s: float):
        """The point a fraction s along link 1 (root → elbow) or link 2 (elbow → tip)."""
        if link == 1:
            return s * self.elbow(q)
        return (1 - s) * self.elbow(q) + s * self.tip(q)

    def com(self, q):
        a = q[0] + q[1]
        p1 = ca.vertcat(self.lc1 * ca.sin(q[0]), -self.lc1 * ca.cos(q[0]))
        p2 = self.elbow(q) + ca.vertcat(self.lc2 * ca.sin(a), -self.lc2 * ca.cos(a))
        return (self.m1 * p1 + self.m2 * p2) / self.mass

    # --- dynamics ------------------------------------------------------------------------
    def friction(self, w1, w2):
        ramp = lambda w: ca.tanh(w / self.omega_th)  # noqa: E731
        return (self.Fc1 * ramp(w1) + self.fv1 * w1, self.Fc2 * ramp(w2) + self.fv2 * w2)

    def accelerations(self, q, w, tau):
        """q̈ from M q̈ + C q̇ + G + F = [0, τ]ᵀ (ROBOT.md §2)."""
        m1, m2, l1, lc1, lc2, I1, I2, g = (self.m1, self.m2, self.l1, self.lc1, self.lc2,
                                           self.I1, self.I2, self.g)
        c2, s2 = ca.cos(q[1]), ca.sin(q[1])
        M11 = I1 + I2 + m1 * lc1 ** 2 + m2 * (l1 ** 2 + lc2 ** 2 + 2 * l1 * lc2 * c2)
        M12 = I2 + m2 * (lc2 ** 2 + l1 * lc2 * c2)
        M22 = I2 + m2 * lc2 ** 2
        h = m2 * l1 * lc2 * s2
        Cq1 = -h * w[1] * w[0] - h * (w[0] + w[1]) * w[1]
        Cq2 = h * w[0] * w[0]
        G1 = (m1 * lc1 + m2 * l1) * g * ca.sin(q[0]) + m2 * lc2 * g * ca.sin(q[0] + q[1])
        G2 = m2 * lc2 * g * ca.sin(q[0] + q[1])
        F1, F2 = self.friction(w[0], w[1])
        b1 = -Cq1 - G1 - F1
        b2 = tau - Cq2 - G2 - F2
        det = M11 * M22 - M12 * M12
        return ca.vertcat((M22 * b1 - M12 * b2) / det, (M11 * b2 - M12 * b1) / det)

    def reaction(self, q, w, a):
        """Force of the line on the root gripper: m (a_COM − g⃗)."""
        qs = ca.SX.sym("q", 2)
        ws = ca.SX.sym("w", 2)
        J = ca.jacobian(self.com(qs), qs)
        Jdot_w = ca.jacobian(J @ ws, qs) @ ws
        f = ca.Function("acom", [qs, ws], [J, Jdot_w])
        Jn, Jd = f(q, w)
        acc = Jn @ a + Jd
        return self.mass * (acc + ca.vertcat(0, self.g))


@dataclass(frozen=True)
class Motor:
    """The elbow drive (ROBOT.md §5; plant_fmu.md "Actuator"), in joint units of the root frame."""

    k_m: float
    R_m: float
    N_gear: float
    eta_gear: float
    V_supply: float
    I_peak: float
    I_cont: float
    t_peak: float

    @classmethod
    def from_parameters(cls, p: dict) -> "Motor":
        return cls(**{k: float(p[k]) for k in MOTOR_PARAMETERS})

    @property
    def torque_per_amp(self) -> float:
        return self.eta_gear * self.N_gear * self.k_m

    def current(self, tau):
        return tau / self.torque_per_amp

    def duty(self, tau, w2):
        """u with τ = η (σ u − ψ ω2): the inverse of the plant's motor model (unlimited)."""
        return (self.current(tau) * self.R_m + self.k_m * self.N_gear * w2) / self.V_supply

    def torque(self, u, w2):
        """The plant's joint torque for duty u at elbow speed ω2 (no current limit)."""
        return self.torque_per_amp * (u * self.V_supply - self.k_m * self.N_gear * w2) / self.R_m

    def power(self, tau, w2):
        """Electrical power drawn, (R I + k_m N ω2) I (plant's P_elec)."""
        i = self.current(tau)
        return (self.R_m * i + self.k_m * self.N_gear * w2) * i

    @property
    def i2t_budget(self) -> float:
        """z_max = (I_peak² − I_cont²) t_peak: the ESCON's I²t budget from cold (A² s)."""
        return (self.I_peak ** 2 - self.I_cont ** 2) * self.t_peak

    @property
    def peak_torque(self) -> float:
        return self.torque_per_amp * self.I_peak


def wrap(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))
