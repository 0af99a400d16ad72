"""The trajectory plot: joint angles, torque, and the swing drawn as stick figures."""

from __future__ import annotations

import math

import numpy as np


def plot_trajectory(traj, path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    c, s = traj.columns, traj.summary
    p = s["parameters"]
    fig, (ax1, ax2, ax3) = plt.subplots(3, 1, figsize=(8, 10),
                                        gridspec_kw={"height_ratios": [1, 1, 1.6]})
    ax1.plot(c["t"], np.degrees(c["theta1"]), label="θ1")
    ax1.plot(c["t"], np.degrees(c["theta2"]), label="θ2")
    ax1.set_ylabel("angle (°)")
    ax1.legend()
    ax1.grid(alpha=0.3)
    ax2.plot(c["t"], c["tau"], color="C3")
    tau_max = p["eta_gear"] * p["N_gear"] * p["k_m"] * p["I_peak"]
    ax2.axhline(tau_max, color="grey", ls=":", lw=1)
    ax2.axhline(-tau_max, color="grey", ls=":", lw=1)
    ax2.set_ylabel("τ (N m)")
    ax2.set_xlabel("t (s)")
    ax2.grid(alpha=0.3)
    _poses(ax3, c, s, p)
    fig.suptitle(f"{s['manoeuvre']}: T = {s['swing_time_s']:.2f} s, cost "
                 f"{s['cost_N2m2s']:.1f} N²m²s, peak τ {s['peak_torque_Nm']:.1f} N m, "
                 f"peak F⊥ {s['peak_orthogonal_force_N']:.0f} N", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _poses(ax, c, s, p) -> None:
    l1, l2 = p["l1"], p["l2"]
    rooted_b = s["root_gripper"] == "B"
    rx, ry = s["root_point"]["x"], s["root_point"]["y"]
    th1, th2 = c["theta1"], c["theta2"]
    for k in np.linspace(0, len(th1) - 1, 9).astype(int):
        u1 = np.array([math.sin(th1[k]), -math.cos(th1[k])])
        u2 = np.array([math.sin(th1[k] + th2[k]), -math.cos(th1[k] + th2[k])])
        if rooted_b:   # hanging from B: B's jaw fixed, A at the far end of link 1
            b = np.array([rx, ry])
            pts = np.array([b - l2 * u2 - l1 * u1, b - l2 * u2, b])
        else:
            pts = np.array([[rx, ry], l1 * u1, l1 * u1 + l2 * u2])
        ax.plot(pts[:, 0], pts[:, 1], "-o", ms=3, color=(0.2, 0.4, 0.8, 0.25 + 0.75 * k / len(th1)))
    phi, y0 = s["problem"]["line_slope_rad"], p["line_y"]
    xs = np.array([-2.0, 3.5])
    ax.plot(xs, y0 + np.tan(phi) * xs, color="k", lw=2, label="line")
    ob = s["problem"]["obstacle"]
    if ob:
        ax.add_patch(__import__("matplotlib").patches.Rectangle(
            (ob["along_from_m"], y0 - ob["height_m"]), ob["along_to_m"] - ob["along_from_m"],
            ob["height_m"], color="C1", alpha=0.6, label="damper"))
    cp = s["catch_point"]
    ax.plot([cp["x"]], [cp["y"]], "x", color="C2", ms=10, label="catch point")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
