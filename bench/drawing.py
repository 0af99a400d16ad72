"""The robot's 2-D drawing from plant rows, vectorised over a block of frames: one source for the
rerun dashboard (dashboards/) and the archive's Foxglove scene (bench.record.foxglove).

Positions are the plant's (docs/plant_fmu.md: the frame of gripper A's start, y up). Rerun's 2-D
views put y downwards (image convention), so everything drawn is mirrored once here (`_screen`);
the plots keep the plant's signs.

Grippers: two jaw fingers either side of the jaw centre, across the line, their gap
jaw_opening * (1 - pos) (the plant's servo model); green open, red closed off the line, blue
holding it. The IR beam crosses gripper B's jaw `beam_height` above its centre (docs/sensors.md),
coloured from clear (green) to blocked (red) by the ADC level the firmware reads.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

# -- the robot's colours (RGB; dashboards.layout shows them under the same names) ----------------
LINK_COLOUR = (200, 90, 10)        # dark orange links: the test looks for this colour in a screenshot
JOINT_COLOUR = (40, 40, 40)
LINE_COLOUR = (90, 90, 110)
DAMPER_COLOUR = (120, 70, 160)
OPEN_COLOUR = (40, 170, 70)        # a gripper open (green) ...
CLOSED_COLOUR = (200, 40, 40)      # ... closed, not on the line (red) ...
HOLDING_COLOUR = (30, 90, 200)     # ... holding the line (blue)
BEAM_CLEAR = (60, 200, 60)
BEAM_BLOCKED = (230, 0, 0)

GEOMETRY_PARAMETERS = ("l1", "l2", "line_y", "line_slope", "jaw_opening", "d_line", "obstacle_x",
                       "obstacle_length", "obstacle_height", "F_hold_max", "k_m", "N_gear",
                       "eta_gear", "I_peak")


def plant_parameters(overrides: Mapping | None = None) -> dict[str, float]:
    """The FMU's parameter defaults (plant_fmu/variables.py, the one table) with `overrides`
    (a scenario's plant_parameters, or the Plant's effective ones) applied; numbers only."""
    from plant_fmu.variables import VARIABLES
    out = {r[0]: float(r[3]) for r in VARIABLES if r[2] == "parameter" and r[1] == "Float64"}
    for k, v in (overrides or {}).items():
        if k in out and isinstance(v, (int, float)) and not isinstance(v, bool):
            out[k] = float(v)
    return out


def robot_bounds(parameters: Mapping[str, float]) -> tuple[tuple[float, float], tuple[float, float]]:
    """x and y ranges (m) holding every pose the robot can reach and the damper."""
    reach = float(parameters["l1"]) + float(parameters["l2"])
    ox, ol = float(parameters["obstacle_x"]), float(parameters["obstacle_length"])
    line_y = float(parameters["line_y"])
    x0 = min(-reach, ox - ol / 2) - 0.15
    x1 = max(reach, ox + ol / 2) + 0.15
    return (x0, x1), (-reach - 0.15, line_y + 0.35)


def _screen(xy: np.ndarray) -> np.ndarray:
    out = np.array(xy, dtype=np.float64)
    out[..., 1] *= -1.0
    return out


def line_axes(p: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(r0 a point on the line, t along it, n its normal pointing up)."""
    phi = p["line_slope"]
    return (np.array([0.0, p["line_y"]]), np.array([np.cos(phi), np.sin(phi)]),
            np.array([-np.sin(phi), np.cos(phi)]))


def static_scene(p: Mapping[str, float], screen: bool = True) -> dict[str, np.ndarray]:
    """The line and the damper (a rectangle hanging below it), screen coordinates (plant
    coordinates with screen=False: the Foxglove scene, bench.record.foxglove)."""
    out_xy = _screen if screen else np.asarray
    r0, t, n = line_axes(p)
    (x0, x1), _ = robot_bounds(p)
    line = np.array([r0 + t * x0, r0 + t * x1])
    ox, ol, oh = p["obstacle_x"], p["obstacle_length"], p["obstacle_height"]
    out = {"line": out_xy(line)}
    if ol > 0 and oh > 0:
        corners = [r0 + t * a - n * d for a, d in ((ox - ol / 2, 0), (ox + ol / 2, 0),
                                                   (ox + ol / 2, oh), (ox - ol / 2, oh), (ox - ol / 2, 0))]
        out["damper"] = out_xy(np.array(corners))
    return out


def links(cols: Mapping[str, np.ndarray], screen: bool = True) -> np.ndarray:
    """(n, 3, 2): gripper A's joint, the elbow, gripper B's jaw centre per frame (screen, or
    plant coordinates with screen=False)."""
    pts = np.stack([np.stack([cols["gripperA_x"], cols["gripperA_y"]], -1),
                    np.stack([cols["elbow_x"], cols["elbow_y"]], -1),
                    np.stack([cols["ee_x"], cols["ee_y"]], -1)], axis=1)
    return _screen(pts) if screen else pts


def _state_colours(pos: np.ndarray, holding: np.ndarray, p_c: float) -> np.ndarray:
    col = np.where((pos >= p_c - 1e-9)[:, None], np.array(CLOSED_COLOUR), np.array(OPEN_COLOUR))
    col = np.where((holding > 0.5)[:, None], np.array(HOLDING_COLOUR), col)
    return col.astype(np.uint8)


def gripper(centre: np.ndarray, pos: np.ndarray, holding: np.ndarray,
            p: Mapping[str, float], screen: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Two fingers per frame: strips (n*2, 2, 2) and colours (n*2, 3) (screen, or plant
    coordinates with screen=False)."""
    _, t, n = line_axes(p)
    jaw = p["jaw_opening"]
    gap = jaw * (1.0 - np.clip(pos, 0.0, 1.0))
    half = 0.5 * jaw
    fingers = []
    for side in (-1.0, 1.0):
        base = centre + side * (gap / 2)[:, None] * t
        fingers.append(np.stack([base - half * n, base + half * n], axis=1))
    strips = np.stack(fingers, axis=1).reshape(-1, 2, 2)     # frame-major: f0 left, f0 right, ...
    p_c = 1.0 - p["d_line"] / jaw
    colours = np.repeat(_state_colours(pos, holding, p_c), 2, axis=0)
    return (_screen(strips) if screen else strips), colours


def jaw_centres(cols: Mapping[str, np.ndarray], p: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """(A's, B's) jaw centres, plant coordinates: B's is the end of link 2; A's lies line_y above
    A's joint across the line (docs/plant_fmu.md)."""
    _, _, n = line_axes(p)
    a = np.stack([cols["gripperA_x"], cols["gripperA_y"]], -1) + p["line_y"] * n
    b = np.stack([cols["ee_x"], cols["ee_y"]], -1)
    return a, b


def ir_beam(centre_b: np.ndarray, transmission: np.ndarray, p: Mapping[str, float],
            beam_height: float) -> tuple[np.ndarray, np.ndarray]:
    """The beam across gripper B's jaw: strips (n, 2, 2), colours (n, 3) from clear to blocked."""
    _, t, n = line_axes(p)
    mid = centre_b + beam_height * n
    half = 0.5 * p["jaw_opening"]
    strips = np.stack([mid - half * t, mid + half * t], axis=1)
    f = np.clip(transmission, 0.0, 1.0)[:, None]
    colours = (f * np.array(BEAM_CLEAR) + (1 - f) * np.array(BEAM_BLOCKED)).astype(np.uint8)
    return _screen(strips), colours
