"""A closed-loop run's archive feeds the rest of the bench: the record reads back from run.mcap
alone, and system identification fits the plant's friction from the run's own sensor counts."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from bench.record import load_run
from bench.run import run_scenario
from bench.scenario.builtin import load_scenario

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def release_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("release") / "run"
    v = run_scenario(load_scenario("free-release"), "sil", out)
    assert v.passed, v.full_reason()
    return out, v


def test_the_record_reads_back_from_the_archive_alone(release_run, tmp_path):
    out, v = release_run
    only = tmp_path / "only_mcap"
    only.mkdir()
    shutil.copy(out / "run.mcap", only / "run.mcap")
    assert load_run(only).digest() == v.extra["record_sha256"]


def test_sysid_fits_friction_from_a_closed_loop_run(release_run, tmp_path):
    out, _ = release_run
    r = subprocess.run([sys.executable, "-m", "bench", "sysid", "double-pendulum-release",
                        "--log", str(out / "run.mcap"), "--json-out", str(tmp_path / "est.json")],
                       capture_output=True, text=True, cwd=REPO, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    est = json.loads((tmp_path / "est.json").read_text())
    got = {k: v["value"] for k, v in est["estimates"].items()} if "estimates" in est else est
    truth = {"Fc1": 0.255, "fv1": 0.15, "Fc2": 0.3, "fv2": 0.25}   # the plant's defaults
    for name, value in truth.items():
        assert got[name] == pytest.approx(value, rel=0.15), (name, got[name])


def test_sysid_refuses_a_cut_short_archive_unless_allowed(release_run, tmp_path):
    out, _ = release_run
    cut = tmp_path / "run.mcap"
    data = (out / "run.mcap").read_bytes()
    cut.write_bytes(data[:int(len(data) * 0.8)])
    args = [sys.executable, "-m", "bench", "sysid", "double-pendulum-release", "--log", str(cut),
            "--json-out", str(tmp_path / "est.json")]
    r = subprocess.run(args, capture_output=True, text=True, cwd=REPO, timeout=600)
    assert r.returncode == 1, r.stdout + r.stderr
    assert f"{cut} is partial: cut short" in r.stderr and "--allow-partial" in r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "est.json").exists()
    r = subprocess.run([*args, "--allow-partial"], capture_output=True, text=True, cwd=REPO,
                       timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "warning:" in r.stderr and "is partial" in r.stderr
    assert (tmp_path / "est.json").is_file()
