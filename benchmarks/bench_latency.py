"""Round-trip latency over pty serial and Zenoh at 1 kHz, against a bare echo on the same medium.

    python benchmarks/bench_latency.py [--frames 2000] [--rate 1000]

For each medium, in the same run:
  * protocol: `bench link test`'s loop (bench.transports.linktest): real sensor frames, codec +
    framing (COBS/CRC on serial) on both ends, the echo peer a separate process
    (bench.transports.echo) decoding and re-encoding every frame;
  * bare: the same number of same-sized messages at the same rate, echoed as raw bytes
    (serial: `echo --bare` writes back what it reads, over the same pty pair) or as raw samples
    (zenoh: a plain put/subscribe echo on its own keys), with no protocol layer at either end.
The ratio protocol / bare is the cost of our layers over the medium's own. The two alternate in
--rounds rounds so that load from other processes hits both alike; the table gives percentiles of
all rounds pooled, and the ratios as the median over rounds of (protocol round / bare round). Prints a markdown table (the figures in docs/PERFORMANCE.md).
"""

from __future__ import annotations

import argparse
import random
import struct
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import serial  # noqa: E402
import zenoh  # noqa: E402

from bench.transports import open_transport  # noqa: E402
from bench.transports.echo import BARE_ZENOH_KEYS  # noqa: E402
from bench.transports.linktest import (EchoProcess, echo_command, free_tcp_port,  # noqa: E402
                                       run_link_test, sensor_frame)
from bench.transports.pty import LinkedPty  # noqa: E402
from bench.transports.zenohlink import make_config  # noqa: E402
from protocols.frames import pack  # noqa: E402
from protocols.serial_framing import encode_packet  # noqa: E402

_SEQ = struct.Struct("<I")


def paced_round_trips(send, n: int, rate: float, received: dict, done: threading.Event,
                      warmup: float = 0.3) -> np.ndarray:
    """Send n numbered messages at `rate`; `received[i]` is filled by a receiver. RTTs in ms."""
    sent_at = np.full(n, np.nan)
    t0 = time.monotonic() + warmup
    for i in range(n):
        delay = t0 + i / rate - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        sent_at[i] = time.monotonic()
        send(i)
    deadline = time.monotonic() + 2.0
    while len(received) < n and time.monotonic() < deadline:
        time.sleep(0.01)
    done.set()
    rtt = np.array([received[i] - sent_at[i] for i in range(n) if i in received]) * 1e3
    return rtt


def wait_for_echo(send, received: dict, what: str, timeout: float = 10.0) -> None:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        send(0xFFFFFFFF)
        t = time.monotonic() + 0.1
        while time.monotonic() < t:
            if 0xFFFFFFFF in received:
                received.clear()
                time.sleep(0.1)
                received.clear()
                return
            time.sleep(0.005)
    raise SystemExit(f"bench_latency: the bare {what} echo never answered")


def bare_serial(link: LinkedPty, n: int, rate: float, size: int) -> np.ndarray:
    echo = EchoProcess(echo_command("serial", {"port": link.b_path}, bare=True))
    port = serial.serial_for_url(link.a_path, baudrate=1_000_000, timeout=0.01)
    filler = bytes(range(1, size - _SEQ.size + 1))
    received: dict = {}
    done = threading.Event()

    def reader():
        buf = bytearray()
        while not done.is_set():
            buf += port.read(max(1, port.in_waiting))
            while len(buf) >= size:
                received[_SEQ.unpack_from(buf)[0]] = time.monotonic()
                del buf[:size]

    th = threading.Thread(target=reader, daemon=True)
    th.start()
    send = lambda i: port.write(_SEQ.pack(i) + filler)
    try:
        wait_for_echo(send, received, "serial")
        return paced_round_trips(send, n, rate, received, done)
    finally:
        done.set()
        th.join()
        port.close()
        echo.stop()


def protocol_serial(link: LinkedPty, n: int, rate: float) -> np.ndarray:
    echo = EchoProcess(echo_command("serial", {"port": link.b_path}))
    t = open_transport("serial", role="bench", port=link.a_path)
    try:
        rtts: list = []
        run_link_test(t, n, rate_hz=rate, rtt_sink=rtts)
        return np.array(rtts)
    finally:
        t.close()
        echo.stop()


