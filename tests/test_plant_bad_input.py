"""Non-physical parameters and bad calls are refused through the FMI status, with a log message
naming the variable, and never crash the process or leave NaN in the outputs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench.plant import FmuStatusError, PlantError

OUTS = ["theta1", "theta2", "omega1", "omega2", "alpha1", "alpha2", "F_orthogonal", "E_kin"]

BAD = [
    ("m1", -1.0), ("m2", -0.5), ("l1", 0.0), ("l2", 0.0), ("lc2", -0.1), ("I1", -0.01),
    ("m1", math.nan), ("g", math.nan), ("fv1", math.inf), ("Fc2", -0.3), ("R_m", 0.0),
    ("k_m", math.nan), ("I_cont", -3.7), ("t_close", 0.0), ("theta1_0", math.nan),
    ("lc1", 2.0),  # COM beyond the link's end
]


def _assert_usable_after(p):
    """Dropping the bad value and resetting gives a working, finite plant."""
    p._overrides.clear()
    p.reset()
    p.set_parameters({"theta1_0": 0.3})
    p.reset()
    p.step(n=50)
    values = p.values(OUTS)
    assert np.all(np.isfinite(values)), dict(zip(OUTS, values))


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("name, value", BAD)
def test_non_physical_parameter_is_refused_naming_it(make_plant, fmi, name, value):
    p = make_plant(fmi)
    p.set_parameters({name: value})
    with pytest.raises(FmuStatusError) as info:
        p.reset()
    err = info.value
    assert err.status >= 2  # discard, error or fatal: not OK or warning
    assert any(name in line for line in err.log), err.log
    # the refused value was never stored: whatever can still be read is finite
    try:
        values = p.values(OUTS + [name])
    except FmuStatusError:
        pass
    else:
        assert np.all(np.isfinite(values)), dict(zip(OUTS + [name], values))
    _assert_usable_after(p)


@pytest.mark.parametrize("fmi", [2, 3])
def test_refused_in_the_constructor_too(fmu_paths, fmi):
    from bench.plant import Plant

    with pytest.raises(FmuStatusError) as info:
        Plant(fmu_paths[fmi], parameters={"m2": -2.0})
    assert any("m2" in line for line in info.value.log)


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("at_offset", [-0.5, +0.5, -1e-3])
def test_non_monotonic_or_skipped_time_is_refused(make_plant, fmi, at_offset):
    p = make_plant(fmi, parameters={"theta1_0": 0.3})
    p.step(n=1000)
    before = p.values(OUTS).copy()
    with pytest.raises(FmuStatusError) as info:
        p.step(at=p.time + at_offset)
    assert any("time" in line.lower() or "communication" in line.lower()
               for line in info.value.log), info.value.log
    with pytest.raises(PlantError, match="reset"):
        p.step()
    p.reset()
    p.step(n=1000)
    np.testing.assert_array_equal(p.values(OUTS), before)


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("dt", [0.0, -1e-3, math.nan])
def test_bad_step_size_is_refused(make_plant, fmi, dt):
    p = make_plant(fmi)
    with pytest.raises(FmuStatusError):
        p.step(dt=dt)
    _assert_usable_after(p)


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("duty", [math.nan, math.inf])
def test_non_finite_input_is_refused(make_plant, fmi, duty):
    p = make_plant(fmi)
    with pytest.raises(FmuStatusError) as info:
        p.set_inputs({"motor_duty": duty})
    assert any("motor_duty" in line for line in info.value.log), info.value.log
    # an input refused at set time leaves the state untouched: recover with a reset
    _assert_usable_after(p)


@pytest.mark.parametrize("fmi", [2, 3])
def test_out_of_range_duty_is_clamped_not_nan(make_plant, fmi):
    p = make_plant(fmi, parameters={"elbow_locked": True})
    p.set_inputs({"motor_enable": True, "motor_duty": 7.0})
    p.step(n=10)
    high = p.get(["motor_current"])["motor_current"]
    p.reset()
    p.set_inputs({"motor_enable": True, "motor_duty": 1.0})
    p.step(n=10)
    assert high == p.get(["motor_current"])["motor_current"]
