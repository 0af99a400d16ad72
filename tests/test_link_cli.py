"""`bench link test` end to end: a real echo peer in another process, JSON with every key."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from bench.cli import main
from bench.transports.linktest import RESULT_KEYS
from bench.transports.pty import LinkedPty
from tests import procs

pytestmark = pytest.mark.timeout(120)
ROOT = Path(__file__).resolve().parents[1]


def bench(*args, timeout=90):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "bench", "link", "test", *args], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("transport", ["serial", "zenoh", "can", "inproc"])
def test_writes_every_key(tmp_path, transport):
    out = tmp_path / "sub" / f"{transport}.json"
    r = bench("--transport", transport, "--frames", "200", "--json-out", str(out))
    assert r.returncode == 0, r.stderr
    data = json.loads(out.read_text())
    assert set(RESULT_KEYS) <= set(data)
    assert data["ok"] is True and data["error"] is None and data["peer"] == "started"
    assert data["sent"] == data["received"] == 200
    assert data["lost"] == data["reordered"] == data["corrupt"] == 0
    assert 0 < data["rtt_p50_ms"] <= data["rtt_p99_ms"] <= data["rtt_max_ms"]
    assert data["frame_bytes"] <= 100
    assert "back" in r.stderr  # progress goes to stderr


def test_reports_injected_loss_and_fails_max_loss(tmp_path):
    out = tmp_path / "lossy.json"
    r = bench("--transport", "serial", "--frames", "500", "--json-out", str(out),
              "--fault", "drop_messages=0.3@sensors", "--fault", "corrupt_bytes=0.002@actuators",
              "--max-loss", "0.1", "--drain-timeout", "2")
    assert r.returncode == 3, r.stderr
    assert "link degraded" in r.stderr
    data = json.loads(out.read_text())
    assert data["lost"] > 100 and data["corrupt"] > 0
    assert data["faults"]["sensors"]["drop_messages"] == 0.3
    assert data["faults"]["actuators"]["corrupt_bytes"] == 0.002


def test_a_corrupting_link_without_crc_counts_corrupt_frames_and_is_not_ok(tmp_path):
    """inproc has no CRC: damaged payloads reach the unpacker. Each is counted as corrupt (or
    rejected by the peer, so lost), the echo peer lives on, and `ok` says the link lost frames."""
    out = tmp_path / "inproc.json"
    r = bench("--transport", "inproc", "--frames", "3000", "--json-out", str(out),
              "--fault", "corrupt_bytes=0.001", "--seed", "3")
    assert r.returncode == 3, r.stderr
    data = json.loads(out.read_text())
    assert data["ok"] is False and data["error"] is None and data["max_loss"] == 0
    assert 0 < data["corrupt"] <= data["lost"] < 0.5 * data["sent"]  # the peer kept echoing
    assert data["received"] + data["lost"] == data["sent"] == 3000
    # the same run passes once the user allows that much loss
    r = bench("--transport", "inproc", "--frames", "3000", "--json-out", str(out),
              "--fault", "corrupt_bytes=0.001", "--seed", "3", "--max-loss", "0.5")
    assert r.returncode == 0, r.stderr
    assert json.loads(out.read_text())["ok"] is True


def test_the_verdict_counts_every_lost_frame_against_max_loss():
    from bench.link_cli import _passes

    assert _passes({"lost": 0, "sent": 10}, 0.0)
    assert not _passes({"lost": 1, "sent": 10}, 0.0)
    assert _passes({"lost": 1, "sent": 10}, 0.1) and not _passes({"lost": 2, "sent": 10}, 0.1)


def test_broken_link_exits_non_zero_with_a_clear_message(tmp_path):
    out = tmp_path / "broken.json"
    with LinkedPty() as link:  # a "board" that never answers
        r = bench("--transport", "serial", "--port", link.a_path, "--frames", "10",
                  "--json-out", str(out), "--connect-timeout", "1")
    assert r.returncode == 1
    assert "no answer from the echo peer" in r.stderr
    assert "Traceback" not in r.stderr
    data = json.loads(out.read_text())
    assert data["ok"] is False and data["received"] == 0 and data["peer"] == "external"


def _main(argv) -> int:
    """bench's exit code, whether argparse (SystemExit) or the command refused the input."""
    try:
        return main(argv)
    except SystemExit as exit_:
        return exit_.code


@pytest.mark.parametrize("args, message", [
    (["--transport", "serial", "--fault", "smoke=1"], "smoke"),
    (["--transport", "serial", "--fault", "drop_messages=2"], "probability"),
    (["--transport", "serial", "--frames", "0"], "--frames"),
    (["--transport", "serial", "--port", "/dev/no-such-board"], "/dev/no-such-board"),
    (["--transport", "can", "--interface", "no-such-bus"], "no-such-bus"),
    (["--transport", "can", "--interface", "virtual", "--fault", "drop_bytes=0.1"],
     "drop_messages"),
    (["--transport", "can", "--channel", "/dev/ttyACM0"], "--external-peer"),
    (["--transport", "serial", "--connect-timeout", "nan"], "--connect-timeout"),
    (["--transport", "serial", "--drain-timeout", "nan"], "--drain-timeout"),
    (["--transport", "serial", "--drain-timeout", "0"], "--drain-timeout"),
    (["--transport", "serial", "--baud", "0"], "--baud"),
    (["--transport", "can", "--bitrate", "-5"], "--bitrate"),
    (["--transport", "serial", "--rate", "inf"], "--rate"),
    (["--transport", "serial", "--max-loss", "1.5"], "--max-loss"),
    (["--transport", "serial", "--fault", "latency=nan"], "latency=nan"),
    (["--transport", "zenoh", "--endpoint", "tcp/0.0.0.0:7447"], "all interfaces"),
    (["--transport", "zenoh", "--bench-id", "a/b"], "--bench-id"),
    (["--transport", "can", "--can-option", "novalue"], "--can-option"),
])
def test_bad_input_is_a_user_error(tmp_path, capsys, args, message):
    code = _main(["link", "test", *args, "--json-out", str(tmp_path / "x.json"),
                  "--connect-timeout", "1"])
    err = capsys.readouterr().err
    assert code == 2, err
    error_lines = [line for line in err.splitlines() if "error" in line]
    assert len(error_lines) == 1 and message in error_lines[0], err  # one line, naming it
    assert "Traceback" not in err


