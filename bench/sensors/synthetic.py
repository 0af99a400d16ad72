"""Analytic plant trajectories for testing and benchmarking the sensor models without the FMU.

Prescribed joint motion θ1(t), θ2(t) (sinusoids about an offset); the IMU quantities follow from
rigid-body kinematics at each link's COM, in the plant's conventions (docs/CONTRACTS.md):
specific force = COM acceleration - gravity, in the link frame (x proximal -> distal).
"""

from __future__ import annotations

import numpy as np

G = 9.81
L1, LC1, LC2 = 0.798, 0.379, 0.634  # ROBOT.md §3


def _unit(phi):
    return np.stack([np.sin(phi), -np.cos(phi)], axis=-1)  # link x axis in the plant frame


def _perp(phi):
    return np.stack([np.cos(phi), np.sin(phi)], axis=-1)  # link y axis (z × x)


def swing(t, theta1_amp=0.4, theta2_amp=0.3, omega=3.5, theta1_0=0.0, theta2_0=0.0,
          phase2=0.5, g=G, **extra) -> dict[str, np.ndarray]:
    """Plant outputs along θi(t) = θi_0 + amp_i sin(ω t + phase_i); `extra` adds constant outputs."""
    t = np.asarray(t, float)
    s1, c1 = np.sin(omega * t), np.cos(omega * t)
    s2, c2 = np.sin(omega * t + phase2), np.cos(omega * t + phase2)
    th1, w1, a1 = theta1_0 + theta1_amp * s1, theta1_amp * omega * c1, -theta1_amp * omega**2 * s1
    th2, w2, a2 = theta2_0 + theta2_amp * s2, theta2_amp * omega * c2, -theta2_amp * omega**2 * s2
    phi2, wphi2, aphi2 = th1 + th2, w1 + w2, a1 + a2
    # Acceleration of a point at distance r along a link at angle phi: r (α perp - ω² unit).
    acc1 = LC1 * (a1[:, None] * _perp(th1) - (w1**2)[:, None] * _unit(th1))
    elbow = L1 * (a1[:, None] * _perp(th1) - (w1**2)[:, None] * _unit(th1))
    acc2 = elbow + LC2 * (aphi2[:, None] * _perp(phi2) - (wphi2**2)[:, None] * _unit(phi2))
    grav = np.array([0.0, -g])
    f1, f2 = acc1 - grav, acc2 - grav
    out = {
        "theta1": th1, "theta2": th2, "omega1": w1, "omega2": w2, "alpha1": a1, "alpha2": a2,
        "imu1_fx": np.sum(f1 * _unit(th1), axis=1), "imu1_fy": np.sum(f1 * _perp(th1), axis=1),
        "imu1_wz": w1,
        "imu2_fx": np.sum(f2 * _unit(phi2), axis=1), "imu2_fy": np.sum(f2 * _perp(phi2), axis=1),
        "imu2_wz": wphi2,
        "motor_current": np.zeros_like(t), "gripper_pos": np.zeros_like(t),
        "line_dist": np.full_like(t, 0.5), "line_along": np.zeros_like(t),
    }
    for k, v in extra.items():
        out[k] = np.broadcast_to(np.asarray(v, float), t.shape).copy()
    return out


def static(t, theta1=0.0, theta2=0.0, **extra) -> dict[str, np.ndarray]:
    """The robot at rest at (θ1, θ2)."""
    return swing(t, theta1_amp=0.0, theta2_amp=0.0, theta1_0=theta1, theta2_0=theta2, **extra)
