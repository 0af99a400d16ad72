"""Closed loop at every host rung with the reference firmware; firmware that is silent, garbled,
killed; the run folder and `bench run` / `bench export` as a CI job sees them."""

import csv
import json
import os
import subprocess
import sys
import threading
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from bench.record import load_run
from bench.run import run_scenario
from bench.scenario.builtin import load_scenario
from bench.scenario import load
from bench.transports.pty import LinkedPty

REPO = Path(__file__).resolve().parents[1]
BENCH = [sys.executable, "-m", "bench"]
SHORT = ["scenario.duration=1.0"]


def bench(*args, timeout=120):
    return subprocess.run([*BENCH, *map(str, args)], capture_output=True, text=True, timeout=timeout,
                          cwd=REPO)


@pytest.fixture(scope="module")
def step_runs(tmp_path_factory):
    """position-step-10 for 1 s at sil (twice), process and zenoh."""
    out = {}
    base = tmp_path_factory.mktemp("rungs")
    for name, rung in (("sil", "sil"), ("sil2", "sil"), ("process", "process"), ("zenoh", "zenoh")):
        scn = load_scenario("position-step-10", SHORT)
        out[name] = (run_scenario(scn, rung, base / name), base / name)
    return out


def test_every_host_rung_gives_the_same_record(step_runs):
    digests = {k: v.extra["record_sha256"] for k, (v, _) in step_runs.items()}
    assert len(set(digests.values())) == 1, digests
    for name, (v, _) in step_runs.items():
        assert not v.run_failed, (name, v.reason)
        assert v.answers["answered"] == 100 and v.answers["missing"] == 0


def test_a_busy_machine_gives_the_same_record(step_runs, tmp_path):
    """Three busy processes per core beside the run: the lockstep record (and so the verdict)
    is the one the other runs gave, at the rungs whose firmware is a process of its own."""
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
            for _ in range(3 * (os.cpu_count() or 1))]
    try:
        loaded = {rung: run_scenario(load_scenario("position-step-10", SHORT), rung,
                                     tmp_path / rung, record=False)
                  for rung in ("process", "zenoh")}
    finally:
        for h in hogs:
            h.kill()
            h.wait()
    want = step_runs["sil"][0].extra["record_sha256"]
    for rung, v in loaded.items():
        assert not v.run_failed, (rung, v.reason)
        assert v.extra["record_sha256"] == want, rung


def test_a_different_seed_gives_a_different_record(step_runs, tmp_path):
    v = run_scenario(load_scenario("position-step-10", SHORT, seed=7), "sil", tmp_path / "s7")
    assert v.extra["record_sha256"] != step_runs["sil"][0].extra["record_sha256"]


def test_the_run_folder(step_runs):
    v, folder = step_runs["process"]
    # the archive is the run's one record; rerun's .rrd only when asked
    assert set(os.listdir(folder)) == {"scenario.toml", "verdict.json", "junit.xml", "run.mcap",
                                       "firmware.stderr"}
    again = load(folder / "scenario.toml")
    assert again.duration == 1.0 and again.name == "position-step-10"
    doc = json.loads((folder / "verdict.json").read_text())
    assert set(doc) >= {"passed", "reason", "measurements", "scenario", "firmware", "seed", "bench_s",
                        "wall_s", "answers"}
    assert doc["firmware"] == "process" and doc["bench_s"] == pytest.approx(1.0)
    for m in doc["measurements"]:
        assert set(m) >= {"name", "value", "unit", "low", "high", "passed"}
    cases = ET.parse(folder / "junit.xml").getroot().findall(".//testcase")
    assert [c.get("name") for c in cases] == ["run", *(m["name"] for m in doc["measurements"])]
    rec = load_run(folder)
    assert rec.digest() == v.extra["record_sha256"]


