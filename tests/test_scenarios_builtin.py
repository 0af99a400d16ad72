"""Every built-in scenario passes with the reference firmware (sil), and the damper at the
process and zenoh rungs with the same record; the catch depends on the gripper's closing time."""

import functools
import shutil
import tempfile
from pathlib import Path

import pytest

from bench.run import run_scenario
from bench.scenario.builtin import builtin_scenarios, load_scenario

NAMES = builtin_scenarios()


@functools.cache
def shipped(name: str):
    """The shipped scenario's verdict at sil, run once per session (tests/test_scenarios_broken.py
    relies on it too: a broken set-up's failure means something only beside a shipped pass)."""
    folder = Path(tempfile.mkdtemp(prefix=f"shipped-{name}-"))
    try:
        return run_scenario(load_scenario(name), "sil", folder, record=False)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def test_the_issue_s_scenarios_are_built_in():
    assert set(NAMES) >= {"damper", "position-step-10", "position-step-20", "position-step-40",
                          "dither-2", "dither-2.5", "dither-3", "free-release"}


@pytest.mark.parametrize("name", NAMES)
def test_builtin_scenario_passes_at_sil(name):
    v = shipped(name)
    assert v.passed, (v.full_reason(), [m.to_json() for m in v.measurements])


def _shown(value, unit: str) -> str:
    """A figure as docs/scenarios.md's results table shows it (3 significant digits)."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:.3g}" + (f" {unit}" if unit else "")
    return str(value)


@pytest.mark.parametrize("name", NAMES)
def test_the_doc_s_results_are_the_run_s(name):
    text = (Path(__file__).resolve().parents[1] / "docs" / "scenarios.md").read_text(encoding="utf-8")
    table = text.split("<!-- results:", 1)[1].split("<!-- end of results -->", 1)[0]
    rows = {}
    for line in table.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 6 and cells[0] == f"`{name}`":
            rows[cells[1].strip("`")] = cells
    v = shipped(name)
    assert sorted(rows) == sorted(m.measurement.name for m in v.measurements), name
    for m in v.measurements:
        unit = m.measurement.unit
        margin = "0" if m.margin == 0 else f"{m.margin:+.3g}" + (f" {unit}" if unit else "")
        assert rows[m.measurement.name][2] == _shown(m.value, unit), (m.measurement.name, m.value)
        assert rows[m.measurement.name][5] == margin, (m.measurement.name, m.margin)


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
