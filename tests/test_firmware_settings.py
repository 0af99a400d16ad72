"""A firmware setting that is accepted must act (bench.firmware.settings): the scenario's
[firmware] is checked against the core's field table and the law it selects, before any run."""

import subprocess
import sys
from pathlib import Path

import pytest

from bench.firmware.settings import setting_error
from bench.scenario.builtin import load_scenario

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("scenario, sets, key", [
    ("damper", ["firmware.gains.kp=-24.0"], "firmware.gains.kp"),          # LQR never reads it
    ("damper", ["firmware.config.pid_kv=0.0"], "firmware.config.pid_kv"),
    ("damper", ["firmware.config.ctrl_mode=0", "firmware.config.lqr_r=1.0"],
     "firmware.config.lqr_r"),                                              # PID law: no LQR
    ("position-step-10", ["firmware.config.lqr_q_theta1=1.0"], "firmware.config.lqr_q_theta1"),
    ("damper", ["firmware.config.no_such_field=1"], "firmware.config.no_such_field"),
    ("damper", ["firmware.config.ctrl_mode=3"], "firmware.config.ctrl_mode"),
])
def test_a_setting_that_cannot_act_is_refused(scenario, sets, key):
    bad = setting_error(load_scenario(scenario, sets).firmware)
    assert bad is not None and bad[0] == key, bad


@pytest.mark.parametrize("scenario, sets", [
    ("damper", []),
    ("damper", ["firmware.config.ctrl_mode=0", "firmware.gains.kp=-24.0"]),   # the PID law reads it
    ("damper", ["firmware.config.lqr_r=0.001"]),
    ("position-step-10", ["firmware.gains.ki=0.0"]),
])
def test_a_setting_that_acts_is_accepted(scenario, sets):
    assert setting_error(load_scenario(scenario, sets).firmware) is None


def test_bench_run_refuses_it_before_any_work(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "bench", "run", "damper", "--set",
                           "firmware.gains.kp=-24.0", "--out", str(out)],
                          capture_output=True, text=True, cwd=REPO, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "firmware.gains.kp" in proc.stderr and "ctrl_mode" in proc.stderr
    assert not out.exists()
