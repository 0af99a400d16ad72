"""`bench plant swing` and `bench plant info`."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bench.cli import main

REPO = Path(__file__).resolve().parents[1]


def run(argv) -> int:
    """bench's exit code for argv, whether argparse (SystemExit) or a command decides it."""
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


def _read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=float)


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_swing_writes_csv_and_png(fmu_paths, tmp_path, capsys, fmi):
    out = tmp_path / "swing"
    code = main(["plant", "swing", "--theta1", "30", "--duration", "2", "--fmi", fmi,
                 "--every", "5", "--param", "Fc1=0.1", "--out", str(out)])
    assert code == 0
    header, data = _read_csv(out / "swing.csv")
    assert header[0] == "t" and {"theta1", "F_orthogonal", "E_elec", "caught"} <= set(header)
    assert data.shape == (2000 // 5 + 1, len(header))
    col = {n: data[:, i] for i, n in enumerate(header)}
    assert col["t"][-1] == pytest.approx(2.0)
    assert col["theta1"][0] == pytest.approx(np.radians(30), abs=1e-9)  # SI: radians
    assert np.min(col["theta1"]) < 0  # it swung through the bottom
    png = out / "swing.png"
    assert png.stat().st_size > 10_000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    printed = capsys.readouterr().out
    assert "swing.csv" in printed and "E_kin+E_pot" in printed


def test_driven_swing_with_a_duty_step(fmu_paths, tmp_path):
    out = tmp_path / "driven"
    assert main(["plant", "swing", "--theta1", "0", "--duration", "1", "--duty-step", "0.5:0.1",
                 "--every", "1", "--no-plot", "--out", str(out)]) == 0
    header, data = _read_csv(out / "swing.csv")
    col = {n: data[:, i] for i, n in enumerate(header)}
    before, after = col["t"] < 0.499, col["t"] > 0.51
    assert not np.any(col["motor_current"][before])
    assert np.all(col["motor_current"][after] > 0)
    assert not (out / "swing.png").exists()


@pytest.mark.parametrize("args, message", [
    (["--param", "Fc1"], "NAME=VALUE"),
    (["--param", "=3"], "NAME=VALUE"),
    (["--param", "Fcc1=0.2"], "Fc1"),                 # unknown, with the close match
    (["--param", "m1=-4"], "m1"),                     # the FMU refuses it
    (["--param", "m1=heavy"], "m1"),
    (["--param", "elbow_locked=perhaps"], "elbow_locked"),
    (["--param", "theta1_0=0.1"], "--theta1"),
    (["--param", "m1=1_0"], "m1"),                    # Python's float() would take it
    (["--param", "Fc1=0.1", "--param", "Fc1=0.2"], "twice"),
    (["--duty", "2"], "--duty"),
    (["--duty", "nan"], "--duty"),
    (["--duty-step", "0.5"], "T:U"),
    (["--duty-step", "x:0.1"], "T:U"),
    (["--duty-step", "0.5:3"], "[-1, 1]"),
    (["--duration", "0"], "--duration"),
    (["--duration", "0.0001"], "--duration"),       # less than one step
    (["--duration", "1e9", "--step", "1e-3"], "steps"),
    (["--step", "-1"], "--step"),
    (["--theta1", "inf"], "--theta1"),
    (["--every", "0"], "--every"),
])
def test_swing_refuses_bad_arguments_cleanly(fmu_paths, tmp_path, capsys, args, message):
    code = run(["plant", "swing", "--duration", "0.1", "--out", str(tmp_path / "o")] + args)
    err = capsys.readouterr().err
    assert code == 2
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "o" / "swing.csv").exists()


def test_swing_csv_columns_are_the_simulated_outputs(fmu_paths, tmp_path):
    """The CSV holds exactly what the library's swing job simulated, every N-th row."""
    from bench.plant.swing import SwingSpec, run_swing

    out = tmp_path / "s"
    assert main(["plant", "swing", "--theta1", "20", "--duration", "0.5", "--every", "7",
                 "--no-plot", "--out", str(out)]) == 0
    header, data = _read_csv(out / "swing.csv")
    result = run_swing(SwingSpec(theta1=20.0, duration=0.5, every=7))
    assert header == ["t"] + result.outputs
    for i, name in enumerate(header):
        np.testing.assert_allclose(data[:, i], result.run[name], rtol=1e-9, atol=1e-12,
                                   err_msg=name)


def test_swing_refuses_an_output_folder_that_is_a_file(fmu_paths, tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert run(["plant", "swing", "--duration", "0.1", "--out", str(blocker)]) == 2
    assert "is a file" in capsys.readouterr().err


def test_the_fmu_is_found_by_env_var_or_explicit_path(fmu_paths, tmp_path, monkeypatch, capsys):
    import shutil

    from bench.plant import FMU_DIR_ENV, FmuNotFoundError, default_fmu_path

    elsewhere = tmp_path / "fmus"
    elsewhere.mkdir()
    monkeypatch.setenv(FMU_DIR_ENV, str(elsewhere))
    with pytest.raises(FmuNotFoundError, match=FMU_DIR_ENV):
        default_fmu_path(3)
    assert run(["plant", "info"]) == 2
    assert FMU_DIR_ENV in capsys.readouterr().err
    shutil.copy(fmu_paths[2], elsewhere / fmu_paths[2].name)
    assert default_fmu_path(2) == elsewhere / fmu_paths[2].name
    assert run(["plant", "info", "--fmi", "2"]) == 0
    assert str(elsewhere) in capsys.readouterr().out
    # an explicit path wins over both
    copy3 = tmp_path / "mine.fmu"
    shutil.copy(fmu_paths[3], copy3)
    assert run(["plant", "info", "--fmu", str(copy3)]) == 0
    assert str(copy3) in capsys.readouterr().out
    out = tmp_path / "swing"
    assert run(["plant", "swing", "--fmu", str(copy3), "--duration", "0.05", "--no-plot",
                "--out", str(out)]) == 0
    assert (out / "swing.csv").is_file()
    assert run(["plant", "info", "--fmu", str(tmp_path / "nope.fmu")]) == 2


def test_bad_arguments_exit_non_zero_without_traceback(fmu_paths, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "bench", "plant", "swing", "--param", "l1=0",
                           "--out", str(tmp_path)], capture_output=True, text=True, cwd=REPO,
                          timeout=120)
    assert proc.returncode == 2
    assert "l1" in proc.stderr and "Traceback" not in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "bench", "plant", "swing", "--fmi", "4"],
                          capture_output=True, text=True, cwd=REPO, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr


@pytest.mark.parametrize("argv", [["plant", "--help"], ["plant", "swing", "--help"],
                                  ["plant", "info", "--help"]])
def test_help(argv, capsys):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 0
    assert "usage:" in capsys.readouterr().out


def test_info_lists_variables_with_units_and_defaults(fmu_paths, capsys):
    assert main(["plant", "info"]) == 0
    out = capsys.readouterr().out
    lines = {line.split()[0]: line for line in out.splitlines() if line.startswith("  ")}
    assert "kg" in lines["m1"] and "4.071" in lines["m1"]
    assert "N.m" in lines["Fc2"] and "rad" in lines["theta1"]
    assert "motor_duty" in lines and "caught" in lines
    assert main(["plant", "info", "--fmi", "2", "--causality", "input"]) == 0
    out = capsys.readouterr().out
    assert "motor_enable" in out and "theta1 " not in out
