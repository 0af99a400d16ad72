"""The plant FMU's variables: the single source of truth.

`python -m plant_fmu.build` generates from this table both modelDescription.xml files (FMI 3.0 and
FMI 2.0) and the C header `plant_vars.h` (value references, the parameter/input/output structs, the
value-reference lookup table and the per-variable bounds the FMI glue checks on every set).

Each row: (name, type, causality, start, unit, bounds, description)
  type       "Float64" | "Boolean"
  causality  "parameter" | "input" | "output"   (parameters are fixed: set before initialisation)
  start      default (parameters, inputs); None for outputs
  bounds     for Float64 parameters/inputs: (lo, hi, flags) with flags a string of
             "l" = lo exclusive, "h" = hi exclusive; None = any finite value.
             NaN and Inf are always refused. Cross-variable rules (lc1 <= l1, ...) live in
             plant_fmu/c/model.c (plant_check_parameters).
Value references are the row numbers (starting at 1; 0 is `time` in FMI 3.0), so appending rows
keeps existing references stable.
"""

from __future__ import annotations

import math

POS = (0.0, math.inf, "lh")          # > 0
NONNEG = (0.0, math.inf, "h")        # >= 0
ANY = None
# Upper ends: generous physical ranges, so that no accepted combination overflows (the outputs
# are checked finite at initialisation too); NaN and Inf are always refused.
FRICTION = (0.0, 1e6, "")            # N m, N m s/rad
ANGLE = (-1e3, 1e3, "")              # rad (any pose; bounded so that sin/cos stay accurate)
RATE = (-1e3, 1e3, "")               # rad/s

# The gripper (ROBOT.md §6, thesis §4.1.2): the servo takes 133 ms (Fig 4.13) "from a fully open
# to a semi-closed position to catch onto a conductor" -- to the jaw gap of the Bull conductor,
# not the full stroke. The servo moves at one speed whatever it grips, so t_close (the full
# stroke) is that time over the fraction of the stroke it covers, 1 - d_line / jaw_opening.
JAW_OPENING, D_LINE = 0.108, 0.0386              # m (Table 4.1; §4.1.2 Bull conductor)
T_SEMI_CLOSED = 0.133                             # s, open -> closed on the conductor
T_CLOSE = T_SEMI_CLOSED / (1.0 - D_LINE / JAW_OPENING)   # s, open -> fully closed (0.207)

# The elbow's mechanical stop. The links are coplanar (the planar robot of §2.1; both grippers
# ride one conductor), so link 2 cannot fold through link 1; folding onto it, link 2 (1.0 m,
# longer than link 1) first meets gripper A at link 1's end, whose body reaches at least the
# jaw's half-opening (Table 4.1: 108 mm) from link 1's axis: |theta2| <= pi - asin(0.054/0.798).
L1 = 0.798                                         # m (Table 3.4)
THETA2_MAX = math.pi - math.asin(0.5 * JAW_OPENING / L1)   # rad (176.1 deg)

