"""Double-pendulum release, motor step and current limits: estimates from simulated bench logs
(plant + pot/encoder/current-monitor models, fixed seeds) recover the truth within their
reported uncertainty."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from bench.cli import main
from bench.sysid import current_limits, double_pendulum, motor_step
from bench import plant_params as params_file
from bench.sysid.errors import SysidError


def within(est: dict, truth: dict, names, k: float = 3.0, rel: float = 0.05,
           fit: dict | None = None) -> None:
    """Each estimate within k σ of the truth, σ < rel of the value; with ``fit`` (the estimator's
    block) σ is also shown not to be inflated by a misfit: residuals at the sensors' noise."""
    if fit is not None:
        assert fit["residual_std"] == pytest.approx(1.0, abs=0.2)
    for n in names:
        v, se = est[n]["value"], est[n]["stderr"]
        assert se > 0, n
        assert abs(v - truth[n]) < k * se, (n, v, se, truth[n])
        assert se < rel * abs(truth[n]), (n, se)


def test_double_pendulum_recovers_four_frictions(tmp_path, fmu_paths):
    truth = {"Fc1": 0.2, "fv1": 0.12, "Fc2": 0.36, "fv2": 0.2}   # fit starts from Table 6.2
    info = double_pendulum.simulate(tmp_path, seed=31, theta1_deg=25.0, theta2_deg=40.0,
                                    duration=6.0, truth=truth)
    log = double_pendulum.read(info["log"])
    assert log.columns_used == {"theta1": "pot_adc", "theta2": "enc_counts"}
    doc = double_pendulum.estimate(log, n_starts=1, out_dir=tmp_path / "est")
    within(doc["estimates"], truth, double_pendulum.FRICTION, fit=doc["fit"]["fit"])
    start = doc["fit"]["fit"]["starts"][0]["start"]
    for i, k in enumerate(double_pendulum.FRICTION):       # started from Table 6.2, not the truth
        assert abs(start[i] - truth[k]) > 10 * doc["estimates"][k]["stderr"], k
    assert doc["fit"]["metrics"]["theta1"]["rms_deg"] < 0.15
    assert doc["fit"]["metrics"]["theta2"]["rms_deg"] < 0.1
    assert params_file.load(tmp_path / "est" / "params.toml") == pytest.approx(doc["parameters"])
    v = doc["validation"]
    assert v["kind"] == "second half"
    assert v["rms_deg"]["theta1"] < 0.2 and v["rms_deg"]["theta2"] < 0.15
    corr = np.array(doc["fit"]["fit"]["correlation"]["matrix"])
    assert corr.shape == (10, 10) and np.allclose(np.diag(corr), 1.0)   # 4 friction + 4 state + 2 offsets


def test_double_pendulum_with_wrong_link_parameters_fits_worse(tmp_path, fmu_paths):
    """Fit quality is measured, not assumed: a wrong inertia cannot reach the noise floor."""
    info = double_pendulum.simulate(tmp_path, seed=32, duration=5.0)
    log = double_pendulum.read(info["log"])
    good = double_pendulum.estimate(log, n_starts=1)
    bad = double_pendulum.estimate(log, n_starts=1, overrides={"I2": 0.1829 * 1.3})
    assert bad["rms_deg"] > 3 * good["rms_deg"]


@pytest.fixture(scope="module")
def step_run(tmp_path_factory, fmu_paths):
    out = tmp_path_factory.mktemp("step")
    truth = {"k_m": 0.030, "R_m": 0.43, "eta_gear": 0.66, "I_cont": 3.4, "t_peak": 0.6}
    info = motor_step.simulate(out, seed=41, volts=5.0, duration=5.0, truth=truth)
    doc = motor_step.estimate(motor_step.read(info["log"]), n_starts=1, out_dir=out / "est")
    truth["step_lead"] = info["truth"]["step_lead"]     # the step fell between two samples
    return truth, doc, out


def test_motor_step_recovers_motor_and_gearbox(step_run):
    truth, doc, _ = step_run
    within(doc["estimates"], truth, motor_step.MOTOR, fit=doc["fit"]["fit"])
    start = doc["fit"]["fit"]["starts"][0]["start"]
    names = doc["fit"]["fit"]["correlation"]["names"]
    for k in motor_step.MOTOR:
        assert abs(start[names.index(k)] - truth[k]) > 10 * doc["estimates"][k]["stderr"], k
    lead = doc["step_lead"]
    assert 0 < truth["step_lead"] < 0.01
    assert abs(lead["value"] - truth["step_lead"]) < max(3 * lead["stderr"], 1e-5)
    kme = doc["k_m_eta"]
    assert abs(kme["value"] - truth["k_m"] * truth["eta_gear"]) < 3 * kme["stderr"]
    assert doc["window_s"] == pytest.approx(1.25, abs=0.011)
    # eq 6.1: torque from the logged current matches the fitted model's torque
    assert doc["torque"]["rms_model_vs_current_Nm"] < 0.05 * doc["torque"]["peak_from_current_Nm"]


def test_motor_step_finds_the_continuous_limit_in_its_current_log(step_run):
    truth, doc, out = step_run
    lim = doc["current_limits"]
    assert lim["limited"] is True
    assert abs(lim["I_cont"]["value"] - truth["I_cont"]) < max(3 * lim["I_cont"]["stderr"], 0.01)
    assert lim["I_peak"]["observed"] is False        # 5 V never asks for 15 A
    # the I²t budget with the nominal peak gives the plant's t_peak back
    assert abs(lim["t_peak"]["value"] - truth["t_peak"]) < 2 * lim["t_peak"]["resolution"]
    p = params_file.load(out / "est" / "params.toml")
    assert set(p) == {"k_m", "R_m", "eta_gear", "I_cont", "t_peak"}


