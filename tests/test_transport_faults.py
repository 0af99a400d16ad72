"""The transport fault wrapper: parameters as data, seeded, each kind doing what it says."""

import time

import pytest

from bench.faults import FaultSpecError, LinkFaults, link_faults, parse_fault_option, parse_faults
from bench.faults.injector import FaultyTransport
from bench.transports import TransportError
from bench.transports.inproc import inproc_pair

CONTROL = ("control", [(0x14, bytes([0, 1, 0, 0, 0]))])


def _numbered(i):
    return [(0x14, bytes([0]) + i.to_bytes(4, "little"))]


def _seq(frame):
    return int.from_bytes(frame[1][0][1][1:5], "little")


def test_parameters_use_the_scenario_kind_names_and_check_ranges():
    assert LinkFaults.of({"drop_messages": 0.1, "latency": 0.002}).latency == 0.002
    assert not LinkFaults.of({}) and LinkFaults.of({"jitter": 0.001})
    with pytest.raises(FaultSpecError, match="drop_packets"):
        LinkFaults.of({"drop_packets": 0.1})
    with pytest.raises(ValueError, match="probability"):
        LinkFaults.of({"corrupt_bytes": 1.5})
    with pytest.raises(ValueError, match="latency"):
        LinkFaults.of({"latency": -1})


def test_command_line_form():
    f = parse_fault_option("drop_messages=0.05")
    assert (f.kind, f.target, f["probability"], f["direction"]) == \
        ("drop_messages", "link", 0.05, "both")
    assert parse_fault_option("latency=0.002@sensors")["delay"] == 0.002
    for bad, message in (("drop=0.1", "KIND"), ("latency", "KIND"), ("latency=fast", "fast"),
                         ("jitter=0.1@upwards", "direction"), ("drop_bytes=2", "probability"),
                         ("latency=nan", "finite"), ("latency=-1", ">= 0")):
        with pytest.raises(FaultSpecError, match=message):
            parse_fault_option(bad)
    faults = [parse_fault_option("drop_messages=0.1"), parse_fault_option("latency=0.003@actuators")]
    send, recv = link_faults(faults, "serial", role="bench")
    assert send == LinkFaults(drop_messages=0.1)
    assert recv == LinkFaults(drop_messages=0.1, latency=0.003)
    send_fw, recv_fw = link_faults(faults[1:], "serial", role="firmware")
    assert send_fw.latency == 0.003 and recv_fw.latency == 0.0


def test_one_probability_rule_for_tables_flags_and_parameters():
    """[0, 1] everywhere: a scenario table, a --fault flag and the wrapper's parameters agree."""
    for p, ok in ((0.0, True), (1.0, True), (1.0000001, False), (-1e-9, False)):
        table = {"kind": "drop_messages", "target": "link", "probability": p}
        outcomes = []
        for parse in (lambda: parse_faults([table]), lambda: parse_fault_option(f"drop_messages={p!r}"),
                      lambda: LinkFaults.of({"drop_messages": p}),
                      lambda: parse_faults([{"kind": "dropout", "target": "pot", "probability": p}])):
            try:
                parse()
                outcomes.append(True)
            except FaultSpecError as exc:
                assert "[0, 1]" in str(exc)
                outcomes.append(False)
        assert outcomes == [ok] * 4, p


def _run_drops(seed, n=2000, p=0.1):
    bench, fw = inproc_pair()
    t = FaultyTransport(bench, send={"drop_messages": p}, seed=seed)
    with t, fw:
        for i in range(n):
            t.send(*(("control", _numbered(i))))
        got = []
        while (f := fw.recv(0.01)) is not None:
            got.append(_seq(f))
    return got, t.stats["faults"]["dropped_messages"]


def test_drop_is_seeded_and_counted():
    a, dropped = _run_drops(seed=1)
    b, _ = _run_drops(seed=1)
    c, _ = _run_drops(seed=2)
    assert a == b and a != c
    assert len(a) + dropped == 2000
    assert 120 < dropped < 280  # 10 % of 2000, ±5 sigma
    assert a == sorted(a)


def test_corrupt_and_drop_bytes_hit_the_payload():
    bench, fw = inproc_pair()
    t = FaultyTransport(fw, recv={"corrupt_bytes": 1.0}, seed=0)
    with t, bench:
        bench.send(*CONTROL)
        assert t.recv(0.05) is None  # every byte changed: the frame is rejected
        assert t.stats["frames_rejected"] == 1
        assert t.stats["faults"]["corrupted_bytes"] == bench.stats["bytes_sent"]
    bench, fw = inproc_pair()
    t = FaultyTransport(fw, recv={"drop_bytes": 0.5}, seed=0)
    with t, bench:
        for _ in range(20):
            bench.send(*CONTROL)
        while t.recv(0.01) is not None:
            pass
        assert t.stats["faults"]["dropped_bytes"] > 0
        assert t.stats["frames_rejected"] > 0


def test_latency_delays_and_keeps_order():
    bench, fw = inproc_pair()
    t = FaultyTransport(fw, recv={"latency": 0.5}, seed=0)
    with t, bench:
        t0 = time.monotonic()
        for i in range(5):
            bench.send("control", _numbered(i))
        assert t.recv(0.05) is None  # not yet due
        got = [t.recv(2.0) for _ in range(5)]
        assert time.monotonic() - t0 >= 0.5
        assert [_seq(f) for f in got] == list(range(5))


def test_send_latency_and_jitter_can_reorder():
    bench, fw = inproc_pair()
    t = FaultyTransport(bench, send={"latency": 0.01, "jitter": 0.01}, seed=3)
    with t, fw:
        for i in range(200):
            t.send("control", _numbered(i))
        got = []
        while len(got) < 200 and (f := fw.recv(2.0)) is not None:
            got.append(_seq(f))
        assert sorted(got) == list(range(200))  # all delivered ...
        assert got != list(range(200))  # ... some overtaking others, as jitter makes them
        assert t.stats["faults"]["delayed_frames"] > 0


def test_scenario_faults_follow_their_window():
    faults = parse_faults([{"kind": "drop_messages", "target": "inproc", "probability": 1.0,
                            "start": 1.0, "duration": 1.0, "direction": "sensors"}])
    clock = [0.0]
    bench, fw = inproc_pair()
    t = FaultyTransport.from_scenario(bench, faults, clock=lambda: clock[0])
    with t, fw:
        t.send(*CONTROL)
        assert fw.recv(0.05) is not None  # before the window
        clock[0] = 1.5
        t.send(*CONTROL)
        assert fw.recv(0.05) is None  # inside it
        fw.send(*CONTROL)
        assert t.recv(0.05) is not None  # the actuator direction is untouched
        clock[0] = 2.0
        t.send(*CONTROL)
        assert fw.recv(0.05) is not None  # after it


def test_byte_faults_need_a_byte_transport():
    class Fake:
        role, name = "bench", "fake"

    with pytest.raises(TransportError, match="byte transport"):
        FaultyTransport(Fake(), recv={"drop_bytes": 0.1})
    link_bytes = parse_faults([{"kind": "drop_bytes", "target": "link", "probability": 0.1}])
    with pytest.raises(TransportError, match=r"faults\[0\]"):
        FaultyTransport.from_scenario(Fake(), link_bytes, transport="can")
    # a scenario without byte faults wraps a CAN-like transport fine
    drops = parse_faults([{"kind": "drop_messages", "target": "link", "probability": 0.1}])
    assert FaultyTransport.from_scenario(Fake(), drops, transport="can").params("rx") \
        .drop_messages == 0.1
