"""What the dashboard shows and where: entity paths, the time-series table, colours, and the rerun
blueprint (as data) built from them. One source for the live listener and `bench view`.

Every plotted series is one row of SERIES: (entity path, source group, signal, scale, label,
colour). Limits (current, torque, line-force capacity) are DERIVED series the listener computes
from the plant's own outputs and parameters, so a plot shows a value against the limit that
applied at that instant (the I2t current limit moves). ERROR series are the firmware's estimate
(telemetry `est_NAME`) minus the plant's NAME at the same frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

from bench.drawing import (BEAM_BLOCKED, BEAM_CLEAR, CLOSED_COLOUR, DAMPER_COLOUR,  # noqa: F401
                           HOLDING_COLOUR, JOINT_COLOUR, LINE_COLOUR, LINK_COLOUR, OPEN_COLOUR,
                           robot_bounds)

APP_ID = "brachiator-bench"
TIMELINE = "bench_time"          # seconds of bench time (a duration timeline)
DEG = 180.0 / math.pi

# -- entity paths -------------------------------------------------------------------------------
ROBOT = "robot"
LINE = f"{ROBOT}/line"
DAMPER = f"{ROBOT}/damper"
LINKS = f"{ROBOT}/links"
JOINTS = f"{ROBOT}/joints"
GRIPPER_A = f"{ROBOT}/gripper_a"
GRIPPER_B = f"{ROBOT}/gripper_b"
IR_BEAM = f"{ROBOT}/ir_beam"
STATE = "state"
FSM = f"{STATE}/firmware"
HOLD_A = f"{STATE}/gripper_a"
HOLD_B = f"{STATE}/gripper_b"
EVENTS = "events"
VERDICT = "verdict"

# -- colours (RGB): the robot's are the drawing's (bench.drawing, which the archive's scene
# uses without the dashboard) -------------------------------------------------------------------
TRUTH, ESTIMATE, REFERENCE = (31, 119, 180), (255, 127, 14), (44, 160, 44)
ACTUAL, LIMIT, OTHER = (31, 119, 180), (214, 39, 40), (148, 103, 189)


@dataclass(frozen=True)
class Series:
    """One plotted series: where it is drawn, which record signal it shows, and how."""

    path: str
    group: str            # record group (plant | sensors | actuators | telemetry) or "derived"
    signal: str           # signal in the group, or the derived series' name
    scale: float = 1.0    # display unit per SI unit (DEG for angles)
    label: str = ""
    colour: tuple = ACTUAL


SERIES: tuple[Series, ...] = (
    # angles (deg): truth, firmware estimate, reference
    Series("angles/theta1/truth", "plant", "theta1", DEG, "θ1 truth", TRUTH),
    Series("angles/theta1/estimate", "telemetry", "est_theta1", DEG, "θ1 firmware estimate", ESTIMATE),
    Series("angles/theta2/truth", "plant", "theta2", DEG, "θ2 truth", TRUTH),
    Series("angles/theta2/estimate", "telemetry", "est_theta2", DEG, "θ2 firmware estimate", ESTIMATE),
    Series("angles/theta2/reference", "telemetry", "ref_theta2", DEG, "θ2 reference", REFERENCE),
    # the firmware's estimate against the truth at the same frame (deg)
    Series("estimate_error/theta1", "error", "theta1", DEG, "θ1 estimate − truth", TRUTH),
    Series("estimate_error/theta2", "error", "theta2", DEG, "θ2 estimate − truth", ESTIMATE),
    # motor: duty (applied, firmware's), current and torque against their limits
    Series("motor/duty/applied", "actuators", "motor_duty", 1.0, "duty applied", ACTUAL),
    Series("motor/duty/firmware", "telemetry", "ctrl_duty", 1.0, "duty (firmware)", ESTIMATE),
    Series("motor/duty/limit_high", "derived", "duty_high", 1.0, "duty limit", LIMIT),
    Series("motor/duty/limit_low", "derived", "duty_low", 1.0, "duty limit", LIMIT),
    Series("motor/current/actual", "plant", "motor_current", 1.0, "current (A)", ACTUAL),
    Series("motor/current/limit_high", "derived", "current_high", 1.0, "current limit (I2t)", LIMIT),
    Series("motor/current/limit_low", "derived", "current_low", 1.0, "current limit (I2t)", LIMIT),
    Series("motor/torque/actual", "plant", "motor_torque", 1.0, "torque (N m)", ACTUAL),
    Series("motor/torque/firmware", "telemetry", "ctrl_torque", 1.0, "torque command (N m)", ESTIMATE),
    Series("motor/torque/limit_high", "derived", "torque_high", 1.0, "torque limit", LIMIT),
    Series("motor/torque/limit_low", "derived", "torque_low", 1.0, "torque limit", LIMIT),
    # line forces against the grippers' capacity (F_hold_max, 180 N)
    Series("forces/gripper_a_orthogonal", "plant", "F_orthogonal", 1.0, "gripper A across line (N)", ACTUAL),
    Series("forces/gripper_a_parallel", "plant", "F_parallel", 1.0, "gripper A along line (N)", OTHER),
    Series("forces/gripper_b_orthogonal", "plant", "FB_orthogonal", 1.0, "gripper B across line (N)", ESTIMATE),
    Series("forces/capacity_high", "derived", "capacity_high", 1.0, "capacity ±F_hold_max", LIMIT),
    Series("forces/capacity_low", "derived", "capacity_low", 1.0, "capacity ±F_hold_max", LIMIT),
    # raw sensors (counts)
    *(Series(f"sensors/imu{i}/{s}", "sensors", f"imu{i}_{s}", 1.0, f"imu{i} {s}", c)
      for i in (1, 2) for s, c in (("gx", TRUTH), ("gy", ESTIMATE), ("gz", REFERENCE),
                                    ("ax", LIMIT), ("ay", OTHER), ("az", JOINT_COLOUR))),
    Series("sensors/encoder/enc_counts", "sensors", "enc_counts", 1.0, "encoder (counts)", TRUTH),
    Series("sensors/adc/pot_adc", "sensors", "pot_adc", 1.0, "pot ADC", TRUTH),
    Series("sensors/adc/motor_current_adc", "sensors", "motor_current_adc", 1.0, "current ADC", ESTIMATE),
    Series("sensors/adc/ir_adc", "sensors", "ir_adc", 1.0, "IR ADC", LIMIT),
)

ROBOT_VIEW_NAME = "Robot (side view, m)"


def blueprint(parameters: Mapping[str, float] | None = None):
    """The dashboard's rerun blueprint. `parameters` (plant name -> value, defaults filled from
    the FMU's variable table) only sets the robot view's bounds."""
    import rerun.blueprint as rrb
    from bench.drawing import plant_parameters
    (x0, x1), (y0, y1) = robot_bounds(plant_parameters(parameters))

    def plot(origin: str, name: str, **kw):
        # no legend over the data (it hid the first 1.5 s of the angles): each view's name
        # says which colour is which
        return rrb.TimeSeriesView(origin=origin, name=name,
                                  plot_legend=rrb.PlotLegend(visible=False), **kw)

    robot = rrb.Spatial2DView(origin=ROBOT, name=ROBOT_VIEW_NAME,
                              visual_bounds=rrb.VisualBounds2D(x_range=[x0, x1], y_range=[-y1, -y0]))
    left = rrb.Vertical(
        rrb.TextDocumentView(origin=VERDICT, name="Verdict"),     # the first thing seen
        robot,
        rrb.StateTimelineView(origin=STATE, name="State machine and grippers"),
        rrb.TextLogView(origin=EVENTS, name="Events"),
        row_shares=[2, 5, 2, 2])
    middle = rrb.Vertical(
        plot("angles/theta1", "θ1 (deg): truth blue, estimate orange"),
        plot("angles/theta2", "θ2 (deg): truth blue, estimate orange, reference green"),
        plot("estimate_error", "Estimate − truth (deg): θ1 blue, θ2 orange"),
        plot("motor/duty", "Motor duty: applied blue, firmware's orange, limits red"),
    )
    right = rrb.Vertical(
        plot("motor/current", "Motor current (A), I2t limit red"),
        plot("motor/torque", "Motor torque (N m): actual blue, command orange, limit red"),
        plot("forces", "Line forces (N): A across blue, along purple, B across orange; "
                       "capacity red"),
    )
    raw = rrb.Tabs(plot("sensors/imu1", "IMU 1 (counts)"), plot("sensors/imu2", "IMU 2 (counts)"),
                   plot("sensors/encoder", "Encoder (counts)"), plot("sensors/adc", "ADCs (counts)"),
                   name="Raw sensors")
    return rrb.Blueprint(rrb.Horizontal(left, middle, right, raw, column_shares=[4, 3, 3, 3]),
                         collapse_panels=True)


# -- a scenario's limits on the plots they judge -------------------------------------------------
@dataclass(frozen=True)
class LimitLine:
    """One limit of one measurement as a level on a plot, from t0 to t1 (bench s)."""

    path: str             # entity path under the plot that shows the measurement's channel
    t0: float
    t1: float
    value: float          # in the plot's unit (the series' scale)
    label: str


LEVEL_METRICS = ("max", "min", "final", "mean", "max_abs", "settled_error", "rms_diff")


def limit_lines(measurements, duration: float) -> list[LimitLine]:
    """The limits a person can read as levels on the dashboard's plots: a max/min/final/mean
    limit on its channel; ±high for max_abs; target ± high for settled_error (from its t0); ±high
    on the estimate − truth plot for an estimate's rms_diff. Others (times, overshoot,
    oscillation, counts) are not levels of a plotted value and stay in the Verdict panel."""
    from bench.verdict.measurements import UNIT_FACTORS
    factor = {display: f for (_, display), f in UNIT_FACTORS.items()}
    plotted = {f"{s.group}.{s.signal}": s for s in SERIES if s.group not in ("derived", "error")}
    errors = {f"telemetry.est_{s.signal},plant.{s.signal}": s for s in SERIES if s.group == "error"}
    out: list[LimitLine] = []
    for m in measurements:
        if m.metric not in LEVEL_METRICS or m.equals is not None:
            continue
        s = errors.get(m.ref) if m.metric == "rms_diff" else plotted.get(m.ref)
        if s is None:
            continue
        to_plot = s.scale / factor.get(m.unit, 1.0)     # measurement unit -> SI -> plot unit
        args = list(m.args)
        if m.metric == "settled_error":
            target, t0, t1 = args[0], (args[1] if len(args) > 1 else 0.0), duration
            levels = [] if m.high is None else [("low", target * s.scale - m.high * to_plot),
                                                ("high", target * s.scale + m.high * to_plot)]
        else:
            t0 = args[0] if len(args) > 0 else 0.0
            t1 = args[1] if len(args) > 1 else duration
            if m.metric in ("max_abs", "rms_diff"):
                levels = [] if m.high is None else [("low", -m.high * to_plot),
                                                    ("high", m.high * to_plot)]
            else:
                levels = [(k, v * to_plot) for k, v in (("low", m.low), ("high", m.high))
                          if v is not None]
        origin = s.path.rsplit("/", 1)[0]
        out += [LimitLine(f"{origin}/limits/{m.name}_{k}", float(t0), float(t1), float(v),
                          f"{m.name} limit") for k, v in levels]
    return out
