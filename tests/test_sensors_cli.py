"""`bench sensors scales|check`: user-facing output and clear errors (exit 2, no traceback)."""

import json

from bench.cli import main


def write(tmp_path, text):
    p = tmp_path / "scenario.toml"
    p.write_text(text)
    return p


def test_scales_lists_every_signal_and_applies_overrides(tmp_path, capsys):
    assert main(["sensors", "scales", "--json"]) == 0
    rows = {r["signal"]: r for r in json.loads(capsys.readouterr().out)}
    assert rows["pot_adc"]["zero_counts"] == 2048 and rows["enc_counts"]["wraps"]
    path = write(tmp_path, "[sensors.imu1.gyro]\nfull_scale_dps = 500\n")
    assert main(["sensors", "scales", "--json", "--scenario", str(path)]) == 0
    rows2 = {r["signal"]: r for r in json.loads(capsys.readouterr().out)}
    assert rows2["imu1_gx"]["lsb"] == rows["imu1_gx"]["lsb"] / 4
    assert rows2["imu2_gx"]["lsb"] == rows["imu2_gx"]["lsb"]


def test_check_prints_the_faults(tmp_path, capsys):
    path = write(tmp_path, '[[faults]]\nkind = "bias"\ntarget = "pot"\ncounts = 4\nstart = 1\n'
                           '[[faults]]\nkind = "jitter"\ntarget = "serial"\nstd = 0.001\n')
    assert main(["sensors", "check", str(path)]) == 0
    out = capsys.readouterr().out
    assert "2 fault(s)" in out and "bias" in out and "jitter" in out
    assert main(["sensors", "check", "--json", str(path)]) == 0
    parsed = json.loads(capsys.readouterr().out)
    assert parsed[0]["counts"] == 4 and parsed[0]["duration"] is None


def test_check_reports_mistakes_with_exit_2(tmp_path, capsys):
    path = write(tmp_path, '[[faults]]\nkind = "bias"\ntarget = "pot"\n')
    assert main(["sensors", "check", str(path)]) == 2
    assert f"{path}:1: faults[0]: a bias fault needs exactly one" in capsys.readouterr().err
    path = write(tmp_path, "[sensors.imu1.gyro]\nfull_scale_dps = 300\n")
    assert main(["sensors", "check", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}:2: sensors.imu1.gyro.full_scale_dps:" in err
    assert "full_scale_dps: must be one of 125, 250, 500, 1000, 2000, got 300" in err
    path = write(tmp_path, "[sensors.vibration]\nlevel_is_rms = 1\n")
    assert main(["sensors", "check", str(path)]) == 2
    assert f"{path}:2: sensors.vibration.level_is_rms: must be true or false" \
        in capsys.readouterr().err
    assert main(["sensors", "check", str(tmp_path / "nope.toml")]) == 2
    assert "nope.toml: no such scenario file" in capsys.readouterr().err
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00")
    assert main(["sensors", "check", str(binary)]) == 2
    assert "binary.toml:1: not UTF-8 text" in capsys.readouterr().err
    assert main(["sensors", "scales", "--scenario", str(binary)]) == 2
    err = capsys.readouterr().err
    assert err.count("binary.toml") == 1 and "not UTF-8 text" in err


def test_check_refuses_a_misspelt_faults_table(tmp_path, capsys):
    """[[faluts]] used to be ignored ("0 fault(s)", exit 0): now one line with the suggestion."""
    for table in ("faluts", "fault"):
        path = write(tmp_path, f'[[{table}]]\nkind = "bias"\ntarget = "pot"\ncounts = 4\n')
        assert main(["sensors", "check", str(path)]) == 2
        captured = capsys.readouterr()
        assert captured.out == ""
        lines = captured.err.splitlines()
        assert len(lines) == 1
        assert lines[0].startswith(f"bench: error: {path}:1: {table}: unknown table; "
                                   "did you mean [[faults]]?")


def test_check_takes_overrides_and_fault_files(tmp_path, capsys):
    path = write(tmp_path, '[[faults]]\nkind = "bias"\ntarget = "pot"\ncounts = 4\n')
    extra = tmp_path / "link.toml"
    extra.write_text('[[faults]]\nkind = "latency"\ntarget = "link"\ndelay = 0.002\n')
    assert main(["sensors", "check", "--json", "--faults", str(extra), str(path)]) == 0
    parsed = json.loads(capsys.readouterr().out)
    assert [(f["index"], f["kind"]) for f in parsed] == [(0, "bias"), (1, "latency")]
    assert main(["sensors", "check", "--set", "sensors.pot.noise_lsb=3", str(path)]) == 0
    assert "overrides 1 group(s); 1 fault(s)" in capsys.readouterr().out
    assert main(["sensors", "check", "--set", "sensors.pot.noise_lbs=3", str(path)]) == 2
    assert ("--set sensors.pot.noise_lbs: unknown sensor parameter; did you mean noise_lsb?"
            in capsys.readouterr().err)


def test_the_sensors_md_override_example_is_valid(tmp_path, capsys):
    import re
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "sensors.md").read_text()
    (block,) = re.findall(r"```toml\n(.*?)```", doc, re.S)
    path = write(tmp_path, block)
    assert main(["sensors", "scales", "--json", "--scenario", str(path)]) == 0
    rows = {r["signal"]: r for r in json.loads(capsys.readouterr().out)}
    assert abs(rows["imu1_gx"]["lsb"] - 0.035 * 3.141592653589793 / 180) < 1e-12


def test_calibrate_writes_what_the_firmware_needs(tmp_path, capsys):
    import numpy as np

    out = tmp_path / "cal" / "imu.json"
    assert main(["sensors", "calibrate", "--accel-seconds", "20", "--gyro-seconds", "300",
                 "--seed", "2", "--out", str(out)]) == 0
    cal = json.loads(out.read_text())
    for imu in ("imu1", "imu2"):
        c, truth = cal[imu], cal[imu]["truth"]
        np.testing.assert_allclose(c["accel"]["matrix"], truth["accel_matrix"], atol=1e-3)
        np.testing.assert_allclose(c["accel"]["bias"], truth["accel_bias"], atol=5e-3)
        np.testing.assert_allclose(np.array(c["accel"]["correction"]) @ c["accel"]["matrix"],
                                   np.eye(3), atol=1e-9)
        np.testing.assert_allclose(c["gyro"]["slope"], truth["gyro_slope"], rtol=0.05)
        np.testing.assert_allclose(c["gyro"]["bias_0c"], truth["gyro_bias_0c"], atol=3e-4)
    assert main(["sensors", "calibrate", "--gyro-seconds", "0"]) == 2
    assert "must be > 0" in capsys.readouterr().err
