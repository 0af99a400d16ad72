"""`bench trajectory`: refused requests end with one clear line and exit 2, before any solve."""

from __future__ import annotations

from bench.cli import main


def test_infeasible_damper_names_the_constraint(tmp_path, capsys, fmu3_path):
    out = tmp_path / "out"
    code = main(["trajectory", "damper", "--out", str(out), "--param", "obstacle_length=2.5"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "damper clearance" in err and "reach" in err
    assert "Traceback" not in err and "EXIT" not in err
    assert not out.exists()


def test_c_dir_only_for_the_damper(tmp_path, capsys, fmu3_path):
    code = main(["trajectory", "jumper", "--out", str(tmp_path / "o"), "--c-dir", str(tmp_path)])
    assert code == 2 and "--c-dir" in capsys.readouterr().err


def test_unknown_parameter_refused(tmp_path, capsys, fmu3_path):
    code = main(["trajectory", "damper", "--out", str(tmp_path / "o"), "--param", "m9=1"])
    assert code == 2 and "m9" in capsys.readouterr().err


def test_output_may_not_be_the_params_file(tmp_path, capsys, fmu3_path):
    params = tmp_path / "p.toml"
    params.write_text("[parameters]\nFc1 = 0.2\n")
    code = main(["trajectory", "damper", "--out", str(params), "--params", str(params)])
    assert code == 2
