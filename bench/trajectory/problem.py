"""What a swing must do: the task's geometry and limits, in the frame of the root gripper.

Frame (docs/trajectory.md): the root gripper's joint at the origin, y up, θ1 of the root link from
the downward vertical, θ2 relative; the line is the axis through `line_origin` with slope φ, and a
point's `along` = (r − r0)·t, `dist` = −(r − r0)·n (positive below the line), t = (cos φ, sin φ),
n = (−sin φ, cos φ), exactly the plant's line frame. The free gripper's jaw centre is the tip of
link 2 plus `jaw_offset` across the line (0 for gripper B; the FMU puts gripper A's jaw `line_y`
across the line from A's joint).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from bench.trajectory.model import Chain, Motor


@dataclass(frozen=True)
class Obstacle:
    """A damper hanging from the line: along ∈ [a0, a1], dist ∈ [0, height] (plant's rectangle)."""

    a0: float
    a1: float
    height: float

    @property
    def length(self) -> float:
        return self.a1 - self.a0


@dataclass(frozen=True)
class Limits:
    """Which limits constrain the swing (each can be named as binding)."""

    motor_voltage: bool = True      # |u| <= 1: the torque-speed line
    peak_current: bool = True       # |I| <= I_peak
    i2t: bool = True                # the ESCON's I²t budget from cold
    hold_force: bool = True         # |F_orthogonal| <= hold_fraction x F_hold_max at the root
    hold_fraction: float = 0.95     # the plant lets go just past F_hold_max: keep a margin
    obstacle_margin: float = 0.02   # m, clearance kept from the damper's rectangle
    line_margin: float = 0.005      # m, beyond the plant's own line-contact test


@dataclass(frozen=True)
class Problem:
    """One swing: start and catch on the line at `along` = ∓d (or a given start pose)."""

    name: str
    chain: Chain
    motor: Motor
    line_origin: tuple[float, float]
    slope: float
    jaw_opening: float
    d_line: float
    F_hold_max: float
    obstacle: Obstacle | None
    jaw_offset: float = 0.0
    start_pose: tuple[float, float] | None = None   # fixed (θ1, θ2) at rest; else on the line at −d
    catch_distance: float | None = None             # fixed d; else free in [d_min, d_max]
    d_min: float = 0.3
    time: float | None = None                       # fixed swing time; else free in time_bounds
    time_bounds: tuple[float, float] = (0.6, 3.0)
    overshoot_speed: float = 0.1                    # m/s across the line at the catch
    limits: Limits = field(default_factory=Limits)
    catch_elbow_sign: int = 1                       # sign of θ2 at the catch (start: −1)
    notes: tuple[str, ...] = ()

    # --- line frame ------------------------------------------------------------------------
    @property
    def tangent(self) -> tuple[float, float]:
        return (math.cos(self.slope), math.sin(self.slope))

    @property
    def normal(self) -> tuple[float, float]:
        return (-math.sin(self.slope), math.cos(self.slope))

    def on_line(self, along: float, dist: float = 0.0) -> tuple[float, float]:
        """The point at (along, dist) of the line frame, in the root frame."""
        (tx, ty), (nx, ny) = self.tangent, self.normal
        x0, y0 = self.line_origin
        return (x0 + along * tx - dist * nx, y0 + along * ty - dist * ny)

    def tip_target(self, along: float) -> tuple[float, float]:
        """Where link 2's tip must be for the free jaw to sit on the line at `along`."""
        return self.on_line(along, self.jaw_offset)

    @property
    def capture_radius(self) -> float:
        """(jaw_opening − d_line)/2: the plant's catch window around the line axis."""
        return 0.5 * (self.jaw_opening - self.d_line)

    @property
    def reach(self) -> float:
        """Largest |along| at which link 2's tip can sit on the line (both links straight)."""
        L = self.chain.l1 + self.chain.l2
        x0, y0 = self.on_line(0.0, self.jaw_offset)
        (tx, ty) = self.tangent
        # |r0' + a t| = L  →  a² + 2 a (r0'·t) + |r0'|² − L² = 0
        b = x0 * tx + y0 * ty
        c = x0 * x0 + y0 * y0 - L * L
        disc = b * b - c
        return -abs(b) + math.sqrt(max(disc, 0.0))
