"""Stick/slip of the elbow under a motor torque: locked while the holding torque is within Fs2,
breaks away once above it, no chatter. Hanging straight down at rest (gravity has no lever arm),
the elbow's holding torque is the motor's stall torque eta N k_m u V / R."""

from __future__ import annotations

import numpy as np
import pytest

FS2 = 2.0


def stall_torque(p, u: float) -> float:
    m = p.parameters
    return m["eta_gear"] * m["N_gear"] * m["k_m"] * u * m["V_supply"] / m["R_m"]


@pytest.mark.parametrize("fraction", [0.95, 0.999])
def test_a_holding_torque_below_fs2_never_breaks_the_elbow_away(make_plant, fraction):
    p = make_plant(parameters={"Fs2": FS2, "Fs1": 5.0})
    u = fraction * FS2 / stall_torque(p, 1.0)
    run = p.simulate(2.0, outputs=["stuck2", "theta2", "motor_torque"],
                     inputs={"motor_enable": True, "motor_duty": u})
    assert np.all(run["stuck2"] == 1.0)
    assert np.all(run["theta2"] == 0.0)
    assert run["motor_torque"][-1] == pytest.approx(fraction * FS2, rel=1e-9)


def test_a_rising_torque_breaks_the_elbow_away_once_just_above_fs2(make_plant):
    p = make_plant(parameters={"Fs2": FS2, "Fs1": 5.0})
    per_duty = stall_torque(p, 1.0)
    rate = 0.004  # duty per second: the torque rises 0.73 N m/s

    run = p.simulate(4.0, outputs=["stuck2", "theta2", "omega2"],
                     inputs=lambda t, _o: {"motor_enable": True, "motor_duty": rate * t})
    stuck = run["stuck2"]
    assert stuck[0] == 1.0 and stuck[-1] == 0.0
    changes = np.flatnonzero(np.diff(stuck) != 0)
    assert changes.size == 1, f"stick/slip chatter: {changes.size} transitions"
    k = changes[0] + 1  # first sample slipping
    # the duty during step k was set at t[k-1]: its stall torque passed Fs2 there, not before
    torque_before, torque_at = per_duty * rate * run["t"][k - 2], per_duty * rate * run["t"][k - 1]
    assert torque_before <= FS2 < torque_at + 1e-12, (torque_before, torque_at)
    assert np.all(run["theta2"][:k] == 0.0) and np.all(np.diff(run["theta2"][k:]) > 0)
