"""The robust brachiation law (ctrl_mode 1, docs/firmware.md "The robust controller"): its
time-varying LQR against an independent design in numpy, and the damper swing at Table 7.1's
single extremes, all caught, where the thesis's law (ctrl_mode 0) misses some."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench.firmware import FirmwareCore, FirmwareError
from bench.run import run_scenario
from bench.scenario.builtin import load_scenario
from tests.test_firmware_brachiator_plant import P, mass_h

pytestmark = pytest.mark.timeout(900)


def _pfl_accel1(x, v):
    """theta1'' when theta2'' = v, from ROBOT.md §2 (viscous friction only, as the PFL)."""
    m, h = mass_h(P, x, coulomb=False)
    return -(m[0, 1] * v + h[0]) / m[0, 0]


def reference_gains(table, q, r, qf_height):
    """Discrete TVLQR along the table, in double precision: the PFL'd robot (state theta1,
    theta2, omega1, omega2; input theta2''), linearised by central differences, each interval
    discretised to second order, the Riccati recursion from the terminal cost back."""
    t, n = table["t"], len(table["t"])
    xs = np.stack([table["theta1"], table["theta2"], table["omega1"], table["omega2"]], axis=1)
    Q = np.diag(q)
    th1, th12 = xs[-1, 0], xs[-1, 0] + xs[-1, 1]
    dy = np.array([P["l1"] * math.sin(th1) + P["l2"] * math.sin(th12), P["l2"] * math.sin(th12),
                   0.0, 0.0])
    S = Q + qf_height * np.outer(dy, dy)
    K = np.zeros((n, 4))
    for k in range(n - 2, -1, -1):
        dt = t[k + 1] - t[k]
        v = (xs[k + 1, 3] - xs[k, 3]) / dt
        A = np.zeros((4, 4))
        A[0, 2] = A[1, 3] = 1.0
        for j, step in enumerate((1e-6, 1e-6, 1e-6, 1e-6)):
            e = np.zeros(4)
            e[j] = step
            A[2, j] = (_pfl_accel1(xs[k] + e, v) - _pfl_accel1(xs[k] - e, v)) / (2 * step)
        B = np.array([0.0, 0.0, _pfl_accel1(xs[k], v + 1.0) - _pfl_accel1(xs[k], v), 1.0])
        Ad = np.eye(4) + A * dt + A @ A * dt * dt / 2
        Bd = B * dt + A @ B * dt * dt / 2
        g = r + Bd @ S @ Bd
        K[k] = (Bd @ S @ Ad) / g
        S = Q + Ad.T @ S @ Ad - np.outer(Ad.T @ S @ Bd, Bd @ S @ Ad) / g
        S = 0.5 * (S + S.T)
    K[-1] = K[-2]
    return K


def test_lqr_gains_are_the_discrete_riccati_solution():
    core = FirmwareCore()
    cfg = core.config
    got = core.lqr_gains()
    want = reference_gains(core.trajectory(), [cfg["lqr_q_theta1"], cfg["lqr_q_theta2"],
                                               cfg["lqr_q_omega1"], cfg["lqr_q_omega2"]],
                           cfg["lqr_r"], cfg["lqr_qf_height"])
    scale = np.max(np.abs(want), axis=0)      # per state: float32 and 1e-3 differences
    worst = np.max(np.abs(got - want) / scale, axis=0)
    assert np.all(worst < 5e-3), f"largest gain error per state, of its scale: {worst}"
    assert np.all(np.abs(want[:, 1]) > 100)   # a stiff theta2 loop all along, ...
    assert np.abs(want[-1, 0]) > 5 * np.median(np.abs(want[:, 0]))  # ... theta1 matters at the end


def test_an_unusable_design_is_refused_at_start():
    """Weights the Riccati recursion overflows with latch FAULT control at START, motor off
    (never a silent fall-back to another law)."""
    from bench.firmware.core import load_library
    from tests.test_firmware_brachiator import start_pose_driver

    bad = {"lqr_r": 1e-30, "lqr_qf_height": 1e30}
    with pytest.raises(FirmwareError):
        FirmwareCore(**bad).lqr_gains()
    d = start_pose_driver(load_library(), init_frames=2, **bad)
    d.until("WAIT_SWITCH")
    d.control("START", start_mode=0)
    assert d.step() == "FAULT" and d.core.status()["fault_name"] == "control"
    assert d.act["motor_enable"] == 0
    good = start_pose_driver(load_library(), init_frames=2)
    good.until("WAIT_SWITCH")
    good.control("START", start_mode=0)
    assert good.step() == "DELAY"


# --- the damper at Table 7.1's extremes ----------------------------------------------------------

START = {"theta1": -1.0457502206550155, "theta2": -0.9918112379244101}
EXTREMES = {  # the single extremes and a few more
    "COM +15%": ["plant.lc1=0.43585", "plant.lc2=0.7291"],
    "COM -15%": ["plant.lc1=0.32215", "plant.lc2=0.5389"],
    "friction +30%": ["plant.Fc1=0.3315", "plant.Fc2=0.39", "plant.fv1=0.195", "plant.fv2=0.325"],
    "friction -30%": ["plant.Fc1=0.1785", "plant.Fc2=0.21", "plant.fv1=0.105", "plant.fv2=0.175"],
    "start 1 deg off": [f"start.theta1={START['theta1'] + math.radians(1.0)!r}"],
    "start 5 deg lower": [f"start.theta1={START['theta1'] + math.radians(5.0)!r}",
                          f"start.theta2={START['theta2'] + math.radians(5.0)!r}"],
    "inertia -15%, mass +2%": ["plant.I1=0.092225", "plant.I2=0.155465", "plant.m1=4.15242",
                               "plant.m2=2.23176"],
}


def _run(sets, law, tmp_path, name):
    scn = load_scenario("damper", [*sets, f"firmware.config.ctrl_mode={law}"])
    return run_scenario(scn, "sil", tmp_path / name, record=False)


@pytest.mark.parametrize("case", list(EXTREMES))
def test_the_robust_law_catches_at_table_7_1_extremes(case, tmp_path):
    v = _run(EXTREMES[case], 1, tmp_path, "robust")
    assert v.passed, (case, v.full_reason())


def test_the_thesis_law_misses_some_of_the_same_extremes(tmp_path):
    """The comparison's other side, on the same scenario: eq 7.19 on theta2 alone, with the
    same catch timing, misses the line at some of these extremes (the robust law at none)."""
    failed = [case for case in EXTREMES
              if not _run(EXTREMES[case], 0, tmp_path, case.replace(" ", "_")).passed]
    assert len(failed) >= 2, failed
