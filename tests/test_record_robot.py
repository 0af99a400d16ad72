"""Real-robot logs through the archive: the on-board logger's 100 Hz CSV (mapped by a mapping
file) and the motor controller's 15.7 ms current export become channels like a simulated run's."""

import math

import numpy as np
import pytest

from bench.errors import UserInputError
from bench.record import import_robot, open_archive
from bench.record.robot_import import MappingError
from bench.sensors import SensorSuite

SCALES = SensorSuite().scales
MAPPING = """\
[logger]
time_column = "t_ms"
time_scale = 0.001

[columns]
pot = "sensors.pot_adc"
enc = "sensors.enc_counts"
gz1 = "sensors.imu1_gz"
th1_deg = { to = "telemetry.est_theta1", scale = 0.017453292519943295 }
state = "telemetry.fsm_state"

[current]
column = "Current Actual Value Averaged [A]"
period_s = 0.0157
start_s = 0.25
"""


def _logs(tmp_path, n=300, t0_ms=12000):
    t = np.arange(n) * 0.01
    theta1 = 0.3 * np.cos(2 * math.pi * 0.5 * t)
    theta2 = 0.2 * np.sin(2 * math.pi * 0.5 * t)
    pot = SCALES["pot_adc"].to_counts(theta1)
    enc = SCALES["enc_counts"].to_counts(theta2)
    gz = SCALES["imu1_gz"].to_counts(-0.3 * math.pi * np.sin(math.pi * t))
    deg = np.round(np.degrees(theta1), 4)
    state = (t > 1.0).astype(int) + 3
    lines = ["# OpenLog capture", "t_ms,pot,enc,gz1,th1_deg,state,battery_v"]
    lines += [f"{t0_ms + 10 * i},{pot[i]},{enc[i]},{gz[i]},{deg[i]},{state[i]},24.1" for i in range(n)]
    log = tmp_path / "robot.csv"
    log.write_text("\n".join(lines) + "\n")
    amps = np.round(1.5 * np.sin(np.arange(150) * 0.0157 * 3), 4)
    cur = tmp_path / "escon.csv"
    cur.write_text("Current Actual Value Averaged [A]\n" + "\n".join(map(str, amps)) + "\n")
    mp = tmp_path / "map.toml"
    mp.write_text(MAPPING)
    return log, mp, cur, dict(t=t, pot=pot, enc=enc, gz=gz, deg=deg, state=state, amps=amps)


def test_robot_logs_become_channels(tmp_path):
    log, mp, cur, x = _logs(tmp_path)
    out = tmp_path / "robot.mcap"
    r = import_robot(log, mp, out, current=cur)
    assert r["rows"] == 300 and r["current_samples"] == 150
    a = open_archive(out)
    assert a.complete and a.indexed
    t, pot = a.channel("sensors.pot_adc")
    assert np.allclose(t, x["t"], rtol=0, atol=1e-12) and np.array_equal(pot, x["pot"])
    assert np.array_equal(a.channel("sensors.enc_counts")[1], x["enc"])
    _, si = a.channel("sensors_si.pot_adc")
    assert np.array_equal(si, SCALES["pot_adc"].to_si(x["pot"]))
    _, est = a.channel("telemetry.est_theta1")
    assert np.array_equal(est, x["deg"] * 0.017453292519943295)
    assert np.array_equal(a.channel("telemetry.fsm_state")[1], x["state"])
    tc, amps = a.channel("current.motor_current")
    assert np.allclose(np.diff(tc), 0.0157, atol=1e-12) and tc[0] == 0.25
    assert np.array_equal(amps, x["amps"]) and a.unit("current.motor_current") == "A"
    assert a.metadata["source"] == "robot"
    assert "battery_v" not in " ".join(a.channels())


def test_sysid_reads_an_imported_archive(tmp_path):
    from bench.record.reader import sysid_table
    from bench.sysid import logs
    log, mp, cur, x = _logs(tmp_path)
    out = tmp_path / "robot.mcap"
    import_robot(log, mp, out)
    logs.register_reader(".mcap", sysid_table)
    got = logs.read_log(out, [logs.THETA1, logs.THETA2], min_duration=1.0)
    assert np.array_equal(got["theta1"], SCALES["pot_adc"].to_si(x["pot"]))
    assert np.array_equal(got["theta2"], SCALES["enc_counts"].to_si(x["enc"]))


@pytest.mark.parametrize("edit,match", [
    (('"sensors.pot_adc"', '"sensors.pot_ad"'), r"map.toml:6: columns.pot: .*did you mean sensors.pot_adc"),
    (('"sensors.pot_adc"', '"plant.theta1"'), "group must be one of"),
    (('gz1 = "sensors.imu1_gz"', 'gz1 = { to = "sensors.imu1_gz", scale = 2.0 }'), "raw counts"),
    (('time_scale = 0.001', 'time_scale = -1'), "logger.time_scale"),
    (('state = "telemetry.fsm_state"', 'state = "telemetry.est_theta1"'), "mapped twice"),
    (('period_s = 0.0157', 'perid_s = 0.0157'), "current.perid_s: unknown key"),
])
def test_mapping_mistakes_are_named(tmp_path, edit, match):
    log, mp, cur, _ = _logs(tmp_path)
    mp.write_text(MAPPING.replace(*edit))
    with pytest.raises(MappingError, match=match):
        import_robot(log, mp, tmp_path / "o.mcap", current=cur)


