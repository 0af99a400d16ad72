"""The media of the `process` and `zenoh` rungs (bench/loop/rungs.py): the bench on the pty's
master with no process between it and brachiator_fw, a program heard from its first byte, one
write per answer; the zenoh rung's link handed over once the host hears the bench, on zenoh's
low-latency transport. (Whole runs at every rung, and their records, are test_loop_rungs.py's.)"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time

import pytest

from bench.firmware import firmware_paths
from bench.loop.engine import HELLO
from bench.loop.rungs import _spawn_ready, open_rung
from bench.transports.errors import TransportOpenError
from bench.transports.endpoints import free_tcp_port
from bench.transports.pty import DirectPty
from bench.transports.serialport import SerialTransport
from bench.transports.zenohlink import ZenohTransport, make_config
from protocols import codec, frames
from tests.procs import descendants

HELLO_PAYLOAD = frames.pack(codec.encode("control", HELLO))
WAIT_S = 10.0   # generous: a loaded runner may be slow to start a program, never this slow


def _first_reply(recv, limit: float = WAIT_S):
    end = time.monotonic() + limit
    while time.monotonic() < end:
        f = recv(0.05)
        if f is not None:
            return f
    return None


def _hello_answered(send_payload, recv, stderr) -> None:
    """One HELLO sent, once: the far end's first frame is its HELLO (`stderr`: its log file)."""
    send_payload("control", HELLO_PAYLOAD)
    reply = _first_reply(recv)
    assert reply is not None, stderr.read_text()
    assert codec.decode(reply.msgs)[1]["message"] == "HELLO"


def test_the_process_rung_has_no_process_between_the_bench_and_its_firmware(tmp_path):
    """The bench's only new child is brachiator_fw, and the bench's end of the pty outlives the
    program: after a SIGKILL it reads nothing (no hang-up error), as a UART's driver would."""
    before = set(descendants(os.getpid()))
    link = open_rung("process", {}, tmp_path)
    try:
        new = {p: cmd for p, (_, cmd) in descendants(os.getpid()).items() if p not in before}
        assert list(new) == [link.process.pid], new
        assert new[link.process.pid].startswith(str(firmware_paths()["brachiator_fw"]))
        link.kill()
        assert link.recv(0.2) is None
        assert link.dead() == "the firmware process died (SIGKILL)"
    finally:
        link.close()


def test_a_program_started_ready_hears_a_byte_sent_at_once(tmp_path):
    """_spawn_ready returns once brachiator_fw has opened (and flushed) its port: a HELLO
    written at once, and only once, is answered."""
    with DirectPty() as pty:
        proc = _spawn_ready([str(firmware_paths()["brachiator_fw"]), "--port", pty.path],
                            tmp_path / "fw.stderr")
        t = SerialTransport.on_descriptor("bench", pty.fd, pty.path)
        try:
            _hello_answered(t.send_payload, t.recv, tmp_path / "fw.stderr")
        finally:
            t.close()
            proc.terminate()
            proc.wait(10)


def test_spawn_ready_returns_only_after_the_program_says_it_is_ready(tmp_path):
    """Order, not timing: the program marks a file, then (a second later) writes its ready
    byte; when _spawn_ready returns, the mark is there (a return before the byte finds none)."""
    mark = tmp_path / "opened"
    program = ("import os, sys, time; a = sys.argv; fd = int(a[a.index('--ready-fd') + 1]); "
               f"time.sleep(1.0); open({str(mark)!r}, 'w').close(); os.write(fd, b'x'); "
               "time.sleep(60)")
    proc = _spawn_ready([sys.executable, "-c", program], tmp_path / "err")
    try:
        assert mark.exists(), (tmp_path / "err").read_text()
    finally:
        proc.kill()
        proc.wait(10)