def test_motor_step_with_the_current_on_its_own_clock(tmp_path, fmu_paths):
    """The thesis logged the current with ESCON Studio, one sample per 15.7 ms, apart from the
    100 Hz angles: the fit compares each channel on its own time stamps."""
    truth = {"k_m": 0.026, "R_m": 0.36, "eta_gear": 0.75}
    info = motor_step.simulate(tmp_path, seed=42, duration=2.0, truth=truth, current_period=0.0157)
    log = motor_step.read(info["log"], info["current_log"])
    assert "motor_current" not in log.channels and log.current_log.dt == pytest.approx(0.0157)
    doc = motor_step.estimate(log, n_starts=1)
    within(doc["estimates"], truth, motor_step.MOTOR, fit=doc["fit"]["fit"])
    assert abs(doc["step_time"] - info["step_time"]) < 3 * doc["step_lead"]["stderr"] + 1e-5


def test_stall_test_recovers_peak_duration_and_continuous(tmp_path, fmu_paths):
    truth = {"I_peak": 13.5, "I_cont": 3.2, "t_peak": 0.55}
    info = current_limits.simulate(tmp_path, seed=51, volts=12.0, truth=truth)
    log = current_limits.read(info["log"])
    doc = current_limits.estimate(log.t, log["motor_current"], source=log.source)
    assert doc["limited"] and doc["I_peak"]["observed"]
    for k in ("I_peak", "I_cont"):
        # levels to within 3σ of their plateau means, or the monitor's 1-count resolution
        assert abs(doc[k]["value"] - truth[k]) < max(3 * doc[k]["stderr"], 0.0074), k
    assert abs(doc["peak_duration"]["value"] - truth["t_peak"]) <= doc["sample_period"] + 1e-9
    assert abs(doc["t_peak"]["value"] - truth["t_peak"]) < doc["t_peak"]["resolution"]


def test_current_log_without_a_limit_says_so(tmp_path):
    t = np.arange(0, 2, 0.01)
    cur = np.where(t > 0.2, 3.0 * np.exp(-(t - 0.2)), 0.0)
    doc = current_limits.estimate(t, cur)
    assert doc["limited"] is False and "not reached" in doc["reason"]
    with pytest.raises(SysidError, match="never rises above the noise"):
        current_limits.estimate(t, np.zeros_like(t))


def test_motor_step_cli_and_bad_log(tmp_path, fmu_paths, capsys):
    assert main(["sysid", "motor-step", "simulate", "--out", str(tmp_path), "--duration", "1.5",
                 "--seed", "3"]) == 0
    out = tmp_path / "est.json"
    assert main(["sysid", "motor-step", "--log", str(tmp_path / "step.csv"), "--json-out", str(out),
                 "--starts", "1", "--quiet"]) == 0
    doc = json.loads(out.read_text())
    assert set(doc["estimates"]) == {"k_m", "R_m", "eta_gear"}
    capsys.readouterr()
    # a log without the current column: exit 2 naming it
    lines = (tmp_path / "step.csv").read_text().splitlines()
    body = [ln for ln in lines if not ln.startswith("#")]
    cut = [",".join(ln.split(",")[:3]) for ln in body]
    (tmp_path / "nocur.csv").write_text("\n".join(cut) + "\n")
    assert main(["sysid", "motor-step", "--log", str(tmp_path / "nocur.csv")]) == 2
    assert "missing column for motor_current" in capsys.readouterr().err


def test_motor_step_refuses_a_log_without_a_step(tmp_path):
    t = np.arange(0, 3, 0.01)
    from bench.sysid import logs
    p = logs.write_csv(tmp_path / "flat.csv", t, {"theta1": 0 * t, "theta2": 0 * t,
                                                  "motor_current": 0 * t})
    with pytest.raises(SysidError, match="no motor step"):
        motor_step.estimate(motor_step.read(p))
    assert math.isfinite(motor_step.WINDOW)


def test_estimate_from_the_bench_plant_swing_csv(tmp_path, fmu_paths, capsys):
    """The bench's own logs read directly: `bench plant swing` writes t + every output in SI;
    sysid takes theta1/theta2 from it and finds the friction the swing was made with. The swing's
    friction is not the plant's default (Table 6.2), where the fit starts."""
    made = {"Fc1": 0.2, "fv1": 0.11, "Fc2": 0.36, "fv2": 0.2}
    assert main(["plant", "swing", "--theta1", "30", "--theta2", "20", "--duration", "5",
                 "--every", "10", "--no-plot", "--out", str(tmp_path),
                 *(a for k, v in made.items() for a in ("--param", f"{k}={v}"))]) == 0
    out = tmp_path / "est.json"
    assert main(["sysid", "double-pendulum-release", "--log", str(tmp_path / "swing.csv"),
                 "--json-out", str(out), "--starts", "1", "--quiet"]) == 0
    doc = json.loads(out.read_text())
    est = doc["estimates"]
    table_6_2 = {"Fc1": 0.255, "fv1": 0.15, "Fc2": 0.3, "fv2": 0.25}
    start = doc["fit"]["fit"]["starts"][0]["start"]
    for i, (k, v) in enumerate(made.items()):
        assert est[k]["value"] == pytest.approx(v, rel=2e-3), k
        assert start[i] == pytest.approx(table_6_2[k], rel=1e-3)      # it started elsewhere
        assert abs(start[i] - v) > 0.1 * v
