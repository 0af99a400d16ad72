"""Parameter files: identified parameters flow back into the plant."""

import csv
import re

import pytest

from bench import plant_params as params_file
from bench.cli import main
from bench.plant_params import ParameterFileError


def test_parameter_file_round_trip_and_checks(tmp_path):
    for suffix in (".toml", ".json"):
        p = params_file.save(tmp_path / f"p{suffix}", {"Fc1": 0.1, "fv1": 0.05},
                             uncertainty={"Fc1": 0.001}, meta={"source": "test"})
        full = params_file.load_full(p)
        assert full["parameters"] == {"Fc1": 0.1, "fv1": 0.05}
        assert full["uncertainty"] == {"Fc1": 0.001}
    bad = tmp_path / "bad.toml"
    bad.write_text("[parameters]\nFcl = 0.1\n")
    with pytest.raises(ParameterFileError, match="unknown plant parameter.*Fcl"):
        params_file.load(bad)
    flat = tmp_path / "flat.json"
    flat.write_text('{"fv2": 0.2}')
    assert params_file.load(flat) == {"fv2": 0.2}
    nan = tmp_path / "nan.json"
    nan.write_text('{"parameters": {"fv2": "x"}}')
    with pytest.raises(ParameterFileError, match="not a finite number"):
        params_file.load(nan)



def test_swing_loads_a_parameter_file_and_the_option_wins(tmp_path, fmu3_path):
    p = params_file.save(tmp_path / "id.toml", {"fv1": 2.0, "fv2": 2.0, "Fc1": 0.0, "Fc2": 0.0})
    runs = {}
    for name, extra in (("file", []), ("file_then_param", ["--param", "fv1=0"]), ("none", None)):
        argv = ["plant", "swing", "--theta1", "30", "--duration", "3", "--no-plot",
                "--out", str(tmp_path / name)]
        if extra is not None:
            argv += ["--params", str(p)] + extra
        assert main(argv) == 0
        with open(tmp_path / name / "swing.csv") as f:
            rows = list(csv.DictReader(f))
        mech = [float(r["E_kin"]) + float(r["E_pot"]) for r in rows]
        runs[name] = mech[0] - mech[-1]  # mechanical energy lost to friction, J
    # heavy viscous friction from the file dissipates far more than the defaults, and --param
    # fv1=0 on top of the file changes the run (the option wins over the file)
    assert runs["file"] > 2 * runs["none"] > 0
    assert abs(runs["file_then_param"] - runs["file"]) > 0.05 * runs["file"]


def test_swing_refuses_a_bad_parameter_file(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[parameters]\nFcl = 0.1\n")
    assert main(["plant", "swing", "--params", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "Fcl" in capsys.readouterr().err


def test_swing_refuses_an_unreadable_or_malformed_parameter_file(tmp_path, capsys):
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00")
    assert main(["plant", "swing", "--params", str(binary), "--out", str(tmp_path / "o")]) == 2
    assert "not UTF-8 text" in capsys.readouterr().err
    odd = tmp_path / "odd.toml"
    odd.write_text("uncertainty = 3\n[parameters]\nFc1 = 0.1\n")
    assert main(["plant", "swing", "--params", str(odd), "--out", str(tmp_path / "o")]) == 2
    assert "[uncertainty] must be a table" in capsys.readouterr().err


@pytest.mark.parametrize("suffix, text", [
    (".toml", "[parameters]\nFc1 = \"" + "x" * 10_000_000 + "\"\n"),    # a 10 MB field
    (".json", '{"parameters": {"Fc1": "' + "x" * 10_000_000 + '"}}'),
    (".toml", "[parameters]\nFc1 = " + "9" * 5000 + "\n"),              # a 5000-digit integer
    (".json", '{"parameters": {"Fc1": ' + "9" * 5000 + "}}"),
    (".json", "[" * 100_000 + "]" * 100_000),                          # 100 000 deep
    (".toml", "[parameters]\nFc1 = " + "[" * 100_000 + "]" * 100_000 + "\n"),
    (".toml", "[parameters]\nFc1 = 0.1\nFc1 = 0.2\n"),                 # invalid TOML
    (".json", '{"parameters": {"Fc1": NaN}}'),
])
def test_a_hostile_parameter_file_is_one_line_and_exit_2(tmp_path, fmu3_path, suffix, text):
    import subprocess
    import sys
    from pathlib import Path

    path = tmp_path / f"hostile{suffix}"
    path.write_text(text)
    from bench.errors import UserInputError

    with pytest.raises(UserInputError):  # never a crash, never a traceback
        params_file.load(path)
    proc = subprocess.run([sys.executable, "-m", "bench", "plant", "swing", "--params", str(path),
                           "--duration", "0.01", "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=120,
                          cwd=Path(__file__).resolve().parents[1])
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and len(lines[0]) < 400, lines[:3]
    assert not (tmp_path / "o").exists()


def test_names_are_checked_against_the_fmu_in_use(tmp_path, fmu3_path):
    """known_parameters is the built FMU's parameter list: every name in it, nothing else."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu3_path))
    declared = {v.name for v in md.modelVariables if v.causality == "parameter"}
    assert params_file.known_parameters() == declared
    assert params_file.known_parameters(fmu3_path) == declared


def test_a_value_out_of_the_plants_range_names_the_file_and_line(tmp_path, capsys):
    """The plant's accepted ranges (plant_fmu/variables.py) are checked when the file is read,
    for every reader: `bench plant swing --params` and a scenario's plant.params_file."""
    toml = tmp_path / "p.toml"
    toml.write_text("[parameters]\nFc1 = 0.1\nfv1 = -1\n")
    js = tmp_path / "p.json"
    js.write_text('{"parameters": {"Fc1": 0.1,\n "eta_gear": 0}}')
    assert main(["plant", "swing", "--params", str(toml), "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err.strip() == (
        f"bench: error: {toml}:3: fv1 must be >= 0 N.m.s/rad, got -1.0")
    with pytest.raises(ParameterFileError, match=rf"^{re.escape(str(js))}:2: eta_gear must be > 0"):
        params_file.load(js)
    scn = tmp_path / "s.toml"
    scn.write_text("[scenario]\nduration = 1\n\n[plant]\nparams_file = 'p.toml'\n")
    assert main(["sensors", "check", str(scn)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"bench: error: {scn}:5: plant.params_file: {toml}:3: fv1 must be >= 0 N.m.s/rad, got -1.0")
    assert not (tmp_path / "o").exists()