def test_log_mistakes_are_named(tmp_path):
    log, mp, cur, _ = _logs(tmp_path)
    text = log.read_text().splitlines()
    bad = text[:]
    bad[10] = bad[10].replace(bad[10].split(",")[1], "2000.5", 1)
    log.write_text("\n".join(bad) + "\n")
    with pytest.raises(UserInputError, match="not a whole number"):
        import_robot(log, mp, tmp_path / "o.mcap")
    bad = text[:]
    bad[20] = "11990," + bad[20].split(",", 1)[1]
    log.write_text("\n".join(bad) + "\n")
    with pytest.raises(UserInputError, match="does not increase at sample 19"):
        import_robot(log, mp, tmp_path / "o.mcap")
    bad = text[:]
    bad[30] = bad[30].replace(",24.1", ",") .replace(bad[30].split(",")[2], "1_0", 1)
    log.write_text("\n".join(bad) + "\n")
    with pytest.raises(UserInputError, match=r"robot.csv:31: column 'enc'"):
        import_robot(log, mp, tmp_path / "o.mcap")
    log.write_text("\n".join(text) + "\n")
    with pytest.raises(UserInputError, match="is an input"):
        import_robot(log, mp, log)
    assert log.read_text() == "\n".join(text) + "\n"


def test_record_cli(tmp_path, capsys):
    import argparse

    from bench.record import cli
    log, mp, cur, _ = _logs(tmp_path)
    ap = argparse.ArgumentParser(prog="bench")
    cli.register(ap.add_subparsers(dest="command"))

    def run(*argv):
        args = ap.parse_args(list(argv))
        return args.func(args)

    out = tmp_path / "r.mcap"
    assert run("record", "import-robot", str(log), "--mapping", str(mp), "--current", str(cur),
               "--out", str(out)) == 0
    assert run("record", "info", str(out)) == 0
    text = capsys.readouterr().out
    assert "whole" in text and "sensors" in text and "300 rows" in text
    broken = tmp_path / "cut.mcap"
    broken.write_bytes(out.read_bytes()[: out.stat().st_size // 2])
    assert run("record", "info", str(broken)) == 0
    assert "CUT SHORT" in capsys.readouterr().out
    assert run("record", "recover", str(broken), "--out", str(tmp_path / "ok.mcap")) == 0
    assert open_archive(tmp_path / "ok.mcap").complete
    with pytest.raises(UserInputError, match="is an input"):
        run("record", "recover", str(broken), "--out", str(broken))


def test_the_documented_mapping_example_loads(tmp_path):
    from pathlib import Path

    from bench.record.robot_import import load_mapping
    doc = (Path(__file__).resolve().parents[1] / "docs" / "recording.md").read_text()
    block = doc.split("```toml\n", 1)[1].split("```", 1)[0]
    mp = tmp_path / "doc.toml"
    mp.write_text(block)
    m = load_mapping(mp)
    assert m["columns"]["pot"] == ("sensors", "pot_adc", 1.0, 0.0)
    assert m["columns"]["duty"][:2] == ("actuators", "motor_duty")
    assert m["current"]["period_s"] == 0.0157


def test_the_dashboard_shows_an_imported_robot_log(tmp_path):
    """A robot log imported as DIR/run.mcap opens like a run: the record reads back and the
    dashboard writes its .rrd (bench view DIR), drawing the robot from the measured angles."""
    import subprocess

    import dashboards
    from bench.record import load_run
    log, mp, cur, x = _logs(tmp_path)
    run = tmp_path / "robot_run"
    run.mkdir()
    import_robot(log, mp, run / "run.mcap", current=cur)
    rec = load_run(run)
    assert np.array_equal(rec.channel("sensors.pot_adc")[1], x["pot"])
    rrd = dashboards.log_run(run)
    from dashboards import viewer
    verify = subprocess.run([viewer.rerun_program(), "rrd", "verify", str(rrd)],
                            capture_output=True, text=True, timeout=120)
    assert verify.returncode == 0, verify.stderr


def test_a_failed_import_leaves_the_old_archive(tmp_path):
    import hashlib
    log, mp, cur, _ = _logs(tmp_path)
    out = tmp_path / "keep.mcap"
    import_robot(log, mp, out, current=cur)
    before = hashlib.md5(out.read_bytes()).hexdigest()
    bad = tmp_path / "bad_map.toml"
    bad.write_text(MAPPING.replace("start_s = 0.25", "start_s = nan"))
    with pytest.raises(MappingError, match="current.start_s"):
        import_robot(log, bad, out, current=cur)
    assert hashlib.md5(out.read_bytes()).hexdigest() == before
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".importing")]
