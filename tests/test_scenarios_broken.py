"""Each built-in scenario fails on each of its broken set-ups (scenarios/broken/NAME.toml) and
passes as shipped: its limits are requirements that catch a wrong set-point, a flipped gain, a
wrong dither, a slower gripper, a heavier link... (issue 14), as the mutation check proves the
tests catch known bugs. Every entry runs at sil, in process, without the archive."""

import tomllib
from pathlib import Path

import pytest

from bench.run import run_scenario
from bench.scenario.builtin import SCENARIO_DIR, builtin_scenarios, load_scenario
from tests.test_scenarios_builtin import shipped

BROKEN_DIR = SCENARIO_DIR / "broken"
ENTRY_KEYS = {"name", "set", "fails", "why"}


def broken_setups(name: str) -> list[dict]:
    path = BROKEN_DIR / f"{name}.toml"
    return tomllib.loads(path.read_text(encoding="utf-8")).get("broken", []) if path.is_file() else []


CASES = [pytest.param(name, entry, id=f"{name}:{entry['name']}")
         for name in builtin_scenarios() for entry in broken_setups(name)]


def test_every_builtin_scenario_has_broken_setups_that_load():
    assert sorted(p.stem for p in BROKEN_DIR.glob("*.toml")) == builtin_scenarios()
    for name in builtin_scenarios():
        entries = broken_setups(name)
        assert len(entries) >= 3, name
        assert len({e["name"] for e in entries}) == len(entries), name
        measured = {m.name for m in load_scenario(name).measurements}
        for e in entries:
            assert set(e) == ENTRY_KEYS, (name, e)
            assert e["set"] and e["why"].strip() and e["fails"], (name, e["name"])
            assert set(e["fails"]) <= measured, (name, e["name"], e["fails"])
            load_scenario(name, e["set"])   # a valid set-up: a typo would be no break at all


def test_the_issue_s_wrong_setups_are_among_them():
    def sets(name):
        return [s for e in broken_setups(name) for s in e["set"]]

    assert "firmware.config.pos_theta2_ref=0.16057029118347832" in sets("position-step-10")  # 9.2°
    assert "firmware.config.pos_theta2_ref=0.6283185307179586" in sets("position-step-40")   # 36°
    assert "firmware.config.dither_amp=3" in sets("dither-2")
    assert {"firmware.config.dither_amp=5", "firmware.config.dither_amp=10"} <= set(sets("dither-2.5"))
    for name in ("position-step-10", "position-step-20", "dither-2.5"):   # stiction: dither's job
        assert "firmware.config.dither_amp=0" in sets(name), name
    assert any(s.startswith("plant.t_close=") for s in sets("damper"))
    assert any(s.startswith("plant.m2=") for s in sets("damper"))


@pytest.mark.parametrize("name,entry", CASES)
def test_the_scenario_fails_on_its_broken_setup(name, entry, tmp_path):
    assert shipped(name).passed, f"{name} as shipped fails: {shipped(name).full_reason()}"
    v = run_scenario(load_scenario(name, entry["set"]), "sil", tmp_path / "run", record=False)
    assert not v.passed, f"{name} passes with {entry['set']} ({entry['why']})"
    failed = set(v.failed_names())
    assert set(entry["fails"]) <= failed, (entry["name"], sorted(failed), v.full_reason())
