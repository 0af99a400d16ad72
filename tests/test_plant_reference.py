"""The FMU against the independent reference model of tests/reference_model.py."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.reference_model import Model, RK4Plant, simulate_ivp

STATE = ["theta1", "theta2", "omega1", "omega2"]
DERIVED = ["alpha1", "alpha2", "motor_current", "motor_torque", "F_x", "F_y", "F_parallel",
           "F_orthogonal", "E_kin", "E_pot", "ee_x", "ee_y", "imu1_fx", "imu1_fy", "imu1_wz",
           "imu2_fx", "imu2_fy", "imu2_wz", "E_elec", "P_elec", "I_limit"]
# the reference model has no detachment, no catching: keep the pivot on and the gripper open
START = {"theta1_0": 0.9, "theta2_0": -0.6, "omega1_0": 0.3, "omega2_0": -1.2,
         "line_slope": 0.25, "F_hold_max": 1e6}
NO_LIMIT = {"I_peak": 1e4, "I_cont": 1e4}

rng = np.random.default_rng(20260512)
SEGMENTS = rng.uniform(-0.25, 0.25, size=40)  # duty per 0.1 s: a damped, driven swing


def duty_at_step(k: int) -> float:
    return float(SEGMENTS[(k // 100) % len(SEGMENTS)])


def _fmu_run(make_plant, params, steps, fmi=3):
    p = make_plant(fmi, parameters=params)
    p.set_inputs({"motor_enable": True})
    names = STATE + DERIVED
    rows = [p.values(names).copy()]
    for k in range(steps):
        p.set_inputs({"motor_duty": duty_at_step(k)})
        p.step()
        rows.append(p.values(names).copy())
    data = np.array(rows)
    return p, {n: data[:, i] for i, n in enumerate(names)}


def _reference_run(model, steps):
    ref = RK4Plant(model, step=1e-3)
    ref.enable = True
    rows = [ref.outputs()]
    for k in range(steps):
        ref.u = duty_at_step(k)
        ref.step()
        rows.append(ref.outputs())
    return {n: np.array([r[n] for r in rows]) for n in rows[0]}


@pytest.mark.parametrize("extra", [{}, {"fv1": 0.0, "Fc2": 1.0, "omega_th": 0.05}],
                         ids=["defaults", "strong-coulomb"])
def test_fmu_matches_reference_rk4_step_by_step(make_plant, extra):
    params = dict(START, **NO_LIMIT, **extra)
    steps = 3000
    p, fmu = _fmu_run(make_plant, params, steps)
    ref = _reference_run(Model(dict(p.parameters)), steps)
    assert np.ptp(fmu["motor_torque"]) > 1.0 and np.ptp(fmu["theta2"]) > 0.5
    for name in STATE:
        np.testing.assert_allclose(fmu[name], ref[name], rtol=0, atol=1e-8, err_msg=name)
    for name in DERIVED:  # t = 0 included: outputs follow the inputs set before the step
        scale = max(1.0, np.max(np.abs(ref[name])))
        np.testing.assert_allclose(fmu[name], ref[name], rtol=0, atol=1e-7 * scale,
                                   err_msg=name)


def test_fmu_matches_adaptive_scipy_solution(make_plant):
    # viscous only: smooth right-hand side, so DOP853 at 1e-10 is the "exact" answer
    params = dict(START, **NO_LIMIT, Fc1=0.0, Fc2=0.0)
    steps = 2000
    p, fmu = _fmu_run(make_plant, params, steps)
    model = Model(dict(p.parameters))
    x = model.initial_state()
    states = [x]
    for j in range(steps // 100):  # duty constant over each 0.1 s segment
        u = duty_at_step(100 * j)
        seg = Model(dict(model.p, theta1_0=x[0], theta2_0=x[1], omega1_0=x[2], omega2_0=x[3]))
        sol = simulate_ivp(seg, 0.1, duty=lambda t, u=u: u, enable=True,
                           t_eval=np.linspace(0, 0.1, 101))
        assert sol.success
        states.extend(sol.y.T[1:])
        x = sol.y[:, -1]
    states = np.array(states)
    for i, name in enumerate(STATE):
        np.testing.assert_allclose(fmu[name], states[:, i], rtol=0, atol=2e-7, err_msg=name)


def test_fmu_matches_reference_through_the_current_limit(make_plant):
    """Peak current until the I2t budget is spent, the continuous limit, re-arming: 2.5 s."""
    # the motor winds the elbow round and round: no elbow stop here (the reference has none)
    params = dict(START, theta2_0=0.0, theta2_max=1e3)
    p = make_plant(parameters=params)
    p.set_inputs({"motor_enable": True, "motor_duty": 0.8})
    ref = RK4Plant(Model(dict(p.parameters)), step=1e-3)
    ref.enable, ref.u = True, 0.8
    m = ref.m
    names = STATE + ["motor_current", "I_limit", "E_elec"]
    got = np.empty((2500, len(names)))
    want = np.empty_like(got)
    for k in range(2500):
        p.step()
        ref.step()
        got[k] = p.values(names)
        out = ref.outputs()
        want[k] = [out[n] for n in names]
    limit = want[:, names.index("I_limit")]
    switches = np.count_nonzero(np.diff(limit))
    assert limit[0] == m.I_peak and limit[760] == m.I_cont and switches >= 3  # drop, re-arm, ...
    for j, name in enumerate(names):
        scale = max(1.0, np.max(np.abs(want[:, j])))
        np.testing.assert_allclose(got[:, j], want[:, j], rtol=0, atol=1e-8 * scale, err_msg=name)


def test_reference_model_sanity():
    """The reference model itself: M symmetric positive definite, energy-consistent."""
    m = Model({})
    for th2 in np.linspace(-math.pi, math.pi, 13):
        mm = m.mass_matrix(th2)
        assert np.allclose(mm, mm.T) and np.all(np.linalg.eigvalsh(mm) > 0)
    # skew-symmetry of Mdot - 2C (passivity) for a random state
    x = np.array([0.3, 1.1, -0.7, 2.0])
    h = 1e-7
    mdot = (m.mass_matrix(x[1] + h * x[3]) - m.mass_matrix(x[1] - h * x[3])) / (2 * h)
    n = mdot - 2 * m.coriolis_matrix(x[1], x[2], x[3])
    assert np.allclose(n, -n.T, atol=1e-6)
    # frictionless RK4 conserves energy to ~1e-10 over a second
    mf = Model({"Fc1": 0.0, "Fc2": 0.0, "fv1": 0.0, "fv2": 0.0, "theta1_0": 1.0,
                "theta2_0": 0.5})
    sim = RK4Plant(mf)
    e0 = sum(mf.energies(sim.x))
    for _ in range(1000):
        sim.step()
    assert abs(sum(mf.energies(sim.x)) - e0) < 1e-8


# the thesis's robustness study (Table 7.1: mass +-2 %, COM +-15 %, inertia +-15 %, friction
# +-30 %), plus +-10 % on the link lengths; every combination keeps lc_i < l_i
RANGES = {"m1": 0.02, "m2": 0.02, "l1": 0.1, "l2": 0.1, "lc1": 0.15, "lc2": 0.15, "I1": 0.15,
          "I2": 0.15, "Fc1": 0.3, "Fc2": 0.3, "fv1": 0.3, "fv2": 0.3}


@settings(max_examples=10, deadline=None, derandomize=True, database=None)
@given(factors=st.lists(st.floats(-1.0, 1.0), min_size=len(RANGES), max_size=len(RANGES)),
       pose=st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(-2.0, 2.0),
                      st.floats(-2.0, 2.0)),
       u=st.floats(-0.3, 0.3))
def test_fmu_matches_reference_across_parameters(fmu3_path, factors, pose, u):
    from bench.plant import Plant

    with Plant(fmu3_path) as probe:
        defaults = dict(probe.parameters)
    params = {n: defaults[n] * (1 + r * f) for (n, r), f in zip(RANGES.items(), factors)}
    params.update(NO_LIMIT, F_hold_max=1e6, theta1_0=pose[0], theta2_0=pose[1],
                  omega1_0=pose[2], omega2_0=pose[3])
    with Plant(fmu3_path, parameters=params, inputs={"motor_enable": True, "motor_duty": u}) as p:
        ref = RK4Plant(Model(dict(p.parameters)), step=1e-3)
        ref.enable, ref.u = True, u
        for _ in range(300):
            p.step()
            ref.step()
        got = p.get(STATE + ["F_orthogonal", "motor_torque"])
    want = ref.outputs()
    for name in STATE:
        assert got[name] == pytest.approx(want[name], abs=1e-8), name
    for name in ("F_orthogonal", "motor_torque"):
        assert got[name] == pytest.approx(want[name], rel=1e-7, abs=1e-7), name