def test_a_bad_ready_descriptor_is_a_bad_argument():
    res = subprocess.run([str(firmware_paths()["brachiator_fw"]), "--port", "/dev/null",
                          "--ready-fd", "x"], capture_output=True, text=True, timeout=30)
    assert res.returncode == 2
    assert "--ready-fd needs a file descriptor number, got 'x'" in res.stderr


@pytest.mark.skipif(shutil.which("strace") is None, reason="needs strace")
def test_an_answer_leaves_brachiator_fw_in_one_write(tmp_path):
    """Each answer's packets (actuators, telemetry) go out in one write(), so the bench wakes
    once per frame (firmware/brachiator/bra_serve.c send_frames)."""
    from bench.sensors import SensorSuite
    from bench.sensors.synthetic import static
    log = tmp_path / "strace.log"
    n = 5
    with DirectPty() as pty:
        proc = subprocess.Popen(["strace", "-f", "-qq", "-e", "trace=write", "-o", str(log),
                                 str(firmware_paths()["brachiator_fw"]), "--port", pty.path,
                                 "--idle-exit", "0.5"], stdin=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        t = SerialTransport.on_descriptor("bench", pty.fd, pty.path)
        try:
            hellos = 0
            end = time.monotonic() + 30
            while hellos == 0 and time.monotonic() < end:   # (strace slows its start)
                t.send_payload("control", HELLO_PAYLOAD)
                hellos += _first_reply(t.recv, 0.25) is not None
            assert hellos == 1
            t.send_payload("control", frames.pack(codec.encode(
                "control", {"message": "START", "start_mode": 0})))
            suite = SensorSuite(seed=5)
            plant = {k: v[0] for k, v in static([0.0]).items()}
            for seq in range(n):
                values = {**suite.sample(plant, seq * 0.01), "bench_time_us": seq * 10_000,
                          "seq": seq}
                t.send_payload("sensors", frames.pack(codec.encode("sensors", values)))
                kinds = [_first_reply(t.recv).kind for _ in range(2)]
                assert kinds == ["actuators", "telemetry"]
            while _first_reply(t.recv, 0.3) is not None:   # answers to repeated HELLOs
                hellos += 1
        finally:
            t.close()
        assert proc.wait(30) == 0
    writes = [m.group(1) for m in re.finditer(r"^\d+ +write\((\d+),", log.read_text(), re.M)]
    port_writes = [fd for fd in writes if fd not in ("1", "2")]   # not stdout, stderr
    assert len(port_writes) == hellos + n, writes


def test_the_zenoh_rung_is_handed_over_once_the_host_hears_the_bench(tmp_path):
    """open_rung returns when the host's subscriber matches the bench's: a HELLO put at once,
    and only once, is answered; the link is on zenoh's low-latency transport."""
    link = open_rung("zenoh", {}, tmp_path)
    try:
        assert link.transport.stats["lowlatency"] is True
        _hello_answered(link.send_payload, link.recv, tmp_path / "firmware.stderr")
    finally:
        link.close()


def test_the_zenoh_host_is_ended_at_once_when_the_link_closes(tmp_path):
    """The host reports nothing on its way out: close() kills it rather than waiting for its
    session's close and its interpreter's teardown."""
    import signal
    link = open_rung("zenoh", {}, tmp_path)
    link.close()
    assert link.process.returncode == -signal.SIGKILL


def test_zenoh_low_latency_config_and_its_one_refusal():
    on = make_config([], ["tcp/127.0.0.1:7447"], lowlatency=True)
    assert on.get_json("transport/unicast/lowlatency") == "true"
    assert on.get_json("transport/unicast/qos/enabled") == "false"   # zenoh requires it off
    off = make_config([], ["tcp/127.0.0.1:7447"])
    assert off.get_json("transport/unicast/lowlatency") == "false"
    with pytest.raises(TransportOpenError, match="congestion 'drop' cannot act"):
        ZenohTransport("bench", endpoint=f"tcp/127.0.0.1:{free_tcp_port()}", mode="listen",
                       congestion="drop", lowlatency=True)
