"""The C echo firmware (firmware/echo/) against the bench, as a user checks a new board.

The firmware is built from clean with -Werror (python -m firmware.build into a temporary
directory), run on one end of a linked pty pair, and `bench link test --port <other end>` runs
in its own process against it. The garbage tests write bytes straight into the firmware's port
and compare what comes back with the packets the Python side would send.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import serial

from bench.transports.linktest import sensor_frame
from bench.transports.pty import LinkedPty
from tests.firmware_builds import SAN_ENV
from protocols import codec, frames
from protocols.serial_framing import encode_packet

REPO = Path(__file__).resolve().parents[1]
ERROR_KINDS = ("oversized", "cobs", "truncated", "crc", "version", "frame", "empty",
               "unknown_id", "codec")
DECODER_KINDS = ERROR_KINDS[:5]

pytestmark = pytest.mark.timeout(120)




@pytest.fixture(params=["plain", "asan"])
def any_fw(request) -> dict[str, Path]:
    return request.getfixturevalue("fw" if request.param == "plain" else "fw_asan")


class EchoFirmware:
    """echo_posix running on ``port``; ``stop()`` sends a signal and returns its counters."""

    def __init__(self, exe: Path, port: str, *args: str, pass_fds: tuple = ()) -> None:
        self.proc = subprocess.Popen([str(exe), *args, port], stdin=subprocess.DEVNULL,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                     text=True, env={**os.environ, **SAN_ENV}, pass_fds=pass_fds)
        self.lines: list[str] = []
        ready = threading.Event()

        def reader() -> None:
            for line in self.proc.stderr:
                self.lines.append(line.rstrip("\n"))
                if "ready on" in line:
                    ready.set()
            ready.set()

        self._reader = threading.Thread(target=reader, daemon=True)
        self._reader.start()
        if not ready.wait(10) or self.proc.poll() is not None:
            self.proc.kill()
            pytest.fail(f"echo_posix did not start on {port}: {self.lines}", pytrace=False)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, sig: int = signal.SIGTERM) -> dict:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            rc = self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            pytest.fail(f"echo_posix ignored signal {sig}", pytrace=False)
        self._reader.join(timeout=5)
        assert rc == 0, f"echo_posix exited {rc}: {self.lines}"
        return json.loads(self.lines[-1])

    def __enter__(self) -> "EchoFirmware":
        return self

    def __exit__(self, *exc) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def bench_link_test(port: str, out: Path, frames_n: int, *extra: str) -> dict:
    proc = subprocess.run([sys.executable, "-m", "bench", "link", "test", "--transport",
                           "serial", "--port", port, "--frames", str(frames_n), "--json-out",
                           str(out), *extra], cwd=REPO, capture_output=True, text=True,
                          timeout=90)
    assert proc.returncode == 0, f"bench link test exited {proc.returncode}:\n{proc.stderr}"
    return json.loads(out.read_text())


def test_core_and_protocol_libraries_need_no_io_and_no_heap(fw):
    """What an MCU links (core + protocols/c) calls nothing from libc but mem* functions."""
    allowed = {"memcpy", "memset", "memmove", "memcmp"}
    libs = [str(fw[lib]) for lib in ("libecho_core.a", "libbrp_protocol.a")]

    def symbols(*flags: str) -> set[str]:
        out = subprocess.run(["nm", *flags, *libs], capture_output=True, text=True,
                             check=True).stdout
        return {line.split()[-1] for line in out.splitlines()
                if line.strip() and not line.endswith(":")}

    defined = symbols("--defined-only")
    assert {"echo_core_feed", "brp_decoder_push"} <= defined
    external = symbols("-u") - defined
    assert external <= allowed, f"the core calls {sorted(external - allowed)}"


@pytest.mark.parametrize("which", ["plain", "asan"])
def test_core_unit_test(fw, fw_asan, which):
    """The core alone (firmware/echo/test_echo_core.c): byte-at-a-time feeding, back-pressure,
    every error kind, a seeded fuzz; and again under ASan + UBSan."""
    exe = (fw if which == "plain" else fw_asan)["test_echo_core"]
    res = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60,
                         env={**os.environ, **SAN_ENV})
    assert res.returncode == 0, res.stdout + res.stderr
    assert " 0 failures" in res.stdout and "checks" in res.stdout


def test_link_test_10000_frames_through_the_c_echo(fw, tmp_path):
    with LinkedPty() as link, EchoFirmware(fw["echo_posix"], link.a_path) as echo:
        res = bench_link_test(link.b_path, tmp_path / "link.json", 10000)
        stats = echo.stop()
    assert res["peer"] == "external" and res["ok"] is True and res["error"] is None
    assert res["sent"] == res["received"] == 10000
    assert res["lost"] == res["reordered"] == res["corrupt"] == res["duplicated"] == 0
    assert res["corrupt_undetected"] == 0 and res["other_frames"] == 0
    # the C peer answered every frame the bench sent (probes included), nothing else
    bench = res["transport_stats"]
    assert stats["echoed"] == stats["echoed_by_kind"]["sensors"] == bench["frames_sent"] \
        == bench["frames_received"]
    assert stats["bytes_in"] == stats["bytes_out"] == bench["bytes_sent"] == \
        bench["bytes_received"]
    assert all(v == 0 for v in stats["errors"].values()), stats["errors"]


@pytest.mark.parametrize("direction", ["sensors", "both"])
def test_corrupt_bytes_are_rejected_by_the_c_decoder(fw, tmp_path, direction):
    n = 3000
    with LinkedPty() as link, EchoFirmware(fw["echo_posix"], link.a_path) as echo:
        res = bench_link_test(link.b_path, tmp_path / "lossy.json", n, "--fault",
                              f"corrupt_bytes=1e-3@{direction}", "--seed", "7", "--max-loss", "1")
        stats = echo.stop()
    bench = res["transport_stats"]
    assert bench["faults"]["corrupted_bytes"] > 0
    assert res["sent"] == n and res["received"] + res["lost"] == n
    assert res["lost"] > 0
    # ~8 % of 86-byte packets carry a damaged byte: the C decoder rejected them by CRC/COBS
    rejected_frames = bench["frames_sent"] - stats["echoed"]
    echo_errors = sum(stats["errors"].values())
    assert stats["errors"]["crc"] > 0
    assert rejected_frames > 0
    # a damaged delimiter merges two packets into one error, a byte damaged to 0 splits one
    assert rejected_frames / 2 <= echo_errors <= 2 * rejected_frames
    assert all(stats["errors"][k] == 0 for k in ("frame", "empty", "unknown_id", "codec")), \
        "a packet past the CRC was not a clean frame"
    # nothing damaged was echoed: whatever the bench got back matched a frame it sent
    assert res["corrupt_undetected"] == 0
    if direction == "sensors":
        assert res["corrupt"] == 0  # the way back is clean, so every echo arrived intact
        assert stats["echoed"] == bench["frames_received"]
    else:
        assert res["corrupt"] > 0  # damaged on the way back: the bench's decoder counts them
        # corrupt counts the test frames only; damaged probe answers are in the stats too
        assert res["corrupt"] <= sum(bench["decoder_errors"].values()) + \
            bench["frames_rejected"]
        assert bench["frames_received"] < stats["echoed"]


# -- garbage and resynchronisation, written straight into the firmware's port ----------------

def _packet(msgs) -> bytes:
    return encode_packet(frames.pack(msgs))


def _raw_packet(payload: bytes) -> bytes:
    return encode_packet(payload)


def _read_until_quiet(port: serial.Serial, quiet_s: float = 0.5, limit_s: float = 10.0) -> bytes:
    data = bytearray()
    last = time.monotonic()
    end = last + limit_s
    while time.monotonic() < end and time.monotonic() - last < quiet_s:
        chunk = port.read(max(1, port.in_waiting))
        if chunk:
            data += chunk
            last = time.monotonic()
    return bytes(data)


def _valid_frames(rng: random.Random) -> list[list[tuple[int, bytes]]]:
    act = codec.encode("actuators", {"motor_duty": 0.25, "drive_cmd": -0.5, "gripper_cmd": 1.0,
                                     "motor_enable": 1, "seq": 41})
    tel = codec.encode("telemetry", {s: 0 for s in codec.signals("telemetry")})
    hello = codec.encode("control", {"message": "HELLO", "protocol_version":
                                     frames.PROTOCOL_VERSION, "role": 0})
    return [sensor_frame(i, rng) for i in range(3)] + [act, tel, hello]


def _invalid_but_framed(rng: random.Random) -> dict[str, bytes]:
    """Packets with a good CRC whose frame is wrong, by the error kind the firmware counts."""
    good = sensor_frame(99, rng)
    joints = codec.message_id("JOINTS")
    out_of_range = [(cid, data[:4] + b"\xff\xff" + data[6:]) if cid == joints else (cid, data)
                    for cid, data in good]  # pot_adc 65535 > 4095
    payload = frames.pack(good)
    # a 12-bit id the header can hold but pack() refuses (0x800..0xfff): a frame error, not an
    # unknown id, however the rest of the frame looks
    wide_id = bytes((payload[0], payload[1] + 1)) + payload[2:] + \
        ((0x900 << 4) | 1).to_bytes(2, "little") + b"\x01"
    return {
        "codec": _packet(good[:-1]) + _packet(good + good[:1]) + _packet(out_of_range),
        "unknown_id": _packet([(0x7FF, b"\x01")] + good),
        "empty": _raw_packet(bytes((frames.PROTOCOL_VERSION, 0))),
        "frame": _raw_packet(payload[:-3]) + _raw_packet(payload + b"\x00") + _raw_packet(wide_id),
        "version": _raw_packet(bytes((frames.PROTOCOL_VERSION + 1,)) + payload[1:]),
        "truncated": _raw_packet(bytes((frames.PROTOCOL_VERSION,))),
    }


EXPECTED_INVALID = {"codec": 3, "unknown_id": 1, "empty": 1, "frame": 3, "version": 1,
                    "truncated": 1}


def _garbage_stream(rng: random.Random) -> tuple[bytes, bytes, dict]:
    """(bytes to write, bytes a correct echo answers, lower bounds of its error counts)."""
    valid = _valid_frames(rng)
    out, want = bytearray(), bytearray()
    # longer than any packet without a delimiter: dropped as oversized up to the next 0x00
    out += bytes(rng.randrange(1, 256) for _ in range(3000)) + b"\x00"
    out += _packet(valid[0])
    want += _packet(valid[0])
    # noise with delimiters in it, ending mid-packet: the next packet merges with its tail and
    # is lost; the one after it is echoed (resynchronised on the delimiter)
    out += bytes(rng.choice((0, rng.randrange(1, 256))) for _ in range(2000))
    out += bytes(rng.randrange(1, 256) for _ in range(40))
    out += _packet(valid[1]) + _packet(valid[2])
    want += _packet(valid[2])
    # a packet with one byte flipped (bad CRC), then every other kind of frame, echoed
    bad = bytearray(_packet(valid[0]))
    bad[10] ^= 0x5A
    out += bytes(bad)
    for msgs in valid[3:]:
        out += _packet(msgs)
        want += _packet(msgs)
    return bytes(out), bytes(want), {"oversized": 1, "crc": 1}


def test_garbage_does_not_crash_the_firmware_and_it_resynchronises(any_fw):
    fw = any_fw
    rng = random.Random(5)
    stream, want, at_least = _garbage_stream(rng)
    invalid = _invalid_but_framed(rng)
    tail = _valid_frames(random.Random(6))
    with LinkedPty() as link, EchoFirmware(fw["echo_posix"], link.a_path) as echo:
        with serial.Serial(link.b_path, timeout=0.05) as port:
            port.write(stream)
            got = _read_until_quiet(port)
            assert echo.alive()
            assert got == want  # byte for byte what the Python side sends for the same frames
            port.write(b"".join(invalid.values()))
            port.write(b"".join(_packet(m) for m in tail))
            got = _read_until_quiet(port)
            assert got == b"".join(_packet(m) for m in tail)
        stats = echo.stop(signal.SIGINT)
    errors = stats["errors"]
    for kind, n in EXPECTED_INVALID.items():
        at_least[kind] = at_least.get(kind, 0) + n
    for kind, n in at_least.items():
        assert errors[kind] >= n, (kind, errors)
    for kind in ("frame", "empty", "unknown_id", "codec", "version"):
        assert errors[kind] == EXPECTED_INVALID[kind], (kind, errors)  # noise never gets that far
    assert stats["echoed"] == want.count(0) + len(tail)
    assert stats["bytes_out"] == len(want) + sum(len(_packet(m)) for m in tail)


def _echo_output(cmd: list[str], stream: bytes, ready: str) -> bytes:
    """Start an echo peer (cmd + a pty path), write ``stream`` into it, return its answer."""
    with LinkedPty() as link:
        proc = subprocess.Popen(cmd + [link.a_path], cwd=REPO, stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            line = proc.stderr.readline()
            assert ready in line, f"{cmd} did not start: {line}{proc.stderr.read() if proc.poll() is not None else ''}"
            with serial.Serial(link.b_path, timeout=0.05) as port:
                port.write(stream)
                return _read_until_quiet(port, quiet_s=1.0)
        finally:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def test_no_validate_answers_exactly_as_the_python_echo_peer(fw):
    """Same byte stream into the C echo (--no-validate) and bench.transports.echo: same bytes out.
    With validation on, the C echo drops the frames the codec refuses (missing, duplicate or
    out-of-range messages), which the Python peer echoes."""
    rng = random.Random(11)
    stream, _, _ = _garbage_stream(rng)
    invalid = _invalid_but_framed(rng)
    stream += b"".join(invalid.values()) + _packet(sensor_frame(7, rng))
    python = _echo_output([sys.executable, "-m", "bench.transports.echo", "--transport",
                           "serial", "--port"], stream, "ready")
    c_lenient = _echo_output([str(fw["echo_posix"]), "--no-validate"], stream, "ready on")
    c_strict = _echo_output([str(fw["echo_posix"])], stream, "ready on")
    assert python.count(0) >= 7
    assert c_lenient == python
    codec_refused = invalid["codec"]
    assert python.replace(codec_refused, b"") == c_strict and codec_refused in python


def test_command_line_help_and_bad_input(fw, tmp_path):
    exe = str(fw["echo_posix"])
    res = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=10)
    assert res.returncode == 0 and "usage: echo_posix" in res.stdout and "--baud" in res.stdout
    missing = str(tmp_path / "no-such-tty")
    cases = [
        ([], "a PORT is required"),
        ([missing], f"cannot open {missing}"),
        (["/dev/null"], "/dev/null is not a tty"),
        (["--baud", "12345", "/dev/null"], "--baud 12345 is not a supported rate"),
        (["--baud", "fast", "/dev/null"], "--baud needs a positive integer, got: fast"),
        (["--frobnicate", "/dev/null"], "unknown option: --frobnicate"),
        (["--lifeline", "x", "/dev/null"], "--lifeline needs a file descriptor number, got 'x'"),
        (["--lifeline", "987", "/dev/null"], "--lifeline 987: Bad file descriptor"),
    ]
    for args, message in cases:
        res = subprocess.run([exe, *args], capture_output=True, text=True, timeout=10)
        assert res.returncode == 2, (args, res.stderr)
        assert message in res.stderr, (args, res.stderr)
    with LinkedPty() as link:
        res = subprocess.run([exe, "--idle-exit", "0.3", "--stats", str(tmp_path / "s.json"),
                              link.a_path], capture_output=True, text=True, timeout=10)
        assert res.returncode == 0, res.stderr
        assert json.loads((tmp_path / "s.json").read_text())["packets"] == 0


def test_the_firmware_exits_when_its_lifeline_closes(any_fw):
    """The bench's end of the lifeline closes (the bench died, however): the firmware exits 0
    with its counters, though its port is still open, and says why."""
    r, w = os.pipe()
    try:
        with LinkedPty() as link, EchoFirmware(any_fw["echo_posix"], link.a_path, "--lifeline",
                                               str(r), pass_fds=(r,)) as echo:
            time.sleep(0.3)
            assert echo.alive()   # the lifeline holds while the bench does
            os.close(w)
            w = -1
            assert echo.proc.wait(timeout=10) == 0
            echo._reader.join(timeout=5)
            assert "the bench is gone (lifeline closed)" in "\n".join(echo.lines)
            assert json.loads(echo.lines[-1])["packets"] == 0
    finally:
        os.close(r)
        if w >= 0:
            os.close(w)