VARIABLES: list[tuple] = [
    # --- ROBOT.md §3 link parameters (Table 3.4) -------------------------------------------
    ("m1", "Float64", "parameter", 4.071, "kg", (0.0, 1e4, "l"), "mass of link 1 (pivot link)"),
    ("m2", "Float64", "parameter", 2.188, "kg", (0.0, 1e4, ""), "mass of link 2 (0 allowed with elbow_locked)"),
    ("l1", "Float64", "parameter", L1, "m", (0.0, 100.0, "l"), "length of link 1, pivot to elbow"),
    ("l2", "Float64", "parameter", 1.0, "m", (0.0, 100.0, "l"), "length of link 2, elbow to gripper B jaw centre"),
    ("lc1", "Float64", "parameter", 0.379, "m", (0.0, 100.0, "l"), "pivot to COM of link 1, in (0, l1]"),
    ("lc2", "Float64", "parameter", 0.634, "m", (0.0, 100.0, "l"), "elbow to COM of link 2, in (0, l2]"),
    ("I1", "Float64", "parameter", 0.1085, "kg.m2", (0.0, 1e4, ""), "inertia of link 1 about its COM"),
    ("I2", "Float64", "parameter", 0.1829, "kg.m2", (0.0, 1e4, ""), "inertia of link 2 about its COM"),
    ("g", "Float64", "parameter", 9.81, "m/s2", (0.0, 100.0, ""), "gravitational acceleration"),
    # --- §4 friction (Table 6.2) ---------------------------------------------------------------
    ("Fc1", "Float64", "parameter", 0.255, "N.m", FRICTION, "pivot Coulomb friction torque"),
    ("Fc2", "Float64", "parameter", 0.3, "N.m", FRICTION, "elbow Coulomb friction torque"),
    ("fv1", "Float64", "parameter", 0.15, "N.m.s/rad", FRICTION, "pivot viscous friction"),
    ("fv2", "Float64", "parameter", 0.25, "N.m.s/rad", FRICTION, "elbow viscous friction"),
    ("Fs1", "Float64", "parameter", 0.0, "N.m", FRICTION, "pivot static (stiction) torque; 0 = no stiction"),
    ("Fs2", "Float64", "parameter", 0.0, "N.m", FRICTION, "elbow static (stiction) torque; 0 = no stiction"),
    # --- §5 actuator (Table 3.5, §6.3) ----------------------------------------------------------
    ("k_m", "Float64", "parameter", 0.0277, "N.m/A", (0.0, 100.0, "l"), "motor torque constant"),
    ("R_m", "Float64", "parameter", 0.39, "Ohm", (0.0, 1e6, "l"), "motor terminal resistance"),
    ("N_gear", "Float64", "parameter", 74.0, "1", (0.0, 1e5, "l"), "gearbox ratio"),
    ("eta_gear", "Float64", "parameter", 0.72, "1", (0.0, 1.0, "l"), "gearbox efficiency, in (0, 1]"),
    ("V_supply", "Float64", "parameter", 48.0, "V", (0.0, 1e5, "l"), "supply voltage"),
    ("I_peak", "Float64", "parameter", 15.0, "A", (0.0, 1e5, "l"), "controller peak current"),
    ("I_cont", "Float64", "parameter", 3.7, "A", (0.0, 1e5, "l"), "controller continuous current (<= I_peak)"),
    # --- initial state ----------------------------------------------------------------------------
    ("theta1_0", "Float64", "parameter", 0.0, "rad", ANGLE, "initial theta1 (from the downward vertical)"),
    ("theta2_0", "Float64", "parameter", 0.0, "rad", ANGLE, "initial theta2 (elbow, relative)"),
    ("omega1_0", "Float64", "parameter", 0.0, "rad/s", RATE, "initial d(theta1)/dt"),
    ("omega2_0", "Float64", "parameter", 0.0, "rad/s", RATE, "initial d(theta2)/dt (ignored with elbow_locked)"),
    # --- line and grippers --------------------------------------------------------------------
    ("line_y", "Float64", "parameter", 0.05, "m", (-10.0, 10.0, ""), "height of the line axis above the pivot"),
    ("F_hold_max", "Float64", "parameter", 180.0, "N", (0.0, 1e9, "l"), "hold capacity of a gripper (orthogonal force)"),
    # --- extensions (docs/CONTRACTS.md) --------------------------------------------------------
    ("omega_th", "Float64", "parameter", 0.01, "rad/s", (0.0, 1e3, "l"), "friction ramp threshold speed"),
    ("line_slope", "Float64", "parameter", 0.0, "rad", (-math.pi / 2, math.pi / 2, "lh"), "line slope"),
    ("t_close", "Float64", "parameter", T_CLOSE, "s", (0.0, 1e3, "l"), "gripper servo full-stroke (open to fully closed, and back) time, both grippers; default: 133 ms open to closed on the conductor (thesis 4.1.2) / (1 - d_line/jaw_opening)"),
    ("jaw_opening", "Float64", "parameter", JAW_OPENING, "m", (0.0, 10.0, "l"), "gripper maximum jaw opening, both grippers"),
    ("obstacle_x", "Float64", "parameter", 0.9, "m", (-1e3, 1e3, ""), "obstacle centre, along the line from the pivot"),
    ("obstacle_length", "Float64", "parameter", 0.673, "m", (0.0, 1e3, ""), "obstacle length along the line (0 = none)"),
    ("obstacle_height", "Float64", "parameter", 0.099, "m", (0.0, 1e3, ""), "obstacle height below the line axis"),
    ("elbow_locked", "Boolean", "parameter", False, None, None, "hold theta2 at theta2_0 (one rigid body)"),
    ("T_ambient", "Float64", "parameter", 293.15, "K", (0.0, 1e4, "l"), "ambient temperature (for sensor models; unused by the physics)"),
    ("d_line", "Float64", "parameter", D_LINE, "m", (0.0, 10.0, "l"), "conductor diameter (< jaw_opening)"),
    ("t_peak", "Float64", "parameter", 0.75, "s", (0.0, 1e6, "l"), "time the controller sustains I_peak from cold (I2t budget)"),
    ("h_internal", "Float64", "parameter", 0.25e-3, "s", (1e-6, 0.1, ""), "internal RK4 sub-step (upper bound)"),
    # --- inputs -----------------------------------------------------------------------------------
    ("motor_duty", "Float64", "input", 0.0, "1", (-math.inf, math.inf, "lh"), "PWM duty cycle u, clamped to [-1, 1]"),
    ("motor_enable", "Boolean", "input", False, None, None, "motor controller enabled (false = freewheel)"),
    ("gripper_cmd", "Boolean", "input", False, None, None, "gripper B (end of link 2, the free gripper at start) command: true = close"),
    # --- outputs (contract) -----------------------------------------------------------------------
    ("theta1", "Float64", "output", None, "rad", None, "absolute angle of link 1 from the downward vertical"),
    ("theta2", "Float64", "output", None, "rad", None, "elbow angle of link 2 relative to link 1"),
    ("omega1", "Float64", "output", None, "rad/s", None, "d(theta1)/dt"),
    ("omega2", "Float64", "output", None, "rad/s", None, "d(theta2)/dt"),
    ("alpha1", "Float64", "output", None, "rad/s2", None, "d(omega1)/dt"),
    ("alpha2", "Float64", "output", None, "rad/s2", None, "d(omega2)/dt"),
    ("motor_current", "Float64", "output", None, "A", None, "motor current (after the controller's limit)"),
    ("motor_torque", "Float64", "output", None, "N.m", None, "motor torque at the elbow joint (after the gearbox)"),
    ("F_parallel", "Float64", "output", None, "N", None, "force of the line on gripper A (the pivot at start), along the line"),
    ("F_orthogonal", "Float64", "output", None, "N", None, "force of the line on gripper A, normal (up +)"),
    ("ee_x", "Float64", "output", None, "m", None, "gripper B x, pivot frame"),
    ("ee_y", "Float64", "output", None, "m", None, "gripper B y, pivot frame (up +)"),
    ("caught", "Boolean", "output", None, None, None, "both grippers hold the line (closed chain)"),
    ("detached", "Boolean", "output", None, None, None, "the robot has lost the line: free flight (latched)"),
    ("collided", "Boolean", "output", None, None, None, "a link or the gripper hit the line or obstacle (latched)"),
    ("E_kin", "Float64", "output", None, "J", None, "kinetic energy"),
    ("E_pot", "Float64", "output", None, "J", None, "potential energy (zero at the pivot height)"),
    ("E_elec", "Float64", "output", None, "J", None, "electrical energy drawn by the motor (integral of power)"),
    ("imu1_fx", "Float64", "output", None, "m/s2", None, "specific force at link 1 COM, along link 1"),
    ("imu1_fy", "Float64", "output", None, "m/s2", None, "specific force at link 1 COM, normal (z x x)"),
    ("imu1_wz", "Float64", "output", None, "rad/s", None, "absolute angular rate of link 1"),
    ("imu2_fx", "Float64", "output", None, "m/s2", None, "specific force at link 2 COM, along link 2"),
    ("imu2_fy", "Float64", "output", None, "m/s2", None, "specific force at link 2 COM, normal (z x x)"),
    ("imu2_wz", "Float64", "output", None, "rad/s", None, "absolute angular rate of link 2"),
    ("gripper_pos", "Float64", "output", None, "1", None, "gripper B position, 0 open .. 1 closed"),
    ("line_dist", "Float64", "output", None, "m", None, "gripper B jaw centre distance from the line axis (below +)"),
    ("line_along", "Float64", "output", None, "m", None, "gripper B jaw centre position along the line"),
    # --- outputs (extra) ------------------------------------------------------------------------
    ("stuck1", "Boolean", "output", None, None, None, "line joint of the holding gripper held by stiction"),
    ("stuck2", "Boolean", "output", None, None, None, "elbow joint held by stiction (or elbow_locked)"),
    ("F_x", "Float64", "output", None, "N", None, "force of the line on gripper A, x"),
    ("F_y", "Float64", "output", None, "N", None, "force of the line on gripper A, y"),
    ("I_limit", "Float64", "output", None, "A", None, "present current limit of the controller (I2t)"),
    ("P_elec", "Float64", "output", None, "W", None, "electrical power drawn by the motor"),
    ("gripperA_x", "Float64", "output", None, "m", None, "gripper A (end of link 1, the pivot at start) x"),
    ("gripperA_y", "Float64", "output", None, "m", None, "gripper A y (up +)"),
    ("elbow_x", "Float64", "output", None, "m", None, "elbow x, pivot frame"),
    ("elbow_y", "Float64", "output", None, "m", None, "elbow y, pivot frame"),
    ("FB_x", "Float64", "output", None, "N", None, "force of the line on gripper B, x"),
    ("FB_y", "Float64", "output", None, "N", None, "force of the line on gripper B, y"),
    ("gripperA_cmd", "Boolean", "input", True, None, None, "gripper A command: true = close (holds at start), false = open"),
    ("holding_a", "Boolean", "output", None, None, None, "gripper A holds the line"),
    ("holding_b", "Boolean", "output", None, None, None, "gripper B holds the line"),
    ("FB_parallel", "Float64", "output", None, "N", None, "force of the line on gripper B, along the line"),
    ("FB_orthogonal", "Float64", "output", None, "N", None, "force of the line on gripper B, normal (up +)"),
    ("gripperA_pos", "Float64", "output", None, "1", None, "gripper A position, 0 open .. 1 closed"),
    ("gripperA_line_dist", "Float64", "output", None, "m", None, "gripper A jaw centre distance from the line axis (below +)"),
    ("gripperA_line_along", "Float64", "output", None, "m", None, "gripper A jaw centre position along the line"),
    ("start_held", "Boolean", "parameter", False, None, None, "gripper B closed at the start holds the robot at its start pose even off the line (the start clamp, Ch. 9): the start pose is the pose at release"),
    ("mu_line", "Float64", "parameter", 0.0, "1", (0.0, 1e6, ""), "friction coefficient (static = kinetic) of a holding gripper along the line: it slides when abs(F_parallel) > mu_line abs(F_orthogonal); 0 = clamped, never slides (the thesis's pivot)"),
    ("theta2_max", "Float64", "parameter", THETA2_MAX, "rad", (0.0, 1e3, "l"), "elbow's mechanical stop: abs(theta2) <= theta2_max (default: link 2 meets gripper A folding onto link 1); >= pi: links that pass each other, no stop"),
    ("elbow_stop", "Boolean", "output", None, None, None, "the elbow rests against its mechanical stop"),
    ("sliding", "Boolean", "output", None, None, None, "the holding gripper slides along the line"),
    ("reference_solver", "Boolean", "parameter", False, None, None, "evaluate the dynamics with the general constrained solve everywhere (the reference) instead of the hanging robot's reduced fast path; both give the same trajectories to 1e-9 rad, not the same bits (docs/plant_fmu.md)"),
    ("catch_room", "Float64", "output", None, "m", None, "the line's room in the free gripper's jaw at its last close to the conductor's width: the catch radius (jaw_opening - d_line)/2 minus the jaw centre's distance from the line axis (negative: a miss by that much); before any close, the room it would have now"),
]

