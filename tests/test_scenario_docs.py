"""docs/scenarios.md: its key tables are the registry's (not stale), and its example loads."""

import re

from bench.scenario import SECTIONS, load
from bench.scenario.docs import DOC, render


def test_the_key_tables_are_not_stale():
    text = DOC.read_text(encoding="utf-8")
    assert render(text) == text, "docs/scenarios.md is stale: run python -m bench.scenario.docs"
    for section in SECTIONS.values():
        assert f"### `{section.header()}`" in text
        for key in section.keys:
            assert f"| `{key}` |" in text


def test_the_example_in_the_doc_loads(tmp_path):
    from bench.plant_params import save

    block = re.findall(r"```toml\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S)[0]
    save(tmp_path / "identified" / "params.toml", {"Fc1": 0.105, "t_close": 0.2})
    path = tmp_path / "swing_30.toml"
    path.write_text(block, encoding="utf-8")
    scn = load(path)
    assert scn.name == "swing_30" and scn.seed == 7
    assert scn.plant_parameters["Fc1"] == 0.105 and scn.plant_parameters["t_close"] == 0.25
    assert [f.kind for f in scn.faults] == ["drop_messages"]
    assert scn.transport == "serial" and scn.measurements[0].name == "peak_force"


def test_the_measurement_keys_are_the_verdicts():
    from bench.verdict.measurements import KEYS

    assert tuple(SECTIONS["measurements"].keys) == KEYS
