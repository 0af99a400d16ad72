"""`bench replay`: a recorded run replayed at sil and process matches (exit 0); a changed
firmware gain differs (exit 1) at the frame and signal a direct drive of the core finds first;
bad input exits 2."""

import shutil
from pathlib import Path

import pytest

from bench import cli
from bench.firmware.settings import firmware_config
from bench.run import run_scenario
from bench.record import open_archive
from bench.scenario.builtin import load_scenario
from bench.scenario import load
from protocols import codec, frames

SHORT = ["scenario.duration=1.0"]


def bench(*argv) -> int:
    """bench.cli.main with the replay command registered (whether or not the CLI lists it yet)."""
    mods = cli.COMMAND_MODULES
    if "bench.replay_cli" not in mods:
        cli.COMMAND_MODULES = [*mods, "bench.replay_cli"]
    try:
        return cli.main([str(a) for a in argv])
    finally:
        cli.COMMAND_MODULES = mods


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    """A 1 s position-step-10 run at sil, recorded (run.mcap)."""
    out = tmp_path_factory.mktemp("replay") / "run"
    v = run_scenario(load_scenario("position-step-10", SHORT), "sil", out)
    assert not v.run_failed, v.reason
    return out


def first_difference_by_hand(run_dir: Path, changes: dict):
    """Drive the core directly (no link, no rung) with the recorded frames and changed settings;
    the first seq whose ACTUATORS payload differs from the recording, with both decoded frames."""
    from bench.firmware import FirmwareCore
    cfg = firmware_config(load(run_dir / "scenario.toml").firmware)
    core = FirmwareCore({**cfg, **changes})
    recorded_answers = {}
    sensors = []
    for _, direction, payload in open_archive(run_dir / "run.mcap").frames():
        kind, values = codec.decode(frames.unpack(payload))
        if direction == "to_firmware" and kind == "control" and values["message"] in ("HELLO", "START"):
            core.control(payload)
        elif direction == "to_firmware" and kind == "sensors":
            sensors.append(payload)
        elif kind == "actuators":
            recorded_answers.setdefault(values["seq"], payload)
    for payload in sensors:
        seq = codec.decode(frames.unpack(payload))[1]["seq"]
        mine = dict(core.step(payload))["actuators"]
        if mine != recorded_answers[seq]:
            return seq, codec.decode(frames.unpack(recorded_answers[seq]))[1], \
                codec.decode(frames.unpack(mine))[1]
    return None


@pytest.mark.parametrize("rung", ["sil", "process"])
def test_replay_of_an_unchanged_firmware_matches(recorded, rung, capsys):
    assert bench("replay", recorded, "--firmware", rung) == 0
    out = capsys.readouterr().out
    assert "replay matches: 100 frames" in out and "run.mcap" in out


@pytest.mark.parametrize("rung", ["sil", "process"])
def test_replay_with_another_gain_differs_at_the_first_changed_answer(recorded, rung, tmp_path, capsys):
    import json
    report = tmp_path / "replay.json"
    code = bench("replay", recorded, "--firmware", rung, "--set", "firmware.config.pid_kp=30",
                 "--json-out", report)
    assert code == 1
    seq, was, now = first_difference_by_hand(recorded, {"pid_kp": 30.0})
    signal = next(n for n in codec.signals("actuators") if was[n] != now[n])
    doc = json.loads(report.read_text())
    assert doc["matches"] is False and doc["lost"] == ""
    first = doc["first_difference"]
    assert (first["frame"], first["kind"], first["signal"]) == (seq, "actuators", signal)
    assert first["recorded"] == was[signal] and first["replayed"] == now[signal]
    assert first["t"] == pytest.approx(seq / 100.0)
    assert f"frame {seq} " in capsys.readouterr().out


def test_a_gain_that_changes_nothing_still_matches(recorded):
    """The setting goes to the firmware for real: the recorded value itself changes nothing."""
    from bench.firmware import FirmwareCore
    from bench.replay import replay
    kp = FirmwareCore(firmware_config(load(recorded / "scenario.toml").firmware)).config["pid_kp"]
    assert replay(recorded, "sil", [f"firmware.config.pid_kp={kp!r}"]).matches
    assert not replay(recorded, "sil", [f"firmware.config.pid_kp={kp * 1.5!r}"]).matches


def test_telemetry_compared_on_request(recorded):
    from bench.replay import replay
    r = replay(recorded, "sil", kinds=("actuators", "telemetry"))
    assert r.matches, r.summary()
    changed = replay(recorded, "sil", ["firmware.config.pid_kp=30"], kinds=("actuators", "telemetry"))
    assert {d.kind for d in changed.differences} == {"actuators", "telemetry"}


def test_silent_firmware_fails_the_replay(recorded, capsys):
    from bench.transports.pty import LinkedPty
    with LinkedPty() as pty:   # nothing on the other end
        code = bench("replay", recorded, "--firmware", f"serial:{pty.b_path}",
                     "--set", "loop.handshake_timeout=0.3")
    assert code == 1
    assert "firmware silent" in capsys.readouterr().out


def test_bad_input_exits_2(recorded, tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    shutil.copy(recorded / "scenario.toml", empty / "scenario.toml")
    cases = [
        ((tmp_path / "nowhere", "--firmware", "sil"), "no such run folder"),
        ((empty, "--firmware", "sil"), "not a run folder"),
        ((recorded, "--firmware", "silk"), "unknown rung"),
        ((recorded, "--firmware", "sil", "--set", "plant.t_close=0.3"), "only firmware.*"),
        ((recorded, "--firmware", "sil", "--set", "firmware.gains.kp=fast"), "firmware.gains.kp"),
        ((recorded, "--firmware", "sil", "--json-out", recorded / "run.mcap"), "--json-out"),
    ]
    for argv, message in cases:
        assert bench("replay", *argv) == 2, argv
        assert message in capsys.readouterr().err, argv
    assert (recorded / "run.mcap").stat().st_size > 0


def test_a_run_without_sensor_frames_exits_2(recorded, tmp_path, capsys):
    from bench.record import McapRecorder
    folder = tmp_path / "noframes"
    folder.mkdir()
    shutil.copy(recorded / "scenario.toml", folder / "scenario.toml")
    rec = McapRecorder(folder / "run.mcap", {})    # a whole archive with rows and no frames
    rec.start({"plant": ("theta1",)}, {}, {})
    rec.row("plant", 0.0, [0.1])
    rec.write_result({"reason": "", "lost": False})
    rec.close()
    assert bench("replay", folder, "--firmware", "sil") == 2
    assert "no sensor frames" in capsys.readouterr().err
