"""Protocol abuse fails a run: the reference core with one abuse on top (tests/hostile_firmware.py)
swings and catches on the damper, yet the verdict fails, naming the abuse."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from bench.transports.pty import LinkedPty

REPO = Path(__file__).resolve().parents[1]


def run_against(abuse, out, *extra):
    with LinkedPty() as link:
        fw = subprocess.Popen([sys.executable, "-m", "tests.hostile_firmware", "--port", link.b_path,
                               "--abuse", abuse], cwd=REPO, stderr=subprocess.PIPE)
        try:
            r = subprocess.run([sys.executable, "-m", "bench", "run", "damper", "--firmware",
                                f"serial:{link.a_path}", "--set", "loop.handshake_timeout=30",
                                "--set", "loop.answer_timeout=30", *extra, "--out", out],
                               cwd=REPO, capture_output=True, text=True, timeout=300)
        finally:
            fw.kill()
            fw.wait(10)
    return r, json.loads((out / "verdict.json").read_text())


def test_the_core_behind_the_hostile_program_catches(tmp_path):
    r, v = run_against("good", tmp_path / "good")
    assert r.returncode == 0 and v["passed"], r.stdout + r.stderr


@pytest.mark.parametrize("abuse,match", [
    ("duplicate", "a second answer to frame 0"),
    ("reset", "an unexpected RESET from the firmware mid-run"),
    ("unsent_telemetry", "telemetry for frame 4000000000, which the bench never sent"),
])
def test_each_abuse_fails_the_run_naming_it(tmp_path, abuse, match):
    r, v = run_against(abuse, tmp_path / abuse)
    assert r.returncode == 1 and not v["passed"], r.stdout
    assert "abuses the protocol" in v["reason"] and match in v["reason"], v["reason"]
    assert match in r.stdout


def test_a_tolerated_abuse_is_counted_and_passes(tmp_path):
    r, v = run_against("duplicate", tmp_path / "dup", "--set", "loop.allow_duplicates=true")
    assert r.returncode == 0 and v["passed"], r.stdout + r.stderr
    assert v["answers"]["duplicated"] == v["answers"]["answered"] == 400


def test_replay_reports_frames_that_do_not_decode(tmp_path):
    """The replay's conversation is the loop's: frames that do not decode are counted and said."""
    run = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "bench", "run", "damper", "--set",
                        "scenario.duration=0.5", "--out", run], cwd=REPO, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode in (0, 1), r.stderr   # a half-second damper run need not pass
    with LinkedPty() as link:
        fw = subprocess.Popen([sys.executable, "-m", "tests.hostile_firmware", "--port", link.b_path,
                               "--abuse", "garbage"], cwd=REPO)
        try:
            rp = subprocess.run([sys.executable, "-m", "bench", "replay", run, "--firmware",
                                 f"serial:{link.a_path}", "--json-out", tmp_path / "replay.json"],
                                cwd=REPO, capture_output=True, text=True, timeout=300)
        finally:
            fw.kill()
            fw.wait(10)
    out = json.loads((tmp_path / "replay.json").read_text())
    assert out["malformed"] == 50, out
    assert "did not decode" in rp.stdout, rp.stdout
