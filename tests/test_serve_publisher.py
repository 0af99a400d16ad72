"""The telemetry publisher as a loop listener (no Zenoh): one sample per frame, in frame order,
a contiguous counter, and every sample equal to its frame of the run's record, at the rungs
where telemetry arrives in different orders relative to the answers; and the CLI as a process."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bench.record import load_run
from bench.run import run_scenario
from bench.scenario.builtin import load_scenario
from bench.serve.publisher import PLANT_SUBSET, Counter, TelemetryPublisher

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("rung", ["sil", "process"])
def test_one_sample_per_frame_equal_to_the_record(rung, tmp_path):
    put = []
    pub = TelemetryPublisher(lambda stream, doc: put.append((stream, json.loads(json.dumps(doc)))),
                             "r1", 100.0, Counter(start=7))
    scn = load_scenario("position-step-10", ["scenario.duration=0.5"])
    run_scenario(scn, rung, tmp_path / "run", listeners=[pub])
    samples = [d for s, d in put if s == "telemetry"]
    assert [d["sample"] for d in samples] == list(range(7, 7 + 50))
    assert [d["seq"] for d in samples] == list(range(50))
    rec = load_run(tmp_path / "run")
    groups = {g: rec.group(g) for g in ("plant", "actuators", "telemetry")}
    states = rec.choices("telemetry.fsm_state")
    tel_row = {int(round(t * 100)): i for i, t in enumerate(groups["telemetry"][0])}
    for d in samples:
        k = d["seq"]
        assert set(d["plant"]) == set(PLANT_SUBSET) & set(groups["plant"][1])
        for n, v in d["plant"].items():
            assert v == groups["plant"][1][n][k], (k, n)
        for n, v in d["actuators"].items():
            assert v == groups["actuators"][1][n][k], (k, n)
        i = tel_row[k]
        for n, v in d["telemetry"].items():
            assert v == groups["telemetry"][1][n][i], (k, n)
        assert d["state"] == states[int(groups["telemetry"][1]["fsm_state"][i])]


def test_a_frame_without_telemetry_is_published_without_it():
    """Frames whose telemetry never comes are published when the next answer shows it will not."""
    put = []
    pub = TelemetryPublisher(lambda s, d: put.append(d), "r", 100.0)
    pub.start({"plant": ("theta1",), "actuators": ("motor_duty",), "telemetry": ("fsm_state",)},
              {}, {"telemetry.fsm_state": {0: "INIT", 1: "RUN"}})
    pub.row("plant", 0.0, [0.1])
    pub.row("actuators", 0.0, [0.0])           # frame 0: no telemetry ever
    pub.row("plant", 0.01, [0.2])
    assert put == []
    pub.row("actuators", 0.01, [0.5])          # frame 1's answer: frame 0 is whole
    assert [d["seq"] for d in put] == [0] and put[0]["telemetry"] is None
    pub.row("telemetry", 0.01, [1.0])
    assert [d["seq"] for d in put] == [0, 1] and put[1]["state"] == "RUN"
    pub.row("telemetry", 0.0, [0.0])           # frame 0's telemetry, too late: not a 2nd sample
    pub.row("plant", 0.02, [0.3])
    pub.end(None)
    assert [d["seq"] for d in put] == [0, 1, 2] and [d["sample"] for d in put] == [0, 1, 2]


def test_bench_serve_as_a_process(tmp_path):
    """The command answers requests, refuses a bad one, and ends cleanly on SIGTERM."""
    from bench.serve import ServiceClient, ServiceError
    from bench.transports.endpoints import free_tcp_port
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    code = ("import sys; from bench import cli\n"
            "if 'bench.serve_cli' not in cli.COMMAND_MODULES: cli.COMMAND_MODULES.append('bench.serve_cli')\n"
            "sys.exit(cli.main(sys.argv[1:]))")
    proc = subprocess.Popen([sys.executable, "-c", code, "serve", "--endpoint", endpoint,
                             "--bench-id", "proc", "--runs", str(tmp_path / "runs")],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        with ServiceClient(endpoint, "proc", connect_timeout=30) as c:
            assert c.request("status")["state"] == "idle"
            with pytest.raises(ServiceError, match="malformed JSON"):
                c.request("start", payload=b"{")
            assert c.request("status")["bench_id"] == "proc"
        proc.send_signal(signal.SIGTERM)
        out, errs = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, errs
    assert f"serving on {endpoint}" in out
    assert "start: refused: malformed JSON" in errs


def test_bench_serve_refuses_all_interfaces():
    code = ("import sys; from bench import cli\n"
            "if 'bench.serve_cli' not in cli.COMMAND_MODULES: cli.COMMAND_MODULES.append('bench.serve_cli')\n"
            "sys.exit(cli.main(sys.argv[1:]))")
    r = subprocess.run([sys.executable, "-c", code, "serve", "--endpoint", "tcp/0.0.0.0:7447"],
                       cwd=REPO, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "all interfaces" in r.stderr
