"""Step-response figures are relative to the commanded step, not to where the response ended up
(issue 14): a response that stops short has no 90 % rise time, and settling past the set-point is
overshoot. A measurement names the commanded value instead of repeating it."""

import math

import numpy as np
import pytest

from bench.verdict import MeasurementError, evaluate, parse_measurement
from tests.test_verdict import Source, first_order_step

TARGET = 0.2   # rad, the commanded step of first_order_step


def step_metric(fn, y, target=TARGET, t=None, unit="s"):
    t = np.arange(0, 3, 0.001) if t is None else t
    src = Source(t, {"plant.theta2": y}, {"plant.theta2": "rad"})
    m = parse_measurement({"name": "m", "from": f"{fn}(plant.theta2, 0.5, {target!r})",
                           "unit": unit, "high": 1e9})
    return evaluate([m], src)[0]


def test_a_response_that_reaches_half_the_step_has_no_rise_time_and_fails():
    t, y = first_order_step(amp=TARGET / 2)          # settles at 50 % of the commanded step
    rise = step_metric("rise_time", y)
    assert math.isnan(rise.value) and not rise.passed  # 90 % of the step is never reached
    tc = step_metric("time_constant", y)
    assert math.isnan(tc.value) and not tc.passed      # nor 63 %


def test_step_figures_scale_with_the_commanded_step():
    # a complete first-order step: the figures of the response itself
    t, y = first_order_step(tau=0.1, amp=TARGET)
    assert step_metric("time_constant", y).value == pytest.approx(0.1, abs=2e-3)
    assert step_metric("rise_time", y).value == pytest.approx(0.1 * math.log(9), abs=2e-3)
    # the same shape stopping at 80 % of the command: 63 % of the command is reached later
    # (at 79 % of the response, -tau ln(1 - 0.632/0.8)), not at the response's own 63 %
    t, y = first_order_step(tau=0.1, amp=0.8 * TARGET)
    late = -0.1 * math.log(1 - (1 - math.exp(-1)) / 0.8)
    assert step_metric("time_constant", y).value == pytest.approx(late, abs=2e-3)


def test_settling_past_the_set_point_is_overshoot():
    # no peak at all, but it ends 10 % past the set-point: 10 % overshoot of the commanded step
    t, y = first_order_step(amp=1.1 * TARGET)
    assert step_metric("overshoot", y, unit="%").value == pytest.approx(10.0, abs=0.1)
    t, y = first_order_step(amp=TARGET)
    assert step_metric("overshoot", y, unit="%").value == pytest.approx(0.0, abs=0.1)


def test_step_metrics_need_the_commanded_value():
    with pytest.raises(MeasurementError, match=r"takes a channel and 2 number\(s\) \(t_step, target\)"):
        parse_measurement({"name": "r", "from": "rise_time(plant.theta2, 0.1)", "high": 1})


def test_an_argument_may_name_a_scenario_value():
    values = {"firmware": {"set_point": TARGET, "mode": "position", "config": {"x": 1.0}}}
    m = parse_measurement({"name": "e", "from": "settled_error(plant.theta2, firmware.set_point)",
                           "unit": "deg", "high": 1}, values=values)
    assert m.args == (TARGET,)
    t, y = first_order_step(amp=TARGET)
    got = evaluate([m], Source(t, {"plant.theta2": y}, {"plant.theta2": "rad"}))[0]
    assert got.value < 0.01 and got.passed
    deep = parse_measurement({"name": "e", "from": "settled_error(plant.theta2, firmware.config.x)",
                              "high": 1}, values=values)
    assert deep.args == (1.0,)


@pytest.mark.parametrize("source,values,match", [
    ("settled_error(plant.theta2, firmware.set_point)", None, "only a scenario"),
    ("settled_error(plant.theta2, firmware.set_point)", {"firmware": {}}, "not set in this scenario"),
    ("settled_error(plant.theta2, firmware.mode)", {"firmware": {"mode": "position"}}, "not a number"),
    ("settled_error(plant.theta2, plant.elbow_locked)", {"plant": {"elbow_locked": True}}, "not a number"),
    ("settled_error(plant.theta2, set_point)", {}, "not a number or a scenario value"),
])
def test_a_named_value_that_is_no_number_of_the_scenario_is_refused(source, values, match):
    with pytest.raises(MeasurementError, match=match):
        parse_measurement({"name": "e", "from": source, "high": 1}, "measurements[2]", values)
