"""Measurements decide the verdict: parsing, metrics on known signals, units, junit output."""

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from bench.verdict import MeasurementError, Verdict, evaluate, parse_measurement
from bench.verdict.report import junit_text, summary_lines


class Source:
    def __init__(self, t, channels, units, scalars=None, choices=None):
        self.t, self.channels, self.units = t, channels, units
        self.scalars, self._choices = scalars or {}, choices or {}

    def channel(self, ref):
        return self.t, self.channels[ref]

    def unit(self, ref):
        if ref not in self.channels:
            raise KeyError(ref)
        return self.units.get(ref, "")

    def scalar(self, ref):
        return self.scalars[ref]

    def choices(self, ref):
        return self._choices.get(ref, {})


def first_order_step(tau=0.1, amp=0.2, t_step=0.5):
    t = np.arange(0, 3, 0.001)
    y = np.where(t < t_step, 0.0, amp * (1 - np.exp(-(t - t_step) / tau)))
    return t, y


def test_step_metrics_on_a_known_response():
    t, y = first_order_step()
    src = Source(t, {"plant.theta2": y}, {"plant.theta2": "rad"})
    ms = [parse_measurement({"name": "tc", "from": "time_constant(plant.theta2, 0.5, 0.2)", "unit": "ms",
                             "low": 95, "high": 105}),
          parse_measurement({"name": "rise", "from": "rise_time(plant.theta2, 0.5, 0.2)", "unit": "s",
                             "low": 0.21, "high": 0.23}),  # ln(9) tau = 0.2197
          parse_measurement({"name": "os", "from": "overshoot(plant.theta2, 0.5, 0.2)", "unit": "%",
                             "high": 0.01}),
          parse_measurement({"name": "err", "from": "settled_error(plant.theta2, 0.2)", "unit": "deg",
                             "high": 0.01})]
    got = evaluate(ms, src)
    assert [g.passed for g in got] == [True, True, True, True], [g.to_json() for g in got]
    assert got[0].value == pytest.approx(100, abs=1.5)
    assert got[1].value == pytest.approx(0.1 * math.log(9), abs=2e-3)


def test_limits_fail_and_units_convert():
    t = np.linspace(0, 1, 101)
    f = 50 + 80 * np.sin(np.pi * t)  # peak 130 N
    src = Source(t, {"plant.F_orthogonal": f, "plant.caught": (t > 0.8).astype(float)},
                 {"plant.F_orthogonal": "N"}, scalars={"answers.missing": 3})
    ms = [parse_measurement({"name": "peak", "from": "max(plant.F_orthogonal)", "unit": "N", "high": 120}),
          parse_measurement({"name": "caught", "from": "final(plant.caught)", "equals": True}),
          parse_measurement({"name": "catch_t", "from": "first_time(plant.caught)", "unit": "s", "high": 0.9}),
          parse_measurement({"name": "missing", "from": "answers.missing", "equals": 0})]
    got = evaluate(ms, src)
    assert got[0].value == pytest.approx(130, abs=0.1) and not got[0].passed
    assert got[1].passed and got[1].value is True
    assert got[2].passed and got[2].value == pytest.approx(0.81)
    assert not got[3].passed
    v = Verdict("damper", "sil", 0, got, bench_s=1.0)
    assert not v.passed and "peak" in v.full_reason() and "missing" in v.full_reason()


def test_never_happened_fails():
    t = np.linspace(0, 1, 11)
    src = Source(t, {"plant.caught": np.zeros(11)}, {})
    got = evaluate([parse_measurement({"name": "c", "from": "first_time(plant.caught)", "unit": "s",
                                       "high": 2})], src)
    assert not got[0].passed and "never" in got[0].note


def test_equals_state_name():
    t = np.linspace(0, 1, 11)
    src = Source(t, {"telemetry.fsm_state": np.full(11, 7.0)}, {},
                 choices={"telemetry.fsm_state": {7: "DONE", 8: "FAULT"}})
    got = evaluate([parse_measurement({"name": "s", "from": "final(telemetry.fsm_state)", "equals": "DONE"})], src)
    assert got[0].passed and got[0].value == "DONE"
    with pytest.raises(MeasurementError, match="not a value"):
        evaluate([parse_measurement({"name": "s", "from": "final(telemetry.fsm_state)", "equals": "DNOE"})], src)


