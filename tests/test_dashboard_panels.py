"""What a person looking at the dashboard needs first: the verdict at the top, no legend over the
data, the firmware's estimate against the truth, and the plant's own events (catch, miss,
collision) in the Events panel at their bench time."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import dashboards
from dashboards import layout as L
from dashboards.listener import plant_events
from tests.test_dashboard import read_series


@pytest.fixture(scope="module")
def damper_rrd(tmp_path_factory):
    from bench.run import run_scenario
    from bench.scenario.builtin import load_scenario
    run = tmp_path_factory.mktemp("damper") / "run"
    run_scenario(load_scenario("damper"), "sil", run)
    return run, dashboards.log_run(run, run.parent / "again.rrd")


def test_the_verdict_comes_first_and_no_legend_covers_the_data():
    bp = L.blueprint()
    first_column = bp.root_container.contents[0]
    assert first_column.contents[0].origin == L.VERDICT
    views = []

    def walk(c):
        for x in getattr(c, "contents", None) or ():
            if hasattr(x, "properties") and type(x).__name__ == "TimeSeriesView":
                views.append(x)
            else:
                walk(x)
    walk(bp.root_container)
    assert len(views) >= 8
    for v in views:
        assert "visible=[False]" in repr(v.properties.get("PlotLegend")), v.name


def test_estimate_minus_truth_is_plotted_at_every_telemetry_frame(damper_rrd):
    from bench.record import load_run
    run, rrd = damper_rrd
    rec = load_run(run)
    series = read_series(rrd)
    for name in ("theta1", "theta2"):
        t_tel, est = rec.channel(f"telemetry.est_{name}")
        t_pl, truth = rec.channel(f"plant.{name}")
        want = (est - np.interp(t_tel, t_pl, truth)) * 180 / math.pi
        t, v = series[f"estimate_error/{name}"]
        assert len(t) == len(t_tel) > 300
        np.testing.assert_allclose([x[0] for x in v], want, atol=1e-9)
        assert 0 < np.max(np.abs(want)) < 5.0        # an estimate, not the angle itself


def test_the_plants_events_are_in_the_events_panel_at_their_time(damper_rrd):
    run, rrd = damper_rrd
    verdict = json.loads((run / "verdict.json").read_text())
    wanted = plant_events(verdict["plant_events"])
    assert any(text.startswith("catch: the jaw closes on the line") for _, text in wanted)
    t, texts = read_series(rrd)[L.EVENTS]
    shown = [(ti, x[0]) for ti, x in zip(t, texts) if str(x[0]).startswith("plant: ")]
    assert [s for _, s in shown] == [f"plant: {text}" for _, text in wanted]
    np.testing.assert_allclose([ti for ti, _ in shown], [tw for tw, _ in wanted], atol=1e-9)


def test_plant_event_lines_are_parsed_by_their_time():
    assert plant_events(["t=2.343250 s: catch: the jaw closes", "no time here",
                         "t=x s: bad"]) == [(2.34325, "catch: the jaw closes")]


def test_a_scenarios_limits_are_drawn_on_the_plots_they_judge(tmp_path):
    """position-step-10's steady-state error (≤ 0.2° about the 10° set-point, from 2 s) is a band
    on the θ2 plot; the damper's force limit a pair of levels on the forces plot; free-release's
    estimate rms a band on the estimate − truth plot. Times and percentages are not levels."""
    from bench.scenario.builtin import load_scenario
    from dashboards.layout import limit_lines
    step = {ln.path: ln for ln in limit_lines(load_scenario("position-step-10").measurements, 3.0)}
    lo, hi = (step[f"angles/theta2/limits/steady_state_error_{k}"] for k in ("low", "high"))
    assert (lo.value, hi.value) == pytest.approx((9.8, 10.2), abs=1e-9)
    assert (hi.t0, hi.t1) == (2.0, 3.0)
    assert not any("time_constant" in p or "overshoot" in p for p in step)
    damper = {ln.path: ln.value for ln in limit_lines(load_scenario("damper").measurements, 4.0)}
    assert damper == {"forces/limits/peak_orthogonal_force_low": -180.0,
                      "forces/limits/peak_orthogonal_force_high": 180.0}
    free = {ln.path: ln for ln in limit_lines(load_scenario("free-release").measurements, 5.0)}
    band = free["estimate_error/limits/theta1_estimate_rms_high"]
    assert band.value == pytest.approx(0.5) and band.t0 == 0.5
    # and in a run's .rrd (bench view's, from the run folder) as two-point series
    from bench.run import run_scenario
    run = tmp_path / "run"
    run_scenario(load_scenario("position-step-10", ["scenario.duration=3.0"]), "sil", run)
    series = read_series(dashboards.log_run(run, tmp_path / "v.rrd"))
    t, v = series["angles/theta2/limits/steady_state_error_high"]
    np.testing.assert_allclose(t, [2.0, 3.0])
    np.testing.assert_allclose([x[0] for x in v], [10.2, 10.2])