def test_help(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["link", "test", "--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    for word in ("--transport", "--frames", "--json", "--rate", "--port", "--fault"):
        assert word in out


# -- peers that die or freeze mid-test -----------------------------------------------------------
class _Running:
    """A `bench link test` of many paced frames, its echo peer's pid, and its progress seen."""

    def __init__(self, tmp_path, transport, *args):
        self.out = tmp_path / f"{transport}.json"
        self.proc = procs.bench("link", "test", "--transport", transport, "--frames", "20000",
                                "--rate", "200", "--json-out", str(self.out), *args,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        self.err: list[str] = []
        self.peer = procs.wait_for_descendant(self.proc, "bench.transports.echo")
        for line in self.proc.stderr:   # until frames go both ways
            self.err.append(line)
            if " back" in line and not line.rstrip().endswith(" 0 back"):
                break
        assert self.proc.poll() is None, "".join(self.err)
        self.kids = procs.descendants(self.proc.pid)
        self._rest = threading.Thread(target=lambda: self.err.extend(self.proc.stderr),
                                      daemon=True)
        self._rest.start()

    def wait(self, within: float) -> int:
        """Its exit code; fails the test if it is still running ``within`` s from now."""
        try:
            return self.proc.wait(timeout=within)
        except subprocess.TimeoutExpired:
            pytest.fail(f"bench link test still running {within:g} s later", pytrace=False)

    def close(self) -> None:
        if self.proc.poll() is None:
            procs.sigkill_and_reap(self.proc)
        procs.left_behind(self.kids, within=0)
        self._rest.join(timeout=5)


@pytest.mark.parametrize("transport", ["serial", "can", "zenoh"])
def test_a_peer_that_dies_mid_test_fails_the_link_with_the_reason(tmp_path, transport):
    run = _Running(tmp_path, transport)
    try:
        os.kill(run.peer, signal.SIGKILL)
        assert run.wait(within=procs.GONE_WITHIN_S) == 1, "".join(run.err)
    finally:
        run.close()
    data = json.loads(run.out.read_text())
    assert data["ok"] is False
    assert "the echo peer died (SIGKILL)" in data["error"]
    assert "link broken: the echo peer died" in "".join(run.err)
    assert 0 < data["received"] <= data["sent"] < 20000
    assert data["sent"] == data["received"] + data["lost"] + data["in_flight"]


@pytest.mark.parametrize("transport", ["serial", "can", "zenoh"])
def test_sigterm_ends_a_link_test_stuck_on_a_frozen_peer_within_seconds(tmp_path, transport):
    run = _Running(tmp_path, transport, "--connect-timeout", "300")   # no stall verdict first
    try:
        os.kill(run.peer, signal.SIGSTOP)   # alive, reading nothing: the sends back up
        time.sleep(2.0)
        run.proc.send_signal(signal.SIGTERM)
        assert run.wait(within=procs.GONE_WITHIN_S) == 130   # (a loaded runner: generous)
        assert "interrupted" in "".join(run.err)
        assert not procs.left_behind(run.kids), "the frozen peer was left behind"
    finally:
        run.close()


def test_a_peer_that_stops_reading_fails_the_link_as_stalled(tmp_path):
    run = _Running(tmp_path, "serial")   # a send blocked for --connect-timeout (10 s) is a stall
    try:
        os.kill(run.peer, signal.SIGSTOP)
        assert run.wait(within=10 + procs.GONE_WITHIN_S) == 1, "".join(run.err)
    finally:
        run.close()
    data = json.loads(run.out.read_text())
    assert data["ok"] is False and data["error"].startswith("the link stalled")
    assert data["sent"] == data["received"] + data["lost"] + data["in_flight"]


def test_stopping_a_frozen_echo_peer_ends_it_by_its_own_sigterm():
    """A SIGSTOPped peer acts on nothing; stop() wakes it to act on its SIGTERM (exit 0, its
    clean-up done) instead of killing it after a timeout."""
    from bench.transports.linktest import EchoProcess, echo_command

    with LinkedPty() as link:
        echo = EchoProcess(echo_command("serial", {"port": link.b_path}))
        deadline = time.monotonic() + 60
        while "ready" not in echo.stderr() and time.monotonic() < deadline:
            time.sleep(0.05)
        os.kill(echo.proc.pid, signal.SIGSTOP)
        echo.stop()
    assert echo.proc.returncode == 0
