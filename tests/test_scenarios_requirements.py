"""Scenario limits are requirements (issue 14): a position scenario declares its set-point once
(`[firmware] set_point`), the firmware is commanded it and the measurements compare with it; a
command that differs from the requirement is a set-up the scenario must fail. A setting that is
accepted must act, or be refused: elbow stiction on a locked elbow is refused."""

import subprocess
import sys
from pathlib import Path

import pytest

from bench.firmware.settings import firmware_config
from bench.scenario import ScenarioError, load
from bench.scenario.builtin import load_scenario

REPO = Path(__file__).resolve().parents[1]
TEN_DEG = 0.17453292519943295


def _args(scn, name):
    return next(m.args for m in scn.measurements if m.name == name)


def test_the_set_point_is_declared_once_and_both_command_and_measurements_use_it():
    scn = load_scenario("position-step-10")
    assert scn["firmware"]["set_point"] == pytest.approx(TEN_DEG)
    assert "pos_theta2_ref" not in scn["firmware"]["config"]      # not repeated in the file
    assert firmware_config(scn.firmware)["pos_theta2_ref"] == pytest.approx(TEN_DEG)
    assert _args(scn, "steady_state_error") == (TEN_DEG, 2.0)
    for name in ("time_constant", "rise_time", "overshoot"):
        assert _args(scn, name) == (0.1, TEN_DEG)                 # the commanded step
    # another requirement moves the command with it ...
    moved = scn.with_overrides(["firmware.set_point=0.3"])
    assert firmware_config(moved.firmware)["pos_theta2_ref"] == 0.3
    assert _args(moved, "steady_state_error") == (0.3, 2.0)
    # ... while a wrong command leaves the requirement where it is (a broken set-up)
    wrong = scn.with_overrides(["firmware.config.pos_theta2_ref=0.16"])
    assert firmware_config(wrong.firmware)["pos_theta2_ref"] == 0.16
    assert _args(wrong, "steady_state_error") == (TEN_DEG, 2.0)


def test_the_resolved_scenario_keeps_the_named_value_and_loads_back_equal(tmp_path):
    scn = load_scenario("position-step-40", ["firmware.set_point=0.5"])
    path = tmp_path / "scenario.toml"
    path.write_text(scn.to_toml(), encoding="utf-8")
    again = load(path)
    assert again == scn
    assert "firmware.set_point" in next(m.source for m in again.measurements
                                        if m.name == "steady_state_error")
    assert _args(again, "rise_time") == (0.1, 0.5)


def test_a_set_point_outside_position_mode_is_refused():
    with pytest.raises(ScenarioError, match=r"--set firmware.set_point: only position mode has a "
                                            r"set-point \(mode is brachiate\)"):
        load_scenario("damper", ["firmware.set_point=0.2"])


def test_a_measurement_naming_an_unset_value_is_refused_at_its_line(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('[firmware]\nmode = "position"\n\n[[measurements]]\nname = "e"\n'
                    'from = "settled_error(plant.theta2, firmware.set_point)"\nhigh = 1.0\n',
                    encoding="utf-8")
    with pytest.raises(ScenarioError, match=r"s\.toml:6: measurements\[0\]\.from: "
                                            r"firmware\.set_point is not set in this scenario"):
        load(path)


@pytest.mark.parametrize("sets,blamed", [
    (["plant.elbow_locked=true"], "--set plant.elbow_locked"),           # Fs2 = 1.8 in the file
    (["plant.elbow_locked=true", "plant.Fs2=0.5"], "--set plant.Fs2"),
])
def test_elbow_stiction_on_a_locked_elbow_is_refused(sets, blamed):
    with pytest.raises(ScenarioError, match=rf"^{blamed}: elbow stiction .* cannot act while "
                                            rf"elbow_locked = true"):
        load_scenario("dither-2", sets)
    # without stiction a locked elbow is a valid set-up (sysid's one rigid link)
    assert load_scenario("free-release", ["plant.elbow_locked=true"]).plant_parameters["elbow_locked"]


def test_elbow_stiction_from_a_parameter_file_on_a_locked_elbow_is_refused(tmp_path):
    from bench.plant_params import save

    save(tmp_path / "params.toml", {"Fs2": 0.5})
    path = tmp_path / "s.toml"
    path.write_text('[plant]\nparams_file = "params.toml"\nelbow_locked = true\n', encoding="utf-8")
    with pytest.raises(ScenarioError, match=r"s\.toml:3: plant\.elbow_locked: elbow stiction 0\.5"):
        load(path)


def test_bench_run_refuses_it_in_one_line_exit_2(tmp_path):
    r = subprocess.run([sys.executable, "-m", "bench", "run", "dither-2", "--set",
                        "plant.elbow_locked=true", "--out", str(tmp_path / "run")],
                       cwd=REPO, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert "plant.elbow_locked" in lines[0] and "cannot act" in lines[0]
    assert not (tmp_path / "run").exists()
