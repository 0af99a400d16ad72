"""The four manoeuvres of ROBOT.md §9 as Problems, from the plant's own parameters.

Parameter names and defaults come from the built FMU's variable table (bench.plant), overlaid by a
parameter file (bench.plant_params), so identified parameters flow into the optimiser unchanged.

- damper: phase 1 of the vibration-damper crossing. Hanging from gripper A at the origin, gripper
  B on the line at along = −d behind the damper; catch with B on the line at +d, past the damper
  (the mirror pose). d is free (≥ the damper's far end + half a jaw + margin) unless set.
- damper-phase2: the mirror phase. After the hand-over the robot hangs from B (the chain re-rooted
  as in the FMU); A swings from phase 1's catch pose, under the damper, to the line at +d beyond B.
- swing-up: recovery after a failed catch: from hanging at rest straight down to the damper catch.
- jumper: jumper-to-main phase 1 on a line sloped at `slope` (default 45°): B from −d (down the
  slope) to +d (up the slope), no obstacle.
"""

from __future__ import annotations

import math
from dataclasses import replace

from bench.errors import UserInputError
from bench.trajectory.model import USED_PARAMETERS, Chain, Motor
from bench.trajectory.names import SCENARIOS  # noqa: F401 (the names' home; re-exported)
from bench.trajectory.problem import Limits, Obstacle, Problem

JUMPER_SLOPE_DEG = 45.0


def plant_defaults() -> dict[str, float]:
    """Every parameter the optimiser reads, at the built FMU's defaults."""
    from bench.plant import default_fmu_path, read_variables

    variables = read_variables(default_fmu_path(fmi=3))
    missing = [n for n in USED_PARAMETERS if n not in variables]
    if missing:
        raise UserInputError(f"the plant FMU lacks parameter(s) {', '.join(missing)}: rebuild it")
    return {n: float(variables[n].default()) for n in USED_PARAMETERS}


def parameters(overrides: dict[str, float] | None = None) -> dict[str, float]:
    """The FMU defaults overlaid by `overrides` (e.g. a parameter file's [parameters])."""
    p = plant_defaults()
    p.update({k: float(v) for k, v in (overrides or {}).items()})
    if p["I_cont"] > p["I_peak"]:
        raise UserInputError(f"I_cont {p['I_cont']} A exceeds I_peak {p['I_peak']} A")
    if not (p["d_line"] < p["jaw_opening"]):
        raise UserInputError("d_line must be smaller than jaw_opening")
    return p


def _obstacle(p: dict, shift: float = 0.0) -> Obstacle | None:
    L, h = p["obstacle_length"], p["obstacle_height"]
    if L <= 0 or h <= 0:
        return None
    return Obstacle(p["obstacle_x"] - 0.5 * L - shift, p["obstacle_x"] + 0.5 * L - shift, h)


def build(name: str, p: dict, *, time: float | None = None, catch_distance: float | None = None,
          overshoot_speed: float = 0.1, slope_deg: float | None = None,
          limits: Limits | None = None) -> Problem:
    """The Problem for scenario `name` (damper-phase2 needs phase 1's catch: see phase2())."""
    if name not in SCENARIOS:
        raise UserInputError(f"unknown manoeuvre {name!r}: one of {', '.join(SCENARIOS)}")
    chain, motor = Chain.from_parameters(p), Motor.from_parameters(p)
    slope = p["line_slope"]
    obstacle = _obstacle(p)
    t_bounds = (0.6, 3.0)
    start = None
    if name == "jumper":
        slope = math.radians(JUMPER_SLOPE_DEG if slope_deg is None else slope_deg)
        obstacle = None
    elif slope_deg is not None:
        slope = math.radians(slope_deg)
    if name == "swing-up":
        # the recovery after a failed catch: pump up from hanging at rest and catch the line on a
        # clear span (Table 8.2's 265 N swing-up, like its jumper, has no damper in the way)
        start, t_bounds, obstacle = (0.0, 0.0), (1.5, 8.0), None
    jaw = p["jaw_opening"]
    lim = limits or Limits()
    d_min = 0.5 * (chain.l1 + chain.l2)  # a brachiation step, not a shuffle
    if obstacle is not None:
        d_min = max(d_min, obstacle.a1 + 0.5 * jaw + lim.obstacle_margin)
    return Problem(
        name=name, chain=chain, motor=motor, line_origin=(0.0, p["line_y"]), slope=slope,
        jaw_opening=jaw, d_line=p["d_line"], F_hold_max=p["F_hold_max"], obstacle=obstacle,
        start_pose=start, catch_distance=catch_distance, d_min=d_min, time=time,
        time_bounds=t_bounds, overshoot_speed=overshoot_speed, limits=lim)


def phase2(phase1: Problem, p: dict, catch_pose: tuple[float, float], d1: float, *,
           time: float | None = None) -> Problem:
    """Phase 2 hanging from B at phase 1's catch point: A from the start pose to +d1 beyond B.

    Root frame: B's jaw centre (on the line axis) at the origin; A's jaw is `line_y` across the
    line from A's joint (the FMU's convention), so A's joint must end at dist = line_y.
    """
    th1, th2 = catch_pose
    start = (_wrap(th1 + th2 + math.pi), -th2)       # the FMU's re-rooting
    ob = phase1.obstacle
    shifted = None if ob is None else Obstacle(ob.a0 - d1, ob.a1 - d1, ob.height)
    return replace(phase1, name="damper-phase2", chain=phase1.chain.rerooted(),
                   line_origin=(0.0, 0.0), jaw_offset=p["line_y"], obstacle=shifted,
                   start_pose=start, catch_distance=d1, time=time, catch_elbow_sign=1
                   if start[1] < 0 else -1)


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def effective_parameters(pb: Problem, p: dict) -> dict[str, float]:
    """The plant parameters that reproduce `pb` in the FMU (the scenario's slope and obstacle)."""
    out = dict(p)
    out["line_slope"] = pb.slope
    if pb.obstacle is None:
        out["obstacle_length"] = 0.0
    return out