def bare_zenoh(n: int, rate: float, size: int) -> np.ndarray:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    session = zenoh.open(make_config([endpoint], []))
    echo = EchoProcess(echo_command("zenoh", {"endpoint": endpoint, "mode": "connect"},
                                    bare=True))
    received: dict = {}
    done = threading.Event()
    pub = session.declare_publisher(BARE_ZENOH_KEYS[0],
                                    congestion_control=zenoh.CongestionControl.BLOCK, express=True)
    sub = session.declare_subscriber(
        BARE_ZENOH_KEYS[1],
        lambda s: received.__setitem__(_SEQ.unpack_from(s.payload.to_bytes())[0],
                                       time.monotonic()))
    filler = bytes(size - _SEQ.size)
    send = lambda i: pub.put(_SEQ.pack(i) + filler)
    try:
        wait_for_echo(send, received, "zenoh")
        return paced_round_trips(send, n, rate, received, done)
    finally:
        sub.undeclare()
        pub.undeclare()
        session.close()
        echo.stop()


def protocol_zenoh(n: int, rate: float) -> np.ndarray:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    t = open_transport("zenoh", role="bench", endpoint=endpoint, mode="listen")
    echo = EchoProcess(echo_command("zenoh", {"endpoint": endpoint, "mode": "connect"}))
    try:
        rtts: list = []
        run_link_test(t, n, rate_hz=rate, rtt_sink=rtts)
        return np.array(rtts)
    finally:
        t.close()
        echo.stop()


def row(name: str, proto: list, bare: list, n: int) -> str:
    # ratio of each round's protocol run to the bare run just before it, median over rounds:
    # load from other processes changes between rounds more than within one
    r50 = np.median([np.percentile(p, 50) / np.percentile(b, 50) for p, b in zip(proto, bare)])
    r99 = np.median([np.percentile(p, 99) / np.percentile(b, 99) for p, b in zip(proto, bare)])
    proto, bare = np.concatenate(proto), np.concatenate(bare)
    p50, p99 = np.percentile(proto, [50, 99])
    b50, b99 = np.percentile(bare, [50, 99])
    return (f"| {name} | {p50:.3f} | {p99:.3f} | {b50:.3f} | {b99:.3f} | {r50:.2f} | "
            f"{r99:.2f} | {n - proto.size} / {n - bare.size} |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=500, help="messages per round and case")
    ap.add_argument("--rounds", type=int, default=4, help="rounds, bare and protocol alternating")
    ap.add_argument("--rate", type=float, default=1000.0, help="send rate, Hz")
    args = ap.parse_args()
    n, total = args.frames, args.frames * args.rounds
    frame = sensor_frame(0, random.Random(0))
    packet_size = len(encode_packet(pack(frame)))
    payload_size = len(pack(frame))
    rows = []
    with LinkedPty(relay="process") as link:  # relay off our GIL, as a UART driver would be
        bare, proto = [], []
        for _ in range(args.rounds):
            bare.append(bare_serial(link, n, args.rate, packet_size))
            proto.append(protocol_serial(link, n, args.rate))
        rows.append(row(f"pty serial ({packet_size} B packets)", proto, bare, total))
    bare, proto = [], []
    for _ in range(args.rounds):
        bare.append(bare_zenoh(n, args.rate, payload_size))
        proto.append(protocol_zenoh(n, args.rate))
    rows.append(row(f"Zenoh tcp loopback ({payload_size} B payloads)", proto, bare, total))
    print(f"Round trip at {args.rate:g} Hz, {total} messages per case ({args.rounds} rounds of "
          f"{n}), echo in another process (ms; ratio = median over rounds of protocol / bare)\n")
    print("| medium | protocol p50 | protocol p99 | bare p50 | bare p99 | ratio p50 | ratio p99 "
          "| lost (protocol / bare) |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(r)
    return 0


if __name__ == "__main__":
    sys.exit(main())
