"""`bench serve`: two subscribers get the same telemetry stream with no gaps during a run, a
third joining late gets a contiguous tail, samples carry the run's own record, and bad requests
get error replies while the service carries on. Loopback only."""

import json
import threading
import time
from pathlib import Path

import pytest

from bench.record import load_run
from bench.serve import Service, ServiceClient, ServiceError
from bench.transports.endpoints import free_tcp_port

BENCH_ID = "servetest"


@pytest.fixture(scope="module")
def service(tmp_path_factory):
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    svc = Service(endpoint, BENCH_ID, tmp_path_factory.mktemp("serve") / "runs")
    yield svc, endpoint
    svc.close()


@pytest.fixture
def client(service):
    c = ServiceClient(service[1], BENCH_ID)
    yield c
    c.close()


class Collector:
    def __init__(self):
        self.docs, self.lock = [], threading.Lock()

    def __call__(self, doc):
        with self.lock:
            self.docs.append(doc)

    def of_run(self, run_id):
        with self.lock:
            return [d for d in self.docs if d["run_id"] == run_id]


def wait_for(cond, timeout, what):
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.02)


def wait_idle(client, timeout=60):
    wait_for(lambda: client.request("status")["state"] not in ("running", "stopping"), timeout,
             "the run to end")
    return client.request("status")


def settle(*clients):
    """Let the subscriptions reach the service before the run starts publishing."""
    for c in clients:
        c.request("status")
    time.sleep(0.5)


def test_two_subscribers_same_stream_no_gaps_and_a_late_joiner_gets_the_tail(service, client):
    svc, endpoint = service
    others = [ServiceClient(endpoint, BENCH_ID) for _ in range(2)]
    try:
        a, b, late = Collector(), Collector(), Collector()
        client.subscribe("telemetry", a)
        others[0].subscribe("telemetry", b)
        settle(client, *others)
        run = client.request("start", {"scenario": "position-step-10", "realtime": True,
                                       "set": ["scenario.duration=2.0"]})
        assert run["frames"] == 200
        rid = run["run_id"]
        wait_for(lambda: len(a.of_run(rid)) >= 60, 30, "60 samples")
        others[1].subscribe("telemetry", late)
        st = wait_idle(client)
        assert st["state"] == "done" and st["run_id"] == rid, st
        n = st["samples"]
        assert n == 200
        wait_for(lambda: len(a.of_run(rid)) >= n and len(b.of_run(rid)) >= n, 10, "every sample")
        sa, sb, sl = a.of_run(rid), b.of_run(rid), late.of_run(rid)
        first = st["first_sample"]
        assert [d["sample"] for d in sa] == list(range(first, first + n)), "gaps or reordering"
        assert sb == sa, "the two subscribers saw different streams"
        assert [d["seq"] for d in sa] == list(range(n))
        # the late joiner: from some sample after the start, every one to the end
        assert sl, "the late subscriber got nothing"
        start = sl[0]["sample"]
        assert start > first
        assert [d["sample"] for d in sl] == list(range(start, first + n))
        assert sl == sa[start - first:]
        # each sample is its frame of the run's record
        rec = load_run(st["out_dir"])
        _, plant = rec.group("plant")
        _, act = rec.group("actuators")
        _, tel = rec.group("telemetry")
        for d in sa:
            k = d["seq"]
            assert d["t"] == pytest.approx(k / 100.0)
            assert d["plant"]["theta2"] == plant["theta2"][k]
            assert d["actuators"]["motor_duty"] == act["motor_duty"][k]
            assert d["telemetry"]["est_theta2"] == tel["est_theta2"][k]
        assert sa[-1]["state"] in rec.choices("telemetry.fsm_state").values()
    finally:
        for c in others:
            c.close()


def err(client, name, doc=None, payload=None):
    with pytest.raises(ServiceError) as e:
        client.request(name, doc, payload=payload)
    return str(e.value)


def test_bad_requests_get_error_replies_and_the_service_carries_on(service, client):
    assert "malformed JSON" in err(client, "start", payload=b"{scenario: ")
    assert "malformed JSON" in err(client, "start", payload=b"\xff\xfe")
    assert "JSON object" in err(client, "start", payload=b"[1, 2]")
    assert "scenario' is required" in err(client, "start", {})
    assert "not a built-in scenario" in err(client, "start", {"scenario": "no-such-scenario"})
    assert "did you mean t_close" in err(client, "start", {"scenario": "damper",
                                                         "set": ["plant.t_clse=0.2"]})
    assert "unknown rung" in err(client, "start", {"scenario": "damper", "rung": "silk"})
    assert "unknown field" in err(client, "start", {"scenario": "damper", "speed": 2})
    assert "realtime" in err(client, "start", {"scenario": "damper", "realtime": "yes"})
    assert "no run is running" in err(client, "stop")
    assert "takes no fields" in err(client, "status", {"verbose": True})
    assert "must be > 0" in err(client, "set", {"set": "scenario.duration=-1"})
    assert "expected SECTION.KEY=VALUE" in err(client, "set", {"set": "duration"})
    st = client.request("status")
    assert st["state"] in ("idle", "done") and st["settings"] == []


def test_a_second_start_while_running_is_refused_and_stop_ends_the_run(service, client):
    run = client.request("start", {"scenario": "position-step-10", "realtime": True,
                                   "set": ["scenario.duration=5.0"]})
    try:
        msg = err(client, "start", {"scenario": "damper"})
        assert "is running" in msg and run["run_id"] in msg
    finally:
        time.sleep(0.5)
        client.request("stop")
    st = wait_idle(client, 30)
    assert st["state"] == "stopped" and st["run_id"] == run["run_id"]
    assert 0 < st["samples"] < 500
    assert "stopped by request" in st["reason"]


def test_set_applies_to_the_next_runs(service, client):
    assert client.request("set", {"set": ["scenario.duration=0.3"]})["settings"] == \
        ["scenario.duration=0.3"]
    try:
        run = client.request("start", {"scenario": "position-step-10"})
        assert run["frames"] == 30
        st = wait_idle(client)
        assert st["state"] == "done" and st["samples"] == 30
        assert "duration = 0.3" in (Path(st["out_dir"]) / "scenario.toml").read_text()
        # the request's own set wins over the service's setting
        run = client.request("start", {"scenario": "position-step-10",
                                       "set": ["scenario.duration=0.2"]})
        assert run["frames"] == 20
        wait_idle(client)
    finally:
        assert client.request("set", {"clear": True})["settings"] == []


def test_the_state_stream_reports_each_change(service, client):
    states = Collector()
    client.subscribe("state", states)
    settle(client)
    run = client.request("start", {"scenario": "position-step-10", "set": ["scenario.duration=0.2"]})
    wait_idle(client)
    wait_for(lambda: any(d["state"] == "done" for d in states.of_run(run["run_id"])), 10, "done")
    assert [d["state"] for d in states.of_run(run["run_id"])] == ["running", "done"]