def test_export_plant_channel_as_csv(step_runs, tmp_path):
    _, folder = step_runs["sil"]
    out = tmp_path / "plant.csv"
    r = bench("export", folder, "--channel", "plant", "--csv", out)
    assert r.returncode == 0, r.stderr
    rows = list(csv.reader(out.open()))
    rec = load_run(folder)
    assert rows[0][0] == "t" and rows[0][1:] == list(rec.group_names("plant"))
    assert len(rows) - 1 == 100
    t, th = rec.channel("plant.theta2")
    assert float(rows[50][rows[0].index("theta2")]) == th[49]
    r = bench("export", folder, "--channel", "nope", "--csv", tmp_path / "x.csv")
    assert r.returncode == 2 and "nope" in r.stderr
    r = bench("export", folder, "--csv", folder / "run.mcap")
    assert r.returncode == 2


def test_bench_run_exit_codes(tmp_path):
    ok = bench("run", "position-step-10", "--out", tmp_path / "ok")
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert "PASSED" in ok.stdout and "steady_state_error" in ok.stdout
    fail = bench("run", "position-step-10",
                 "--set", "measurements.time_constant.high=10", "--out", tmp_path / "fail")
    assert fail.returncode == 1 and "FAIL  time_constant" in fail.stdout
    bad = bench("run", "position-step-10", "--set", "plant.nope=1", "--out", tmp_path / "bad")
    assert bad.returncode == 2 and "plant.nope" in bad.stderr and "Traceback" not in bad.stderr
    assert not (tmp_path / "bad").exists()
    clash = tmp_path / "afile"
    clash.write_text("x")
    r = bench("run", "position-step-10", "--out", clash)
    assert r.returncode == 2 and "is a file" in r.stderr


def test_silent_program_on_a_serial_port(tmp_path):
    with LinkedPty() as link:  # nobody on the far end
        t0 = time.monotonic()
        r = bench("run", "position-step-10", "--firmware", f"serial:{link.a_path}",
                  "--set", "loop.handshake_timeout=1.0", "--out", tmp_path / "silent")
        took = time.monotonic() - t0
    assert r.returncode == 1, r.stdout + r.stderr
    assert "firmware silent" in r.stdout
    assert took < 15
    assert json.loads((tmp_path / "silent" / "verdict.json").read_text())["passed"] is False


def test_garbage_on_a_serial_port(tmp_path):
    with LinkedPty() as link:
        stop = threading.Event()

        def babble():
            import random

            import serial
            rng = random.Random(1)
            port = serial.serial_for_url(link.b_path, baudrate=1_000_000)
            while not stop.is_set():
                port.write(bytes(rng.randrange(256) for _ in range(64)))
                time.sleep(0.005)
            port.close()
        th = threading.Thread(target=babble, daemon=True)
        th.start()
        try:
            r = bench("run", "position-step-10", "--firmware", f"serial:{link.a_path}",
                      "--set", "loop.handshake_timeout=1.0", "--out", tmp_path / "garbage")
        finally:
            stop.set()
            th.join(2)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "firmware sends garbage" in r.stdout


def _faults_file(tmp_path, text):
    p = tmp_path / "faults.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("rung", ["process", "zenoh"])
def test_kill_firmware_mid_run_loses_it_with_the_record_up_to_then(tmp_path, rung):
    scn = load_scenario("position-step-10").add_faults_from(
        _faults_file(tmp_path, '[[faults]]\nkind = "kill_firmware"\nstart = 1.5\n'))
    v = run_scenario(scn, rung, tmp_path / "run")
    assert v.run_failed and not v.passed
    assert "firmware lost" in v.reason and "SIGKILL" in v.reason
    assert 1.5 <= v.bench_s <= 2.0            # within 0.5 s of bench time
    rec = load_run(tmp_path / "run")
    t, _ = rec.channel("plant.theta2")
    assert len(t) == round(v.bench_s * 100) + 1 or len(t) == round(v.bench_s * 100)
    ta, _ = rec.channel("actuators.motor_duty")
    assert len(ta) == 150                       # every frame before the kill was answered and kept
    assert any(e["kind"] == "run_failed" for e in rec.events)