# Direct feedthrough: outputs that change at once when these inputs change (through the motor
# torque); every other output depends on the state only. Declared in both ModelStructures.
FEEDTHROUGH_INPUTS = ("motor_duty", "motor_enable")
FEEDTHROUGH_OUTPUTS = frozenset({
    "motor_current", "motor_torque", "P_elec", "alpha1", "alpha2",
    "F_parallel", "F_orthogonal", "F_x", "F_y", "FB_x", "FB_y", "FB_parallel", "FB_orthogonal",
    "imu1_fx", "imu1_fy", "imu2_fx", "imu2_fy",
})

UNITS = {
    # name: SI base-unit exponents
    "kg": {"kg": 1}, "m": {"m": 1}, "kg.m2": {"kg": 1, "m": 2}, "m/s2": {"m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2}, "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N.m/A": {"kg": 1, "m": 2, "s": -2, "A": -1}, "Ohm": {"kg": 1, "m": 2, "s": -3, "A": -2},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1}, "A": {"A": 1}, "s": {"s": 1}, "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1}, "rad/s2": {"rad": 1, "s": -2}, "N": {"kg": 1, "m": 1, "s": -2},
    "J": {"kg": 1, "m": 2, "s": -2}, "W": {"kg": 1, "m": 2, "s": -3}, "K": {"K": 1}, "1": {},
}