@pytest.mark.parametrize("table,match", [
    ({"name": "a", "from": "mx(plant.x)", "high": 1}, "did you mean 'max'"),
    ({"name": "a", "from": "max(plant.x)"}, "needs limits"),
    ({"name": "a", "from": "max(plant.x)", "high": 1, "equals": 2}, "not both"),
    ({"name": "a", "from": "max(plant.x)", "low": 2, "high": 1}, "above high"),
    ({"name": "a", "from": "max plant.x", "high": 1}, "neither"),
    ({"name": "a", "from": "max(plant.x, abc)", "high": 1}, "not a number"),
    ({"name": "a", "form": "max(plant.x)", "high": 1}, "did you mean 'from'"),
    ({"name": "a", "from": "rise_time(plant.x, 1, 2, 3)", "high": 1}, "takes a channel"),
])
def test_bad_declarations(table, match):
    with pytest.raises(MeasurementError, match=match):
        parse_measurement(table, "measurements[3]")


def test_unit_mismatch_and_unknown_channel():
    t = np.linspace(0, 1, 11)
    src = Source(t, {"plant.F_orthogonal": t}, {"plant.F_orthogonal": "N"})
    with pytest.raises(MeasurementError, match="does not match"):
        evaluate([parse_measurement({"name": "a", "from": "max(plant.F_orthogonal)", "unit": "deg", "high": 1})], src)
    with pytest.raises(MeasurementError, match="no channel"):
        evaluate([parse_measurement({"name": "a", "from": "max(plant.nope)", "high": 1})], src)


def test_oscillation_amplitude():
    t = np.arange(0, 2, 0.001)
    y = 0.3 + 0.005 * np.sin(2 * np.pi * 10 * t)
    src = Source(t, {"plant.theta2": y}, {"plant.theta2": "rad"})
    got = evaluate([parse_measurement({"name": "o", "from": "oscillation(plant.theta2, 0.5)",
                                       "unit": "rad", "low": 0.0049, "high": 0.0051})], src)
    assert got[0].passed, got[0].value


def test_junit_has_one_case_per_measurement_and_failures():
    t = np.linspace(0, 1, 11)
    src = Source(t, {"plant.x": t}, {"plant.x": "m"})
    got = evaluate([parse_measurement({"name": "ok", "from": "max(plant.x)", "unit": "m", "high": 2}),
                    parse_measurement({"name": "bad", "from": "max(plant.x)", "unit": "m", "high": 0.5})], src)
    root = ET.fromstring(junit_text([Verdict("s", "sil", 1, got)]).split("\n", 1)[1])
    cases = root.findall(".//testcase")
    assert [c.get("name") for c in cases] == ["run", "ok", "bad"]   # the run, then each measurement
    assert [c.find("failure") is not None for c in cases] == [False, False, True]
    lost = Verdict("s", "process", 1, [], reason="firmware lost: no answer for 50 ms", run_failed=True)
    root = ET.fromstring(junit_text([lost]).split("\n", 1)[1])
    assert root.find(".//error").get("message").startswith("firmware lost")
    assert any("FAILED" in line for line in summary_lines(lost))


def test_two_channel_difference():
    t = np.linspace(0, 1, 101)
    truth = np.sin(t)
    est = truth + 0.01
    src = Source(t, {"plant.theta1": truth, "telemetry.est_theta1": est},
                 {"plant.theta1": "rad", "telemetry.est_theta1": "rad", "plant.F": "N"} )
    src.channels["plant.F"] = t
    got = evaluate([parse_measurement({"name": "e", "from": "rms_diff(telemetry.est_theta1, plant.theta1)",
                                       "unit": "deg", "high": 0.6})], src)
    assert got[0].value == pytest.approx(np.degrees(0.01)) and got[0].passed
    with pytest.raises(MeasurementError, match="different units"):
        evaluate([parse_measurement({"name": "e", "from": "rms_diff(plant.F, plant.theta1)", "high": 1})], src)
    with pytest.raises(MeasurementError, match="takes 2 channels"):
        parse_measurement({"name": "e", "from": "rms_diff(plant.F)", "high": 1})


def test_last_rise_and_gap():
    t = np.arange(0, 3, 0.01)
    held = ((t < 1.0) | (t >= 2.3)).astype(float)
    src = Source(t, {"plant.holding_b": held}, {})
    got = evaluate([parse_measurement({"name": "r", "from": "last_rise(plant.holding_b)", "unit": "s", "high": 9}),
                    parse_measurement({"name": "g", "from": "last_gap(plant.holding_b)", "unit": "s", "high": 9})], src)
    assert got[0].value == pytest.approx(2.3) and got[1].value == pytest.approx(1.3)
    src = Source(t, {"plant.holding_b": (t < 1.0).astype(float)}, {})
    got = evaluate([parse_measurement({"name": "g", "from": "last_gap(plant.holding_b)", "unit": "s", "high": 9})], src)
    assert not got[0].passed  # released, never caught: no swing time