def test_freeze_firmware(tmp_path):
    """Lockstep waits out a frozen firmware it knows is alive (bench time stands still); real
    time does not (its deadlines are its point). Limits are generous: a loaded machine may skip
    a few frames of real time, but not 50 in a row, and the freeze lasts far longer than that."""
    short = _faults_file(tmp_path, '[[faults]]\nkind = "freeze_firmware"\nstart = 1.0\nduration = 1.5\n')
    v = run_scenario(load_scenario("position-step-10", ["scenario.duration=1.5"]).add_faults_from(short),
                     "process", tmp_path / "a", record=False)
    assert not v.run_failed, v.reason          # 1.5 s frozen: far beyond the answer timeout
    rt = run_scenario(load_scenario("position-step-10", ["scenario.duration=3.0", "loop.lost_after=50"]
                                    ).add_faults_from(short), "process", tmp_path / "b", realtime=True,
                      record=False)
    assert rt.run_failed and "no answer for 50 frames" in rt.reason, rt.reason
    assert 1.0 < rt.bench_s <= 2.5


def test_firmware_faults_need_an_owned_process(tmp_path):
    f = _faults_file(tmp_path, '[[faults]]\nkind = "kill_firmware"\nstart = 1.0\n')
    r = bench("run", "position-step-10", "--firmware", "sil", "--faults", f, "--out", tmp_path / "x")
    assert r.returncode == 2 and "owns" in r.stderr
    bad = _faults_file(tmp_path, '[[faults]]\nkind = "freeze_firmware"\nstart = 1.0\n')
    r = bench("run", "position-step-10", "--firmware", "process", "--faults", bad, "--out", tmp_path / "y")
    assert r.returncode == 2 and "duration" in r.stderr


def test_faults_starting_and_ending_are_events(tmp_path):
    f = _faults_file(tmp_path, '[[faults]]\nkind = "bias"\ntarget = "pot"\ncounts = 30\n'
                               'start = 0.5\nduration = 0.5\n')
    run_scenario(load_scenario("position-step-10", ["scenario.duration=1.2"]).add_faults_from(f), "sil", tmp_path / "r")
    ev = [e for e in load_run(tmp_path / "r").events if e["kind"].startswith("fault_")]
    assert [(e["kind"], e["t"], e["fault"], e["target"]) for e in ev] == [
        ("fault_start", 0.5, "bias", "pot"), ("fault_end", 1.0, "bias", "pot")]


def test_can_rung_with_a_firmware_on_the_bus(tmp_path):
    """can:INTERFACE:CHANNEL: a firmware the bench does not own, here a Python one on python-can's
    virtual bus in this process (the slcan path is the transport tests' job)."""
    from bench.transports import open_transport
    from tests.loop_firmware import PyFirmware
    channel = f"rung-{os.getpid()}-{time.monotonic_ns()}"
    fw = PyFirmware(open_transport("can", role="firmware", interface="virtual", channel=channel))
    fw.start()
    try:
        scn = load_scenario("position-step-10", ["scenario.duration=0.5",
                                                 "measurements.steady_state_error.high=90"])
        v = run_scenario(scn, f"can:virtual:{channel}", tmp_path / "can", record=False)
    finally:
        fw.stopped.set()
        fw.join(2)
    assert not v.run_failed, v.reason
    assert v.answers["answered"] == 50 and v.answers["missing"] == 0


