"""Every built-in scenario passes with the reference firmware (sil), and the damper at the
process and zenoh rungs with the same record; the catch depends on the gripper's closing time."""

import pytest

from bench.loop.runner import run_scenario
from bench.scenario.builtin import builtin_scenarios, load_scenario

NAMES = builtin_scenarios()


def test_the_issue_s_scenarios_are_built_in():
    assert set(NAMES) >= {"damper", "position-step-10", "position-step-20", "position-step-40",
                          "dither-2", "dither-2.5", "dither-3", "free-release"}


@pytest.mark.parametrize("name", NAMES)
def test_builtin_scenario_passes_at_sil(name, tmp_path):
    v = run_scenario(load_scenario(name), "sil", tmp_path / name, record=False)
    assert v.passed, (v.full_reason(), [m.to_json() for m in v.measurements])


@pytest.fixture(scope="module")
def damper_runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("damper")
    return {r: run_scenario(load_scenario("damper"), r, base / r) for r in ("sil", "process", "zenoh")}


def test_damper_passes_at_every_host_rung_with_one_record(damper_runs):
    for rung, v in damper_runs.items():
        assert v.passed, (rung, v.full_reason())
        peak = next(m for m in v.measurements if m.measurement.name == "peak_orthogonal_force")
        assert 60 < peak.value < 180     # Table 8.2 reports 130 N for the damper
    assert len({v.extra["record_sha256"] for v in damper_runs.values()}) == 1


def test_damper_twice_same_record(damper_runs, tmp_path):
    again = run_scenario(load_scenario("damper"), "process", tmp_path / "again")
    assert again.extra["record_sha256"] == damper_runs["process"].extra["record_sha256"]


def test_slow_gripper_fails_the_catch_and_pre_actuation_rescues_it(tmp_path):
    # the thesis's law (ctrl_mode 0): the robust one (the default) holds the jaw at the line
    # after the table's end and catches even so; closing on the IR beam alone
    thesis = ["firmware.config.ctrl_mode=0"]
    slow = run_scenario(load_scenario("damper", ["plant.t_close=0.25", "firmware.pre_actuation=false",
                                                 *thesis]), "sil", tmp_path / "slow", record=False)
    assert not slow.passed and not slow.run_failed
    why = slow.full_reason()
    assert "caught" in why or "no_collision" in why, why
    assert any(w in why.split("plant:")[1] for w in ("miss", "collision")), why
    rescued = run_scenario(load_scenario("damper", ["plant.t_close=0.25", "firmware.pre_actuation=true",
                                                    *thesis]), "sil", tmp_path / "pre", record=False)
    assert rescued.passed, rescued.full_reason()
