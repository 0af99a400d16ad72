"""Pendulum release: simulated on the plant with the pot model (quantisation + noise, fixed seeds),
the friction estimates recover the truth within their reported uncertainty, and the model choice
shows in the fit the way it does in the thesis (Table 6.1)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from bench.cli import main
from bench import plant_params as params_file
from bench.sysid import pendulum_release as pr
from bench.sysid import sensing


@pytest.fixture(scope="module")
def coulomb_release(tmp_path_factory, fmu_paths):
    out = tmp_path_factory.mktemp("release_cv")
    truth = {"Fc1": 0.14, "fv1": 0.035}          # not the defaults the fit could lean on
    info = pr.simulate(out, seed=11, theta0_deg=35.0, duration=10.0, truth=truth)
    log = pr.read(info["log"])
    doc = pr.estimate(log, n_starts=2, seed=0, out_dir=out / "est")
    return truth, info, doc, out


def test_coulomb_viscous_recovers_truth_within_uncertainty(coulomb_release):
    truth, _, doc, _ = coulomb_release
    cv = doc["coulomb_viscous"]
    # σ is bounded: the residuals sit at the pot's noise, so σ cannot be inflated by a misfit
    assert cv["fit"]["residual_std"] == pytest.approx(1.0, abs=0.2)
    starts = cv["fit"]["starts"]
    names = cv["fit"]["correlation"]["names"]
    for short, name in (("Fc", "Fc1"), ("fv", "fv1")):
        est, se = cv[short], cv[f"{short}_stderr"]
        assert se > 0
        assert abs(est - truth[name]) < 3 * se, (short, est, se, truth[name])
        assert se < 0.05 * truth[name], (short, se)
        # every start is far from the truth: the fit moved there
        for st in starts:
            assert abs(st["start"][names.index(name)] - truth[name]) > 10 * se, (name, st)
    assert doc["simulator"] == "plant FMU"
    assert pr.EXPERIMENT.quality(doc) == []


def test_residuals_are_at_the_sensor_noise(coulomb_release):
    _, _, doc, _ = coulomb_release
    cv = doc["coulomb_viscous"]
    noise_deg = math.degrees(sensing.pot_sigma_rad())
    assert cv["rms_deg"] < 1.3 * noise_deg
    assert cv["fit"]["residual_std"] == pytest.approx(1.0, abs=0.2)   # residuals in units of σ
    assert cv["fit_percent"] > 99.0
    assert cv["validation"]["kind"] == "second half"
    assert cv["validation"]["rms_deg"] < 2 * noise_deg


def test_coulomb_viscous_beats_viscous_only_like_the_thesis(coulomb_release):
    _, _, doc, _ = coulomb_release
    cv, vo = doc["coulomb_viscous"], doc["viscous_only"]
    assert doc["rms_ratio_viscous_over_coulomb"] >= 2.0
    assert vo["rms_deg"] / cv["rms_deg"] == pytest.approx(doc["rms_ratio_viscous_over_coulomb"])
    # the viscous-only model cannot predict the held-out half either
    assert vo["validation"]["rms_deg"] > 2 * cv["validation"]["rms_deg"]


def test_outputs_written_and_parameters_flow_back(coulomb_release, make_plant):
    _, info, doc, out = coulomb_release
    est = out / "est"
    for f in ("estimates.json", "report.md", "params.toml", "release_fit.png"):
        assert (est / f).stat().st_size > 0, f
    loaded = params_file.load(est / "params.toml")
    assert loaded == pytest.approx({"Fc1": doc["coulomb_viscous"]["Fc"],
                                    "fv1": doc["coulomb_viscous"]["fv"]})
    # the file is what the plant takes: the identified single link decays like the truth
    base = pr.single_link_parameters()
    base.update(theta1_0=math.radians(35.0), omega1_0=0.0)
    runs = {}
    for label, fric in (("identified", loaded), ("truth", info["truth"]), ("default", {})):
        plant = make_plant(step=0.01, parameters={**base, **fric})
        runs[label] = plant.simulate(10.0, outputs=["theta1"])["theta1"]
    assert np.max(np.abs(runs["identified"] - runs["truth"])) < math.radians(0.1)
    # (Table 6.1 friction, the experiment's default, is off by much more)
    assert np.max(np.abs(runs["default"] - runs["truth"])) > math.radians(0.5)


def test_friction_recovered_from_a_plant_with_stiction_the_fit_does_not_model(tmp_path, fmu_paths):
    """Model error, not self-consistency: the log comes from the plant with pivot stiction
    (Fs1 0.3 N m holds the link off centre at the end) and the FMU's fine 0.25 ms sub-step; the
    fit's model has no stiction and a 4 ms sub-step. The friction still comes out within a few
    percent, the residuals show the model error (coloured), and the widened σ covers the truth."""
    truth = {"Fc1": 0.14, "fv1": 0.035}
    info = pr.simulate(tmp_path, seed=14, theta0_deg=20.0, duration=16.0, truth=truth,
                       link={"Fs1": 0.3})
    log = pr.read(info["log"])
    doc = pr.estimate(log, n_starts=1)
    cv = doc["coulomb_viscous"]
    fit = cv["fit"]
    assert abs(cv["Fc"] - truth["Fc1"]) < 0.03 * truth["Fc1"]
    assert abs(cv["fv"] - truth["fv1"]) < 0.10 * truth["fv1"]
    assert fit["residual_lag1_autocorrelation"] > 0.3          # the model error shows
    assert fit["residual_std"] > 1.3
    for name, short in (("Fc1", "Fc"), ("fv1", "fv")):
        assert abs(cv[short] - truth[name]) < 3 * fit["stderr_ar1"][name]
        assert fit["stderr_ar1"][name] > 1.5 * cv[f"{short}_stderr"]
    assert doc["rms_ratio_viscous_over_coulomb"] > 3.0
    assert pr.EXPERIMENT.quality(doc) == []


def test_viscous_truth_gives_no_coulomb_and_no_margin(tmp_path, fmu_paths):
    """The ratio is earned, not built in: with purely viscous truth the two fits tie."""
    info = pr.simulate(tmp_path, seed=12, theta0_deg=30.0, duration=8.0,
                       truth={"Fc1": 0.0, "fv1": 0.1})
    doc = pr.estimate(pr.read(info["log"]), n_starts=1)
    cv, vo = doc["coulomb_viscous"], doc["viscous_only"]
    assert abs(cv["Fc"]) < max(3 * cv["Fc_stderr"], 2e-3)
    assert abs(vo["fv"] - 0.1) < 3 * vo["fv_stderr"]
    assert doc["rms_ratio_viscous_over_coulomb"] < 1.2


def test_cli_on_a_plain_t_theta1_csv(tmp_path, fmu_paths, capsys):
    """`bench sysid pendulum-release --log FILE.csv --json OUT.json` on just t,theta1 at 100 Hz,
    validated against a second release."""
    assert main(["sysid", "pendulum-release", "simulate", "--out", str(tmp_path), "--seed", "21",
                 "--duration", "8", "--hold", "0", "--truth", "Fc1=0.09", "--truth", "fv1=0.06"]) == 0
    pr.simulate(tmp_path, seed=22, theta0_deg=20.0, duration=6.0, name="second",
                truth={"Fc1": 0.09, "fv1": 0.06})
    header = (tmp_path / "release.csv").read_text().splitlines()
    plain = tmp_path / "plain.csv"
    plain.write_text("\n".join(line for line in header if not line.startswith("#")) + "\n")
    assert plain.read_text().startswith("t,theta1\n")
    out_json = tmp_path / "OUT.json"
    code = main(["sysid", "pendulum-release", "--log", str(plain), "--json-out", str(out_json),
                 "--validate", str(tmp_path / "second.csv"), "--starts", "1", "--quiet"])
    assert code == 0
    doc = json.loads(out_json.read_text())
    cv, vo = doc["coulomb_viscous"], doc["viscous_only"]
    assert {"Fc", "fv", "rms_deg", "Fc_stderr", "fv_stderr", "fit_percent"} <= set(cv)
    assert {"fv", "rms_deg", "fv_stderr", "fit_percent"} <= set(vo)
    assert abs(cv["Fc"] - 0.09) < 3 * cv["Fc_stderr"]
    assert abs(cv["fv"] - 0.06) < 3 * cv["fv_stderr"]
    assert cv["validation"]["kind"] == "second log"
    assert cv["validation"]["rms_deg"] < 2 * math.degrees(sensing.pot_sigma_rad())
    printed = capsys.readouterr().out
    assert "Coulomb + viscous" in printed and "viscous only" in printed


def test_pot_zero_offset_is_fitted_not_absorbed_by_friction(tmp_path, fmu_paths):
    """A pot whose zero is 2° off (a real calibration error) still gives the true friction."""
    info = pr.simulate(tmp_path, seed=13, theta0_deg=30.0, duration=8.0,
                       truth={"Fc1": 0.12, "fv1": 0.04})
    log = pr.read(info["log"])
    log.channels["theta1"] = log["theta1"] + math.radians(2.0)
    doc = pr.estimate(log, n_starts=1)
    cv = doc["coulomb_viscous"]
    assert abs(cv["theta1_offset_deg"] - 2.0) < 3 * math.degrees(cv["theta1_offset_stderr"])
    assert abs(cv["Fc"] - 0.12) < 3 * cv["Fc_stderr"]
    assert abs(cv["fv"] - 0.04) < 3 * cv["fv_stderr"]
    assert cv["rms_deg"] < 1.3 * math.degrees(sensing.pot_sigma_rad())


def test_settling_time():
    t = np.arange(0, 20, 0.01)
    decaying = math.radians(10) * np.exp(-t / 2) * np.cos(4.7 * t)
    st = pr.settling_time(t, decaying)
    # |10° e^(-t/2)| falls under 0.5° at t = 2 ln 20 ≈ 6.0 s (the last peak before it a bit earlier)
    assert 5.0 < st <= 6.0
    assert pr.settling_time(t, math.radians(5) * np.cos(4.7 * t)) is None
    assert pr.settling_time(t, np.zeros_like(t)) == 0.0
