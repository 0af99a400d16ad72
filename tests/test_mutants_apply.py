"""Every known bug in mutation/mutants/ still applies to today's code (its `find` text occurs
exactly once in its file) and names tests that exist: the mutation check (`make mutation`) stays
able to run. Whether the suite kills each one is what `make mutation` itself checks."""

import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
MUTANTS = sorted((REPO / "mutation" / "mutants").glob("*.toml"))


def test_there_are_mutants():
    assert len(MUTANTS) >= 50


@pytest.mark.parametrize("path", MUTANTS, ids=lambda p: p.stem)
def test_mutant_applies(path):
    m = tomllib.loads(path.read_text())
    target = REPO / m["file"]
    assert target.is_file(), f"{path.name}: no file {m['file']}"
    assert target.read_text().count(m["find"]) == 1, f"{path.name}: `find` must occur exactly once"
    assert m["find"] != m["replace"]
    for test in m["tests"]:
        file = REPO / test.split("::")[0]
        assert file.is_file(), f"{path.name}: no test file {file}"
        if "::" in test:
            name = test.split("::")[1].split("[")[0]
            assert f"def {name}(" in file.read_text(), f"{path.name}: no test {name} in {file.name}"
