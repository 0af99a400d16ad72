"""The dissertation's method, as the baseline: single shooting, piecewise-linear torque, SQP.

ROBOT.md §9: fmincon on the knots of a piecewise-linear torque, the swing simulated from the start
pose, the cost ∫τ² and the constraints evaluated on the simulated trajectory. Here: scipy's SLSQP
with finite-difference gradients (as fmincon's default), RK4 at `dt` through the same casadi
model (compiled once, evaluated numerically), constraints at every RK4 sample. Same Problem as
the collocation, with the swing time and catch distance fixed (single shooting has no cheap way
to free them), so both methods are compared on exactly the same task.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.optimize import minimize

from bench.trajectory import collocation as co
from bench.trajectory.problem import Problem


@dataclass
class ShootingResult:
    t: np.ndarray
    x: np.ndarray
    tau: np.ndarray
    knots: np.ndarray
    cost: float
    success: bool
    message: str
    iterations: int
    seconds: float
    max_violation: float


def _simulator(pb: Problem, T: float, K: int, dt: float):
    f, pts_f, force_f, tip_f, volt_f = co._functions(pb)
    n = int(round(T / dt))
    h = T / n
    P = ca.MX.sym("p", K + 1)
    x0 = ca.MX.sym("x0", 4)
    tk = np.linspace(0.0, T, K + 1)
    ts = np.linspace(0.0, T, n + 1)
    # piecewise-linear interpolation as a constant matrix: tau(ts) = W @ P
    W = np.array([np.interp(ts, tk, np.eye(K + 1)[j]) for j in range(K + 1)]).T
    Wm = np.array([np.interp(ts[:-1] + h / 2, tk, np.eye(K + 1)[j]) for j in range(K + 1)]).T
    tau, tau_m = W @ P, Wm @ P
    xs = [x0]
    x = x0
    for i in range(n):
        k1 = f(x, tau[i])
        k2 = f(x + h / 2 * k1, tau_m[i])
        k3 = f(x + h / 2 * k2, tau_m[i])
        k4 = f(x + h * k3, tau[i + 1])
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        xs.append(x)
    X = ca.horzcat(*xs)
    return ca.Function("sim", [P, x0], [X, tau]), ts, n


def solve_shooting(pb: Problem, T: float, d: float, start: tuple[float, float], *,
                   knots: int = 15, dt: float = 0.005, max_iter: int = 300) -> ShootingResult:
    """Single shooting for the fixed-T, fixed-d version of `pb` from the start pose `start`."""
    sim, ts, n = _simulator(pb, T, knots, dt)
    _, pts_f, force_f, tip_f, volt_f = co._functions(pb)
    lim, mo = pb.limits, pb.motor
    x0 = np.array([start[0], start[1], 0.0, 0.0])
    target = np.array(co._target(pb, d))
    v_target = pb.overshoot_speed * np.array(pb.normal)
    ob = pb.obstacle
    ptsm, forcem, voltm = pts_f.map(n + 1), force_f.map(n + 1), volt_f.map(n + 1)

    def run(p):
        X, tau = sim(p, x0)
        return np.asarray(X), np.asarray(tau).ravel()

    def cost(p):
        _, tau = run(p)
        return float(np.sum(dt / 3 * (tau[:-1] ** 2 + tau[:-1] * tau[1:] + tau[1:] ** 2)))

    def equalities(p):
        X, _ = run(p)
        tip, v = (np.asarray(a).ravel() for a in tip_f(X[:, -1]))
        return np.concatenate([tip - target, v - v_target])

    def inequalities(p):   # >= 0
        X, tau = run(p)
        rows = [1 - np.abs(tau) / mo.peak_torque,
                1 - np.abs(np.asarray(voltm(X, tau.reshape(1, -1))).ravel())]
        cur2 = (tau / mo.torque_per_amp) ** 2
        rows.append([1 - np.trapezoid(np.maximum(cur2 - mo.I_cont ** 2, 0), ts) / mo.i2t_budget])
        along, dist, gap, jaw = (np.asarray(a) for a in ptsm(X))
        if lim.hold_force:
            fo = np.asarray(forcem(X, tau.reshape(1, -1))[0]).ravel()
            rows.append(1 - np.abs(fo) / pb.F_hold_max)
        if ob is not None:
            p8 = co.SUPERELLIPSE_P
            grow = 2.0 ** (1.0 / p8)
            A = (0.5 * ob.length + lim.obstacle_margin) * grow
            B = (0.5 * ob.height + lim.obstacle_margin) * grow
            r = (((along - 0.5 * (ob.a0 + ob.a1)) / A) ** p8
                 + ((dist - 0.5 * ob.height) / B) ** p8) ** (1 / p8)
            rows.append((r - 1).ravel() * min(A, B))
        rows.append((gap - 0.5 * pb.d_line - lim.line_margin).ravel())
        rows.append(jaw.ravel())
        # the start pose is given: its rows do not depend on the knots (and a row that is
        # active there to rounding would make SLSQP's linearised subproblem infeasible)
        return np.concatenate([np.asarray(r).reshape(-1, n + 1)[:, 1:-1].ravel()
                               if np.size(r) % (n + 1) == 0 else np.ravel(r) for r in rows])

    t0 = time.perf_counter()
    res = minimize(cost, np.zeros(knots + 1), method="SLSQP",
                   constraints=[{"type": "eq", "fun": equalities},
                                {"type": "ineq", "fun": inequalities}],
                   options={"maxiter": max_iter, "ftol": 1e-8})
    seconds = time.perf_counter() - t0
    X, tau = run(res.x)
    viol = max(float(np.max(np.abs(equalities(res.x)))),
               float(max(0.0, -np.min(inequalities(res.x)))))
    return ShootingResult(t=ts, x=X, tau=tau, knots=res.x, cost=cost(res.x),
                          success=bool(res.success), message=str(res.message),
                          iterations=int(res.nit), seconds=seconds, max_violation=viol)
