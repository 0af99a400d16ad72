"""Minimum-∫τ² swing by direct collocation (Hermite–Simpson, compressed), solved by IPOPT.

State x = (θ1, θ2, ω1, ω2) at N + 1 nodes, torque τ at the nodes, linear in between (so the table
the firmware plays back is exactly the optimiser's control). Each constraint family is a named
group; in elastic mode every row gets a slack (in its group's own normalised unit) and the sum of
slacks is minimised instead of the cost: the groups that still need slack are the binding ones, which is how an infeasible request is named (bench.trajectory.solve).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from bench.trajectory.problem import Problem

# constraint groups, in the words an infeasibility message uses
GROUPS = {
    "motor_voltage": "motor torque-speed limit |u| <= 1 (V_supply, back-EMF)",
    "peak_current": "peak current I_peak",
    "i2t": "I²t current budget (I_peak for t_peak, then I_cont)",
    "hold_force": "gripper hold force F_hold_max (orthogonal line force)",
    "obstacle": "damper clearance (obstacle_length x obstacle_height + margin)",
    "line": "line clearance (links and jaw below the line)",
}

SUPERELLIPSE_P = 8  # exponent of the smooth box around the damper


@dataclass
class Guess:
    """An initial guess on any grid: times, states (4, n), torques (n,), catch distance."""

    t: np.ndarray
    x: np.ndarray
    tau: np.ndarray
    d: float

    def on(self, t_new: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = t_new * (self.t[-1] / t_new[-1]) if t_new[-1] > 0 else t_new
        x = np.vstack([np.interp(s, self.t, row) for row in self.x])
        return x, np.interp(s, self.t, self.tau)


@dataclass
class Solution:
    t: np.ndarray          # (N+1,)
    x: np.ndarray          # (4, N+1)
    tau: np.ndarray        # (N+1,)
    d: float
    T: float
    cost: float
    success: bool
    status: str
    iterations: int
    slacks: dict[str, float] | None = None


def _functions(pb: Problem):
    ch, mo = pb.chain, pb.motor
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u")
    q, w = x[0:2], x[2:4]
    a = ch.accelerations(q, w, u)
    f = ca.Function("f", [x, u], [ca.vertcat(w, a)])
    (tx, ty), (nx, ny) = pb.tangent, pb.normal
    x0, y0 = pb.line_origin

    def frame(p):
        dx, dy = p[0] - x0, p[1] - y0
        return dx * tx + dy * ty, -(dx * nx + dy * ny)

    # points whose line-frame coordinates the clearance constraints need
    pts = [ch.link_point(q, 1, s) for s in np.linspace(0.1, 1.0, 9)]
    pts += [ch.link_point(q, 2, s) for s in np.linspace(0.1, 1.0, 10)]
    along, dist = zip(*(frame(p) for p in pts))
    near_tip = ch.link_point(q, 2, 1.0 - 0.5 * pb.jaw_opening / ch.l2)
    _, d_near_tip = frame(near_tip)
    _, d_elbow = frame(ch.elbow(q))
    _, d_tip = frame(ch.tip(q))
    line_gap = ca.vertcat(d_elbow, d_near_tip)  # must stay >= d_line/2 (+ margin)
    jaw_dist = d_tip - pb.jaw_offset            # jaw centre: must stay below the line (>= 0)
    lam = ch.reaction(q, w, a)
    f_orth = lam[0] * nx + lam[1] * ny
    pts_f = ca.Function("pts", [x], [ca.vertcat(*along), ca.vertcat(*dist), line_gap, jaw_dist])
    force_f = ca.Function("force", [x, u], [f_orth, lam])
    tip_f = ca.Function("tip", [x], [ch.tip(q), ca.jacobian(ch.tip(q), q) @ w])
    volt_f = ca.Function("volt", [x, u], [mo.duty(u, w[1])])
    return f, pts_f, force_f, tip_f, volt_f


def solve_nlp(pb: Problem, N: int, guess: Guess, *, T: float | None = None,
              elastic: bool = False, max_iter: int = 1500, progress=None) -> Solution:
    """One IPOPT solve on N intervals; T fixed if given, else free in pb.time_bounds.
    progress: a bench.console.Progress, told the iteration and cost every few seconds."""
    f, pts_f, force_f, tip_f, volt_f = _functions(pb)
    lim, mo = pb.limits, pb.motor
    opti = ca.Opti()
    X = opti.variable(4, N + 1)
    U = opti.variable(1, N + 1)
    if T is None:
        Tv = opti.variable()
        opti.subject_to(opti.bounded(pb.time_bounds[0], Tv, pb.time_bounds[1]))
        opti.set_initial(Tv, float(guess.t[-1]))
    else:
        Tv = T
    if pb.catch_distance is None:
        d = opti.variable()
        opti.subject_to(opti.bounded(pb.d_min, d, pb.reach))
        opti.set_initial(d, guess.d)
    else:
        d = pb.catch_distance
    h = Tv / N

    fm = f.map(N + 1)
    F = fm(X, U)
    Xm = 0.5 * (X[:, :-1] + X[:, 1:]) + h / 8 * (F[:, :-1] - F[:, 1:])
    Um = 0.5 * (U[:, :-1] + U[:, 1:])
    Fm = f.map(N)(Xm, Um)
    opti.subject_to(X[:, 1:] - X[:, :-1] - h / 6 * (F[:, :-1] + 4 * Fm + F[:, 1:]) == 0)
    Xa = ca.horzcat(X, Xm)
    Ua = ca.horzcat(U, Um)
    na = 2 * N + 1

    # --- the task: start and catch ---------------------------------------------------------
    tip0, v0 = tip_f(X[:, 0])
    tipT, vT = tip_f(X[:, -1])
    opti.subject_to(X[2:4, 0] == 0)
    if pb.start_pose is None:
        opti.subject_to(tip0 == ca.vertcat(*_target(pb, -d)))
        opti.subject_to(opti.bounded(-math.pi, X[1, 0], -0.05))
    else:
        opti.subject_to(X[0:2, 0] == np.array(pb.start_pose))
    opti.subject_to(tipT == ca.vertcat(*_target(pb, d)))
    nx, ny = pb.normal
    opti.subject_to(vT == pb.overshoot_speed * np.array([nx, ny]))
    if pb.catch_elbow_sign < 0:
        opti.subject_to(opti.bounded(-math.pi, X[1, -1], -0.05))
    else:
        opti.subject_to(opti.bounded(0.05, X[1, -1], math.pi))

    # --- the limits, by group: each row is "value <= slack" (slack 0 unless elastic) -------
    slacks = {}

    def group(name, le_zero):
        le_zero = ca.vec(le_zero)
        if elastic:   # one slack per row (sparse), reported per group as the largest
            s = opti.variable(le_zero.shape[0])
            opti.subject_to(s >= 0)
            opti.set_initial(s, 0.0)
            slacks[name] = s
            opti.subject_to(le_zero <= s)
        else:
            opti.subject_to(le_zero <= 0)

    tau_max = mo.peak_torque
    if lim.peak_current:
        group("peak_current", ca.fabs(U) / tau_max - 1)
    if lim.motor_voltage:
        group("motor_voltage", ca.fabs(volt_f.map(na)(Xa, Ua)) - 1)
    if lim.i2t:
        S = opti.variable(1, na)
        cur2 = (Ua / mo.torque_per_amp) ** 2
        opti.subject_to(S >= 0)
        opti.subject_to(S >= cur2 - mo.I_cont ** 2)
        opti.set_initial(S, 0)
        Sn, Sm = S[:, :N + 1], S[:, N + 1:]
        z = ca.sum2(h / 6 * (Sn[:, :-1] + 4 * Sm + Sn[:, 1:]))
        group("i2t", z / mo.i2t_budget - 1)
    along, dist, gap, jaw = pts_f.map(na)(Xa)
    # poses the data fix (a given start pose; both ends when d is given) are not the
    # optimiser's to change: their rows are checked before the solve (solve.check_geometry),
    # and kept out of the NLP, where a row active there would be degenerate or violated by
    # rounding (columns 0 and N of the node/midpoint matrices are the first and last nodes)
    keep = [k for k in range(na)
            if not ((k == 0 and fixed_start(pb)) or (k == N and pb.catch_distance is not None))]
    along, dist, gap = along[:, keep], dist[:, keep], gap[:, keep]
    if lim.hold_force:
        forth, _ = force_f.map(N + 1)(X, U)
        group("hold_force", ca.fabs(forth) / (lim.hold_fraction * pb.F_hold_max) - 1)
    ob = pb.obstacle
    if ob is not None and ob.length > 0 and ob.height > 0:
        p = SUPERELLIPSE_P
        grow = 2.0 ** (1.0 / p)
        A = (0.5 * ob.length + lim.obstacle_margin) * grow
        B = (0.5 * ob.height + lim.obstacle_margin) * grow
        ac, dc = 0.5 * (ob.a0 + ob.a1), 0.5 * ob.height
        r = (((along - ac) / A) ** p + ((dist - dc) / B) ** p) ** (1.0 / p)
        group("obstacle", (1 - r) * min(A, B))          # in metres, roughly
    # the jaw is on the line at both ends: exempt the first and last node from the jaw row
    group("line", ca.vertcat(ca.vec(0.5 * pb.d_line + lim.line_margin - gap),
                             ca.vec(-jaw[:, 1:N])))

    cost = ca.sum2(h / 3 * (U[:, :-1] ** 2 + U[:, :-1] * U[:, 1:] + U[:, 1:] ** 2))
    if elastic:
        opti.minimize(1e3 * sum(ca.sum1(v) for v in slacks.values()) + 1e-6 * cost)
    else:
        opti.minimize(cost)

    t_grid = np.linspace(0.0, 1.0, N + 1) * float(guess.t[-1] if T is None else T)
    xg, ug = guess.on(t_grid)
    opti.set_initial(X, xg)
    opti.set_initial(U, ug.reshape(1, -1))
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.max_iter": max_iter, "ipopt.tol": 1e-8, "ipopt.acceptable_tol": 1e-6}
    opti.solver("ipopt", opts)
    if progress is not None:
        label = f"{'elastic' if elastic else 'solve'} on {N} intervals"

        def iteration(i):
            if progress.due():      # the cost only when a line is due: it costs an evaluation
                progress(f"{label}: iteration {i}, cost {float(opti.debug.value(opti.f)):.6g}")
        opti.callback(iteration)
    try:
        sol = opti.solve()
        val, success = sol.value, True
    except RuntimeError:
        val, success = opti.debug.value, False
    stats = opti.stats()
    Tn = float(val(Tv)) if T is None else float(T)
    return Solution(
        t=np.linspace(0.0, Tn, N + 1), x=np.asarray(val(X)).reshape(4, N + 1),
        tau=np.asarray(val(U)).reshape(-1), d=float(val(d)) if pb.catch_distance is None
        else float(d), T=Tn, cost=float(val(cost)), success=success,
        status=str(stats.get("return_status")), iterations=int(stats.get("iter_count", -1)),
        slacks={k: float(np.max(val(s))) for k, s in slacks.items()} if elastic else None)


def fixed_start(pb: Problem) -> bool:
    return pb.start_pose is not None or pb.catch_distance is not None


def pose_rows(pb: Problem, q) -> dict[str, float]:
    """The smallest clearance (m) of a pose at rest: to the line and to the damper's box."""
    _, pts_f, _, _, _ = _functions(pb)
    along, dist, gap, _ = (np.asarray(v).ravel() for v in pts_f(np.r_[q, 0.0, 0.0]))
    out = {"line": float(np.min(gap - 0.5 * pb.d_line - pb.limits.line_margin))}
    ob = pb.obstacle
    if ob is not None and ob.length > 0 and ob.height > 0:
        inside = ((along > ob.a0 - pb.limits.obstacle_margin)
                  & (along < ob.a1 + pb.limits.obstacle_margin)
                  & (dist > -pb.limits.obstacle_margin)
                  & (dist < ob.height + pb.limits.obstacle_margin))
        out["obstacle"] = -1.0 if inside.any() else 1.0
    return out


def _target(pb: Problem, along):
    """Link 2's tip for the free jaw on the line at `along` (symbolic along allowed)."""
    (tx, ty), (nx, ny) = pb.tangent, pb.normal
    x0, y0 = pb.line_origin
    return (x0 + along * tx - pb.jaw_offset * nx, y0 + along * ty - pb.jaw_offset * ny)
