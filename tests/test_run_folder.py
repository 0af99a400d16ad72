"""A run folder holds one run, whole: locked while a run writes it, never reused silently, never
emptied of anything a run did not write, never holding an input of the run; empty output paths
are refused; an interrupted run-suite still writes its JUnit file (issue 13)."""

import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from bench.files import FolderBusyError, FolderLock, OutputPathError
from bench.run import run_scenario
from bench.record import open_archive
from bench.scenario.builtin import load_scenario

REPO = Path(__file__).resolve().parents[1]
BENCH = [sys.executable, "-m", "bench"]
SHORT = ["scenario.duration=3.0"]   # the scenario's own: the shortest that passes
# Runs that must still be going while a test acts on them are paced by the wall clock (real
# time): a lockstep run's wall time shrinks as the bench gets faster (120 s of bench time take
# under a second at the native lane's 150x), a real-time run's does not.
LONG = ["scenario.duration=6", "scenario.realtime=true"]   # six seconds of wall time, whatever the speed
MID = ["scenario.duration=3", "scenario.realtime=true"]    # three: long enough to be interrupted


def bench(*args, cwd=REPO, timeout=180):
    return subprocess.run([*BENCH, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd)


def start(*args):
    return subprocess.Popen([*BENCH, *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=REPO)


def wait_for(path: Path, proc, timeout=120.0) -> None:
    """Until `path` exists: a run writes scenario.toml once it holds its folder's lock."""
    t_end = time.monotonic() + timeout
    while not path.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < t_end, f"{path} never appeared"
        time.sleep(0.05)


def test_a_second_run_on_a_folder_being_written_is_refused(tmp_path):
    out = tmp_path / "run"
    first = start("run", "position-step-10", "--set", LONG[0], "--set", LONG[1], "--out", out)
    try:
        wait_for(out / "scenario.toml", first)
        second = bench("run", "position-step-10", "--set", SHORT[0], "--out", out)
        assert first.poll() is None, "the first run ended before the second one was refused"
        assert second.returncode == 2, second.stdout + second.stderr
        assert f"--out {out}: a run is writing this folder" in second.stderr
        assert "Traceback" not in second.stderr
        second = bench("run", "position-step-10", "--set", SHORT[0], "--replace", "--out", out)
        assert second.returncode == 2 and "a run is writing this folder" in second.stderr
        stdout, stderr = first.communicate(timeout=600)
    finally:
        if first.poll() is None:
            first.kill()
            first.communicate()
    assert first.returncode == 0, stdout + stderr
    assert "PASSED" in stdout
    archive = open_archive(out / "run.mcap")        # the first run's record, whole
    assert archive.partial is None
    assert archive.metadata["scenario"] == "position-step-10"
    assert archive.result["bench_s"] == pytest.approx(6.0)


def test_the_lock_holds_in_one_process_too(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    with FolderLock(out):
        with pytest.raises(FolderBusyError, match="a run is writing this folder"):
            run_scenario(load_scenario("position-step-10", SHORT), "sil", out, record=False)
    assert os.listdir(out) == []
    v = run_scenario(load_scenario("position-step-10", SHORT), "sil", out, record=False)
    assert not v.run_failed       # released with the block: the folder is free again


def test_a_sigkilled_run_leaves_its_folder_free(tmp_path):
    out = tmp_path / "run"
    proc = start("run", "position-step-10", "--set", LONG[0], "--set", LONG[1], "--out", out)
    try:
        wait_for(out / "scenario.toml", proc)
    finally:
        proc.kill()
        proc.communicate()
    with FolderLock(out):        # the kernel dropped the dead run's lock
        pass
    r = bench("run", "position-step-10", "--set", SHORT[0], "--replace", "--out", out)
    assert r.returncode == 0, r.stdout + r.stderr


def test_an_earlier_run_is_refused_and_replace_leaves_no_stale_file(tmp_path):
    out = tmp_path / "run"
    run_scenario(load_scenario("position-step-10", SHORT), "sil", out, record=False)
    before = sorted(os.listdir(out))
    stale = [out / "firmware.stderr", out / ".record.npz.k2j4.tmp", out / ".run.mcap.reserve"]
    for p in stale:                 # what another rung, a crash or a full disk leaves
        p.write_text("old\n")
    r = bench("run", "position-step-10", "--set", SHORT[0], "--out", out)
    assert r.returncode == 2, r.stdout + r.stderr
    assert f"--out {out}: holds an earlier run" in r.stderr and "--replace" in r.stderr
    assert all(p.is_file() for p in stale)             # refused: nothing touched
    r = bench("run", "position-step-10", "--set", SHORT[0], "--replace", "--out", out)
    assert r.returncode == 0, r.stdout + r.stderr
    assert not any(p.exists() for p in stale)
    assert set(before) <= set(os.listdir(out))


def test_replace_never_deletes_what_a_run_did_not_write(tmp_path):
    out = tmp_path / "home"
    out.mkdir()
    (out / ".bashrc").write_text("alias x=y\n")
    (out / "notes").mkdir()
    (out / "verdict.json").write_text("{}\n")     # a run's name, among other files
    for args in ([], ["--replace"]):
        r = bench("run", "position-step-10", "--set", SHORT[0], *args, "--out", out)
        assert r.returncode == 2, (args, r.stdout + r.stderr)
        assert f"--out {out}:" in r.stderr and ".bashrc" in r.stderr, r.stderr
    assert "deletes only a run's files" in r.stderr
    assert sorted(os.listdir(out)) == [".bashrc", "notes", "verdict.json"]
    with pytest.raises(OutputPathError, match="not empty"):
        run_scenario(load_scenario("position-step-10", SHORT), "sil", out, record=False)


def test_no_input_of_the_run_inside_its_folder(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    faults = out / "scenario.toml"       # the case: --faults D/scenario.toml --out D
    faults.write_text('[[faults]]\nkind = "stuck"\ntarget = "pot"\nstart = 0.2\nduration = 0.1\n')
    text = faults.read_text()
    for args in ([], ["--replace"]):
        r = bench("run", "position-step-10", "--set", SHORT[0], "--faults", faults, *args,
                  "--out", out)
        assert r.returncode == 2, r.stdout + r.stderr
        assert f"holds {faults}, an input of this run" in r.stderr
    assert faults.read_text() == text and os.listdir(out) == ["scenario.toml"]
    params = tmp_path / "p" / "verdict.json"   # a parameter file under a run file's name
    params.parent.mkdir()
    params.write_text('{"parameters": {"t_close": 0.1}}\n')
    r = bench("run", "position-step-10", "--set", SHORT[0], "--set",
              f"plant.params_file={params}", "--out", params.parent)
    assert r.returncode == 2 and f"holds {params}, an input of this run" in r.stderr, r.stderr
    assert params.read_text() == '{"parameters": {"t_close": 0.1}}\n'


@pytest.mark.parametrize("args", [
    ["run", "position-step-10", "--out", ""],
    ["run-suite", "position-step-10", "--out", ""],
    ["run-suite", "position-step-10", "--out", "suite", "--junit", ""],
    ["export", str(REPO), "--csv", ""],
    ["replay", str(REPO), "--firmware", "sil", "--json-out", ""],
    ["record", "recover", "x.mcap", "--out", ""],
    ["sysid", "double-pendulum-release", "--log", "x.csv", "--json-out", ""],
])
def test_empty_output_paths_are_refused(tmp_path, args):
    r = bench(*args, cwd=tmp_path)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "an empty path" in r.stderr and "Traceback" not in r.stderr
    assert os.listdir(tmp_path) == []           # nothing written into the current folder


def test_junit_inside_a_run_folder_is_refused(tmp_path):
    junit = tmp_path / "suite" / "position-step-10" / "verdict.json"
    r = bench("run-suite", "position-step-10", "--set", SHORT[0], "--out", tmp_path / "suite",
              "--junit", junit)
    assert r.returncode == 2 and "inside the run folder" in r.stderr, r.stdout + r.stderr
    assert not (tmp_path / "suite").exists()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_an_interrupted_suite_writes_its_junit(tmp_path, sig):
    junit = tmp_path / "junit.xml"
    proc = subprocess.Popen([*BENCH, "run-suite", "position-step-10", "position-step-20",
                             "--set", MID[0], "--set", MID[1], "--out", str(tmp_path / "suite"),
                             "--junit", str(junit)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO,
                            # a shell's background job may start with SIGINT ignored
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        lines = []
        while not (lines and lines[-1].startswith("[2/2]")):
            line = proc.stdout.readline()
            assert line, (lines, proc.communicate())
            lines.append(line)
        assert "PASSED" in lines[-2]
        proc.send_signal(sig)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, stdout + stderr
    assert junit.is_file(), stdout + stderr
    suites = ET.parse(junit).getroot().findall("testsuite")
    assert [s.get("name") for s in suites] == ["position-step-10@sil", "position-step-20@sil"]
    assert suites[0].get("failures") == "0" and suites[0].findall(".//failure") == []
    errors = suites[1].findall(".//error")
    assert suites[1].get("errors") == "1" and [e.get("message") for e in errors] == ["interrupted"]
