"""The robot's 2-D drawing from plant rows, vectorised over a block of frames.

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

from dashboards import layout as L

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
    (x0, x1), _ = L.robot_bounds(p)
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
    col = np.where((pos >= p_c - 1e-9)[:, None], np.array(L.CLOSED_COLOUR), np.array(L.OPEN_COLOUR))
    col = np.where((holding > 0.5)[:, None], np.array(L.HOLDING_COLOUR), col)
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
    colours = (f * np.array(L.BEAM_CLEAR) + (1 - f) * np.array(L.BEAM_BLOCKED)).astype(np.uint8)
    return _screen(strips), colours
