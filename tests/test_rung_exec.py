"""`--firmware exec:CMD`: any firmware program, started and owned by the bench on a pty it makes
(bench/loop/rungs.py): the same record as `process` for the reference program, a program of
another kind (Python), kill and freeze faults, nothing left behind, bad commands refused."""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
import textwrap

import pytest

from bench.firmware import firmware_paths
from bench.run import run_scenario
from bench.scenario.builtin import load_scenario
from tests.procs import ROOT, bench, descendants, left_behind, sigkill_and_reap, wait_for_descendant

SHORT = ["scenario.duration=1.0"]


def _fw_cmd(extra: str = "{set}") -> str:
    return f"exec:{shlex.quote(str(firmware_paths()['brachiator_fw']))} --port {{port}} {extra}"


def test_the_reference_program_through_exec_gives_process_s_record(tmp_path):
    scn = load_scenario("position-step-10", SHORT)
    ours = run_scenario(scn, _fw_cmd(), tmp_path / "exec")
    ref = run_scenario(scn, "process", tmp_path / "process")
    assert not ours.run_failed and not ref.run_failed, (ours.reason, ref.reason)
    assert ours.answers["answered"] == 100 and ours.answers["missing"] == 0
    assert ours.extra["record_sha256"] == ref.extra["record_sha256"]
    assert ours.firmware.startswith("exec:")
    assert (tmp_path / "exec" / "firmware.stderr").is_file()
    assert (tmp_path / "exec" / "firmware.stdout").is_file()


def test_a_python_firmware_program_and_its_stderr_kept(tmp_path):
    """Not the bench's program: the test suite's Python firmware (the reference core behind its
    own serial HAL), started with {port}; what it prints on stderr stays in the run folder."""
    script = tmp_path / "my_fw.py"
    script.write_text(textwrap.dedent("""
        import sys
        print("my_fw: starting", file=sys.stderr, flush=True)
        from tests.hostile_firmware import main
        sys.exit(main(sys.argv[1:]))
    """))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = f"exec:{shlex.quote(sys.executable)} {script} --port {{port}} --abuse good {{set}}"
    proc = subprocess.run([sys.executable, "-m", "bench", "run", "position-step-10",
                           "--firmware", cmd, "--out", str(tmp_path / "run")],
                          capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "my_fw: starting" in (tmp_path / "run" / "firmware.stderr").read_text()


def test_kill_and_freeze_faults_act_on_the_program(tmp_path):
    kill = tmp_path / "kill.toml"
    kill.write_text('[[faults]]\nkind = "kill_firmware"\nstart = 0.5\n')
    v = run_scenario(load_scenario("position-step-10", SHORT).add_faults_from(kill), _fw_cmd(),
                     tmp_path / "k", record=False)
    assert v.run_failed and "firmware lost" in v.reason and "SIGKILL" in v.reason, v.reason
    assert 0.5 <= v.bench_s <= 0.55                  # within a few frames of the kill
    freeze = tmp_path / "freeze.toml"
    freeze.write_text('[[faults]]\nkind = "freeze_firmware"\nstart = 0.3\nduration = 1.0\n')
    v = run_scenario(load_scenario("position-step-10", SHORT).add_faults_from(freeze), _fw_cmd(),
                     tmp_path / "f", record=False)
    assert not v.run_failed, v.reason                 # lockstep waits out a frozen, living program


@pytest.mark.timeout(240)
def test_a_killed_bench_takes_the_program_and_its_children_with_it(tmp_path):
    """The program knows no lifeline: the bench starts it in its own process group and a watcher
    ends that group (here the program and a `sleep` it started) when the bench is gone."""
    script = tmp_path / "fw_with_child.sh"
    script.write_text(f"#!/bin/sh\nsleep 313 &\nexec {shlex.quote(str(firmware_paths()['brachiator_fw']))} --port \"$1\"\n")
    script.chmod(0o755)
    err = open(tmp_path / "bench.stderr", "w")
    proc = bench("run", "damper", "--firmware", f"exec:{script} {{port}}",
                 "--set", "scenario.duration=600", "--set", "loop.answer_timeout=30",
                 "--out", str(tmp_path / "run"), stdout=subprocess.DEVNULL, stderr=err)
    try:
        for needle in ("brachiator_fw", "sleep 313", "bench.lifeline --watch"):
            wait_for_descendant(proc, needle)        # the watcher too (it starts after the program)
        kids = descendants(proc.pid)
        sigkill_and_reap(proc)
        left = left_behind(kids)
        assert not left, f"still running after the bench was killed: {left}"
    finally:
        if proc.poll() is None:
            sigkill_and_reap(proc)
        err.close()


@pytest.mark.parametrize("firmware, says", [
    ("exec:", "your firmware program"),
    ("exec:/bin/true --port", "{port}"),
    ("exec:/no/such/program --port {port}", "not an executable file"),
    ("exec:no-such-program-xyz {port}", "not on PATH"),
    ("exec:'unclosed {port}", "cannot split"),
])
def test_a_bad_command_is_refused_before_any_work(tmp_path, firmware, says):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "bench", "run", "position-step-10",
                           "--firmware", firmware, "--out", str(out)],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert says in proc.stderr and "Traceback" not in proc.stderr
    assert not out.exists()
