"""Every built-in scenario passes with the reference firmware (sil), and the damper at the
process and zenoh rungs with the same record; the catch depends on the gripper's closing time."""

import pytest

from bench.loop.runner import run_scenario
from bench.run_cli import builtin_scenarios, load_scenario

NAMES = builtin_scenarios()


def test_the_issue_s_scenarios_are_built_in():
    assert set(NAMES) >= {"damper", "position-step-10", "position-step-20", "position-step-40",
                          "dither-2", "dither-2.5", "dither-3", "free-release"}


@pytest.mark.parametrize("name", NAMES)
def test_builtin_scenario_passes_at_sil(name, tmp_path):
    v = run_scenario(load_scenario(name), "sil", tmp_path / name, record=False)
    assert v.passed, (v.full_reason(), [m.to_json() for m in v.measurements])
