"""Solve a Problem: a coarse free-time solve, then the 10 ms table grid; infeasibility named.

The coarse solve (40 intervals) finds the swing time and the catch distance from a straight-line
guess in joint space; the time is then rounded to the firmware's 10 ms tick and the swing is
re-solved with one collocation interval per tick, so the table rows are the optimiser's own nodes.
A request that cannot be met raises InfeasibleSwing naming the binding constraint(s): first the
geometric checks (can the jaw reach past the damper at all), then an elastic re-solve in which
each constraint group may be violated at a price; the groups that stay violated are reported.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from bench.errors import RunFailure, UserInputError
from bench.trajectory import collocation as co
from bench.trajectory.problem import Problem

TICK = 0.01          # s, the firmware's 100 Hz control tick = the table spacing
COARSE_N = 40
COARSE_MAX_ITER = 500  # feasible swings converge in < 400; beyond, name the binding limit
SLACK_TOL = 1e-4     # a group needing more slack than this (normalised units) is binding


class InfeasibleSwing(UserInputError):
    """The requested swing cannot satisfy its constraints; `binding` names them."""

    def __init__(self, problem: str, binding: list[str], detail: str = ""):
        self.binding = binding
        text = f"{problem}: no feasible swing: binding constraint" + \
            ("s " if len(binding) > 1 else " ") + "; ".join(binding)
        super().__init__(text + (f" ({detail})" if detail else ""))


def ik(pb: Problem, along: float, elbow_sign: int) -> tuple[float, float]:
    """(θ1, θ2) with the free jaw on the line at `along`; elbow_sign is the sign of θ2."""
    ch = pb.chain
    x, y = co._target(pb, along)
    c2 = (x * x + y * y - ch.l1 ** 2 - ch.l2 ** 2) / (2 * ch.l1 * ch.l2)
    t2 = elbow_sign * math.acos(max(-1.0, min(1.0, c2)))
    t1 = math.atan2(x, -y) - math.atan2(ch.l2 * math.sin(t2), ch.l1 + ch.l2 * math.cos(t2))
    return t1, t2


def straight_guess(pb: Problem, T: float, d: float, n: int = 41) -> co.Guess:
    """Joint angles straight from start to catch pose, torque zero."""
    q0 = pb.start_pose if pb.start_pose is not None else ik(pb, -d, -1)
    qT = ik(pb, d, pb.catch_elbow_sign)
    if pb.start_pose is not None and pb.start_pose == (0.0, 0.0):
        # swing-up from hanging still: pump, growing swings towards the catch pose
        t = np.linspace(0.0, T, n)
        s = t / T
        cycles = max(1.0, round(T / 1.6 - 0.25)) + 0.25
        th1 = qT[0] * s * np.sin(2 * np.pi * cycles * s) / np.sin(2 * np.pi * cycles)
        th2 = qT[1] * s ** 2
        x = np.vstack([th1, th2, np.gradient(th1, t), np.gradient(th2, t)])
        return co.Guess(t, x, np.zeros(n), d)
    t = np.linspace(0.0, T, n)
    s = t / T
    q = np.outer(np.asarray(q0), 1 - s) + np.outer(np.asarray(qT), s)
    w = np.outer((np.asarray(qT) - np.asarray(q0)) / T, np.ones(n))
    return co.Guess(t, np.vstack([q, w]), np.zeros(n), d)


def check_geometry(pb: Problem) -> None:
    """Catches that no swing can meet: the jaw cannot reach the line past the damper."""
    if pb.catch_distance is not None:
        d = pb.catch_distance
        if d > pb.reach:
            raise InfeasibleSwing(pb.name, [f"reach: catch distance {d:.3f} m beyond the arm's "
                                            f"{pb.reach:.3f} m (l1 + l2)"])
        poses = {"catch pose": ik(pb, d, pb.catch_elbow_sign),
                 "start pose": pb.start_pose or ik(pb, -d, -1)}
        for what, q in poses.items():
            for group, margin in co.pose_rows(pb, q).items():
                if margin < -1e-6:
                    raise InfeasibleSwing(pb.name, [f"{co.GROUPS[group]} at the {what} "
                                                    f"(d = {d:.3f} m)"])
        return
    if pb.d_min > pb.reach:
        ob = pb.obstacle
        what = (f"damper clearance: its far end at {ob.a1:.3f} m along the line + half a jaw "
                f"({0.5 * pb.jaw_opening:.3f} m) + margin {pb.limits.obstacle_margin:.3f} m "
                f"needs a catch {pb.d_min:.3f} m from the pivot, beyond the robot's reach of "
                f"{pb.reach:.3f} m (l1 + l2 = {pb.chain.l1 + pb.chain.l2:.3f} m)") if ob else \
            f"reach: minimum step {pb.d_min:.3f} m beyond the arm's {pb.reach:.3f} m"
        raise InfeasibleSwing(pb.name, [what])


def diagnose(pb: Problem, guess: co.Guess, T: float | None, failed: co.Solution) -> None:
    """Raise InfeasibleSwing naming the groups an elastic solve cannot satisfy, or RunFailure."""
    el = co.solve_nlp(pb, COARSE_N, guess, T=T, elastic=True)
    if not el.success:
        raise InfeasibleSwing(pb.name, ["start/catch poses, swing time bounds or dynamics "
                                        "(even with every limit relaxed no swing was found)"],
                              f"IPOPT: {el.status}")
    binding = [f"{co.GROUPS[k]} (violated by {v:.3g} of its scale)"
               for k, v in sorted(el.slacks.items(), key=lambda kv: -kv[1]) if v > SLACK_TOL]
    if binding:
        raise InfeasibleSwing(pb.name, binding, f"swing time {el.T:.2f} s")
    raise RunFailure(f"{pb.name}: IPOPT did not converge ({failed.status}) although a relaxed "
                     f"solve meets every limit; try a set swing time (--time)")


def solve(pb: Problem, *, tick: float = TICK, coarse_only: bool = False,
          progress=None) -> co.Solution:
    """The optimal swing on the tick grid (or the coarse grid with coarse_only); progress: a
    bench.console.Progress for IPOPT's iterations."""
    check_geometry(pb)
    d0 = pb.catch_distance if pb.catch_distance is not None else \
        0.5 * (pb.d_min + pb.reach) if math.isfinite(pb.reach) else pb.d_min
    T0 = pb.time if pb.time is not None else float(np.clip(1.4, *pb.time_bounds)) \
        if pb.start_pose != (0.0, 0.0) else 0.5 * sum(pb.time_bounds)
    guess = straight_guess(pb, T0, d0)
    coarse = co.solve_nlp(pb, COARSE_N, guess, T=pb.time, max_iter=COARSE_MAX_ITER,
                          progress=progress)
    if not coarse.success:
        diagnose(pb, guess, pb.time, coarse)
    if coarse_only:
        return coarse
    T = pb.time if pb.time is not None else max(tick, round(coarse.T / tick) * tick)
    N = int(round(T / tick))
    fine_pb = replace(pb, catch_distance=coarse.d) if pb.catch_distance is None else pb
    warm = co.Guess(coarse.t, coarse.x, coarse.tau, coarse.d)
    fine = co.solve_nlp(fine_pb, N, warm, T=N * tick, progress=progress)
    if not fine.success:
        # the rounded time can be just outside what the limits allow: say so
        diagnose(fine_pb, warm, N * tick, fine)
    return fine
