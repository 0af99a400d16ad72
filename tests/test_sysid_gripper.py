"""Gripper load test: the capacity is the peak force before the let-go, and the margin table
compares it with simulated swing loads and the thesis's Table 8.2."""

from __future__ import annotations

import numpy as np
import pytest

from bench.cli import main
from bench.sysid import gripper_load, logs
from bench import plant_params as params_file
from bench.sysid.errors import SysidError


@pytest.mark.parametrize("capacity, seed", [(180.0, 61), (150.0, 62)])
def test_capacity_recovered_from_a_pull_test(tmp_path, capacity, seed):
    info = gripper_load.simulate(tmp_path, seed=seed, capacity=capacity, noise=0.8)
    doc = gripper_load.estimate(gripper_load.read(info["log"]), simulate_swings=False)
    # the peak sample is the capacity plus one draw of the scale noise
    assert abs(doc["capacity_N"] - capacity) < 4 * 0.8
    assert doc["noise_N"] == pytest.approx(0.8, rel=0.3)
    assert doc["drop_time"] == pytest.approx(info["let_go_time"], abs=0.02)
    table = {m["name"].split(" (")[0]: m for m in doc["margins"]}
    assert [m["peak_N"] for m in doc["margins"]] == [130.0, 265.0, 275.0]
    assert table["vibration damper"]["holds"] is (capacity > 130.0)
    assert table["swing-up"]["margin_N"] == pytest.approx(capacity - 265.0, abs=4 * 0.8)


def test_margin_table_with_simulated_swings(tmp_path, fmu_paths, capsys):
    info = gripper_load.simulate(tmp_path, seed=63)
    assert main(["sysid", "gripper-load", "--log", str(info["log"]), "--out",
                 str(tmp_path / "est"), "--quiet"]) == 0
    printed = capsys.readouterr().out
    for label in ("vibration damper", "swing-up", "jumper to main", "fall from horizontal"):
        assert label in printed
    doc = __import__("json").loads((tmp_path / "est" / "estimates.json").read_text())
    sim = [m for m in doc["margins"] if m["source"] == "plant simulation"]
    assert len(sim) == len(gripper_load.STANDARD_SWINGS)
    weight = (4.071 + 2.188) * 9.81
    # every swing loads the pivot with more than the robot's weight, and a fall from
    # horizontal with about three times it (a point-mass pendulum gives exactly 3x)
    assert all(m["peak_N"] > weight for m in sim)
    assert 2.0 * weight < sim[1]["peak_N"] < 3.5 * weight
    p = params_file.load(tmp_path / "est" / "params.toml")
    assert p["F_hold_max"] == pytest.approx(doc["capacity_N"])


def test_log_without_let_go_is_refused(tmp_path):
    t = np.arange(0, 5, 0.01)
    p = logs.write_csv(tmp_path / "hold.csv", t, {"force": 30 + 20 * t})
    with pytest.raises(SysidError, match="did not let go"):
        gripper_load.estimate(gripper_load.read(p), simulate_swings=False)