def test_run_suite_writes_one_junit_for_all(tmp_path):
    junit = tmp_path / "all.xml"
    r = bench("run-suite", "position-step-10", "dither-2", "--out", tmp_path / "suite",
              "--junit", junit, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "2 passed, 0 failed" in r.stdout
    suites = ET.parse(junit).getroot().findall("testsuite")
    assert [s.get("name") for s in suites] == ["position-step-10@sil", "dither-2@sil"]
    assert (tmp_path / "suite" / "dither-2" / "verdict.json").is_file()
    r = bench("run-suite", "position-step-10", "--set", "measurements.time_constant.high=1",
              "--out", tmp_path / "suite2", "--junit", tmp_path / "b.xml", timeout=300)
    assert r.returncode == 1 and "0 passed, 1 failed" in r.stdout


def test_a_freeze_in_lockstep_leaves_the_record_the_same_at_both_owned_rungs(tmp_path):
    """The firmware's only clock in lockstep is the frames' bench time: a 0.3 s stall of its
    process (shorter than the answer timeout) must not change what it does, at either rung."""
    f = _faults_file(tmp_path, '[[faults]]\nkind = "freeze_firmware"\nstart = 0.5\nduration = 0.3\n')
    digests = {}
    for rung in ("process", "zenoh"):
        v = run_scenario(load_scenario("position-step-10", ["scenario.duration=1.0"]).add_faults_from(f),
                         rung, tmp_path / rung, record=False)
        assert not v.run_failed, (rung, v.reason)
        digests[rung] = v.extra["record_sha256"]
    assert digests["process"] == digests["zenoh"]


class _StallOnce:
    """A listener that holds the bench for `seconds` at its first block of frames: in lockstep
    the firmware then waits for a frame that is late by the wall clock."""

    def __init__(self, seconds: float):
        self.seconds, self.stalled = seconds, False

    def block(self, b):
        if not self.stalled:
            self.stalled = True
            time.sleep(self.seconds)


def test_a_bench_that_stalls_in_lockstep_leaves_the_zenoh_hosts_answers_the_same(tmp_path):
    """The zenoh host's recv times out again and again while the bench stalls between frames
    (0.3 s, six times what its watchdog allows: wd_periods = 5 frames). In lockstep that is no
    silence of the bench's (the frames' bench time is the firmware's clock): the record is the
    unstalled run's."""
    digests = []
    for i, listeners in enumerate(([], [_StallOnce(0.3)])):
        v = run_scenario(load_scenario("position-step-10", ["scenario.duration=2.5"]), "zenoh",
                         tmp_path / str(i), record=False, listeners=listeners)
        assert not v.run_failed, v.reason
        digests.append(v.extra["record_sha256"])
    assert listeners[0].stalled and digests[0] == digests[1]


def test_bad_input_is_found_before_any_run(tmp_path):
    bad = tmp_path / "badch.toml"
    bad.write_text('[scenario]\nduration = 1\n[[measurements]]\nname = "x"\nfrom = "max(plant.F_nope)"\nhigh = 1\n')
    r = bench("run", bad, "--out", tmp_path / "a")
    assert r.returncode == 2 and "plant.F_nope" in r.stderr and str(bad) in r.stderr
    assert not (tmp_path / "a").exists()                  # no half-written run folder
    r = bench("run-suite", "dither-2", bad, "--out", tmp_path / "s", "--junit", tmp_path / "j.xml")
    assert r.returncode == 2 and "plant.F_nope" in r.stderr
    assert not (tmp_path / "s").exists()                  # dither-2 did not run first
    for args, what in ((["--set", "scenario.duration=0.001"], "shorter than one frame"),
                       (["--set", "scenario.name=../x"], "names the run's folder"),
                       (["--firmware", "sil:"], "takes no argument"),
                       (["--viewer", "--web-port", "9000"], "--web-port is for --serve")):
        r = bench("run", "position-step-10", *args, "--out", tmp_path / "b")
        assert r.returncode == 2 and what in r.stderr, (args, r.stderr)


def test_a_run_never_writes_over_its_own_scenario(tmp_path):
    v = run_scenario(load_scenario("position-step-10", SHORT), "sil", tmp_path / "r", record=False)
    src = tmp_path / "r" / "scenario.toml"
    before = src.read_text()
    r = bench("run", src, "--set", "scenario.duration=0.5", "--out", tmp_path / "r")
    assert r.returncode == 2 and "over its input" in r.stderr
    assert src.read_text() == before