LOG_CATEGORIES = [
    ("logEvents", "stick/slip, catch, release, detach and collision events"),
    ("logStatusWarning", "warnings (e.g. duty clamped)"),
    ("logStatusError", "errors (refused values, bad calls)"),
]

MODEL_NAME = "brachiator_plant"
MODEL_IDENTIFIER = {3: "brachiator_plant", 2: "brachiator_plant_fmi2"}
DESCRIPTION = "Two-link brachiating power-line inspection robot (ROBOT.md): plant for the HIL bench"
VERSION = "0.1.0"
DEFAULT_EXPERIMENT = {"startTime": 0.0, "stopTime": 10.0, "stepSize": 1e-3}


def rows() -> list[dict]:
    """The table as dicts with their value references (1-based row numbers)."""
    seen = set()
    out = []
    names = {v[0] for v in VARIABLES}
    for n in (*FEEDTHROUGH_INPUTS, *FEEDTHROUGH_OUTPUTS):
        if n not in names:
            raise ValueError(f"feedthrough variable {n!r} is not in VARIABLES")
    for i, (name, typ, caus, start, unit, bounds, desc) in enumerate(VARIABLES, start=1):
        if name in seen:
            raise ValueError(f"duplicate variable {name!r} in plant_fmu/variables.py")
        seen.add(name)
        if unit is not None and unit not in UNITS:
            raise ValueError(f"variable {name!r}: unit {unit!r} missing from UNITS")
        out.append(dict(name=name, type=typ, causality=caus, start=start, unit=unit,
                        bounds=bounds, description=desc, vr=i))
    return out
