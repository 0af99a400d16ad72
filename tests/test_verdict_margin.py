"""Every measurement reports its margin: the signed distance to its nearest limit, in its unit
(positive inside, negative outside), in verdict.json, in JUnit and in `bench run`'s summary."""

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from bench.verdict import Verdict, evaluate, parse_measurement
from bench.verdict.report import junit_text, summary_lines
from tests.test_verdict import Source

T = np.linspace(0.0, 1.0, 11)


def measured(table, values, unit="N", scalars=None, choices=None):
    src = Source(T, {"plant.x": np.asarray(values, dtype=float)}, {"plant.x": unit},
                 scalars=scalars, choices=choices)
    return evaluate([parse_measurement(table)], src)[0]


@pytest.mark.parametrize("peak,low,high,margin", [
    (130.0, None, 180.0, 50.0),      # inside, below its only limit
    (179.9, None, 180.0, 0.1),       # a pass by a hair shows as one
    (200.0, None, 180.0, -20.0),     # outside: negative
    (130.0, 100.0, 180.0, 30.0),     # two limits: the nearer one
    (90.0, 100.0, 180.0, -10.0),     # below the low limit
    (180.0, None, 180.0, 0.0),       # on the limit (inclusive): passes with margin 0
])
def test_margin_is_signed_distance_to_the_nearest_limit(peak, low, high, margin):
    table = {"name": "peak", "from": "max(plant.x)", "unit": "N", "high": high}
    if low is not None:
        table["low"] = low
    got = measured(table, np.full(len(T), peak))
    assert got.margin == pytest.approx(margin)
    assert got.passed == (margin >= 0)


def test_margin_is_in_the_measurement_s_unit():
    # 0.1 rad against a 10° limit: the margin is in degrees, like the value and the limits
    got = measured({"name": "a", "from": "max(plant.x)", "unit": "deg", "high": 10.0},
                   np.full(len(T), 0.1), unit="rad")
    assert got.margin == pytest.approx(10.0 - math.degrees(0.1))


def test_margin_sign_agrees_with_the_verdict_across_values():
    # the invariant a campaign relies on: margin >= 0 exactly when the measurement passes
    for peak in np.linspace(50.0, 250.0, 41):
        got = measured({"name": "p", "from": "max(plant.x)", "unit": "N", "low": 100.0,
                        "high": 180.0}, np.full(len(T), peak))
        assert (got.margin >= 0) == got.passed, (peak, got.margin)


def test_equals_margin_is_zero_when_it_holds_and_negative_when_not():
    assert measured({"name": "m", "from": "answers.missing", "equals": 0}, T,
                    scalars={"answers.missing": 0.0}).margin == 0.0
    missing = measured({"name": "m", "from": "answers.missing", "equals": 0}, T,
                       scalars={"answers.missing": 3.0})
    assert not missing.passed and missing.margin == -3.0      # a number: how far from it
    flag = measured({"name": "c", "from": "final(plant.x)", "equals": True}, np.zeros(len(T)))
    assert not flag.passed and flag.margin == -1.0            # true/false: no distance, -1
    state = measured({"name": "s", "from": "final(plant.x)", "equals": "DONE"},
                     np.full(len(T), 8.0), unit="", choices={"plant.x": {7: "DONE", 8: "FAULT"}})
    assert not state.passed and state.margin == -1.0


def test_no_value_has_margin_minus_inf_and_null_in_json():
    got = measured({"name": "t", "from": "first_time(plant.x)", "unit": "s", "high": 2.0},
                   np.zeros(len(T)), unit="")
    assert not got.passed and got.margin == -math.inf
    assert got.to_json()["margin"] is None


def test_margin_in_verdict_json_junit_and_summary():
    ok = measured({"name": "peak", "from": "max(plant.x)", "unit": "N", "high": 180.0},
                  np.full(len(T), 179.9))
    bad = measured({"name": "low", "from": "min(plant.x)", "unit": "N", "low": 200.0},
                   np.full(len(T), 179.9))
    v = Verdict("damper", "sil", 0, [ok, bad])
    assert [m["margin"] for m in v.to_json()["measurements"]] == pytest.approx([0.1, -20.1])
    root = ET.fromstring(junit_text([v]).split("\n", 1)[1])
    cases = {c.get("name"): c for c in root.findall(".//testcase")}
    assert "margin +0.1" in cases["peak"].find("system-out").text
    assert "margin -20.1" in cases["low"].find("failure").get("message")
    lines = summary_lines(v)
    assert any("peak" in line and "+0.1" in line for line in lines)
    assert any("low" in line and "-20.1" in line for line in lines)
