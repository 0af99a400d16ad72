"""Round-trip latency over pty serial and Zenoh at 1 kHz, against a bare echo on the same medium.

    python benchmarks/bench_latency.py [--frames 500] [--rounds 4] [--rate 1000]

For each medium, in the same run:
  * protocol: `bench link test`'s loop (bench.transports.linktest): real sensor frames, codec +
    framing (COBS/CRC on serial) on both ends, the echo peer a separate process
    (bench.transports.echo) unpacking and re-packing every frame;
  * bare: the same number of same-sized messages at the same rate, echoed as raw bytes
    (serial: `echo --bare` writes back what it reads, over the same pty pair) or as raw samples
    (zenoh: a plain put/subscribe echo on its own keys), with no protocol layer at either end.
Each is measured twice: ping-pong (one message in flight, one sent every 1/rate s) and stream
(one sent every 1/rate s whatever is in flight, as `bench link test --rate` does).
The ratio protocol / bare is the cost of our layers over the medium's own. The two alternate in
--rounds rounds so that load from other processes hits both alike; the table gives percentiles of
all rounds pooled, and the ratios as the median over rounds of (protocol round / bare round).
CPU per round trip (user + system time of each process over the paced run, divided by the
messages) is the load-independent part of the comparison. Prints markdown tables (the figures in
docs/PERFORMANCE.md).
"""

from __future__ import annotations

import argparse
import os
import random
import struct
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import serial  # noqa: E402
import zenoh  # noqa: E402

from bench.transports import open_transport  # noqa: E402
from bench.values import int_arg, number_arg  # noqa: E402
from bench.transports.echo import BARE_ZENOH_KEYS  # noqa: E402
from bench.transports.linktest import (EchoProcess, echo_command, free_tcp_port,  # noqa: E402
                                       run_link_test, sensor_frame)
from bench.transports.pty import LinkedPty  # noqa: E402
from bench.transports.zenohlink import open_session  # noqa: E402
from protocols.frames import pack  # noqa: E402
from protocols.serial_framing import encode_packet  # noqa: E402

_SEQ = struct.Struct("<I")
_TICK = os.sysconf("SC_CLK_TCK")


@dataclass
class Run:
    rtt_ms: np.ndarray
    bench_cpu_us: float  # per message, this process (all threads)
    echo_cpu_us: float  # per message, the echo process


def process_cpu_s(pid: int) -> float:
    """User + system CPU seconds of another process, from /proc."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / _TICK


def paced_round_trips(send, n: int, rate: float, received: dict) -> np.ndarray:
    """Send n numbered messages at `rate`; `received[i]` is filled by a receiver. RTTs in ms."""
    sent_at = np.full(n, np.nan)
    t0 = time.monotonic() + 0.05
    for i in range(n):
        delay = t0 + i / rate - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        sent_at[i] = time.monotonic()
        send(i)
    deadline = time.monotonic() + 2.0
    while len(received) < n and time.monotonic() < deadline:
        time.sleep(0.01)
    return np.array([received[i] - sent_at[i] for i in range(n) if i in received]) * 1e3


def measured(echo: EchoProcess, n: int, work) -> Run:
    cpu0, echo0 = time.process_time(), process_cpu_s(echo.proc.pid)
    rtt = work()
    cpu, echo_cpu = time.process_time() - cpu0, process_cpu_s(echo.proc.pid) - echo0
    return Run(rtt, cpu / n * 1e6, echo_cpu / n * 1e6)


def wait_for_echo(send, received: dict, what: str, timeout: float = 10.0) -> None:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        send(0xFFFFFFFF)
        t = time.monotonic() + 0.1
        while time.monotonic() < t:
            if 0xFFFFFFFF in received:
                time.sleep(0.1)
                received.clear()
                return
            time.sleep(0.005)
    raise SystemExit(f"bench_latency: the bare {what} echo never answered")


def bare_serial(link: LinkedPty, n: int, rate: float, size: int) -> tuple[Run, Run]:
    echo = EchoProcess(echo_command("serial", {"port": link.b_path}, bare=True))
    port = serial.serial_for_url(link.a_path, baudrate=1_000_000, timeout=0.01)
    filler = bytes(range(1, size - _SEQ.size + 1))
    send = lambda i: port.write(_SEQ.pack(i) + filler)

    def read_one(timeout: float):
        buf, t_end = b"", time.monotonic() + timeout
        while len(buf) < size and time.monotonic() < t_end:
            buf += port.read(size - len(buf))
        return _SEQ.unpack_from(buf)[0] if len(buf) == size else None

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
    try:
        for _ in range(100):  # until the echo is up
            send(0xFFFFFFFF)
            if read_one(0.1) == 0xFFFFFFFF:
                break
        else:
            raise SystemExit("bench_latency: the bare serial echo never answered")
        port.reset_input_buffer()

        def pings():
            rtt, t0 = [], time.monotonic()
            for i in range(n):
                sleep_until(t0 + i / rate)
                t1 = time.monotonic()
                send(i)
                if read_one(1.0) == i:
                    rtt.append(time.monotonic() - t1)
            return np.array(rtt) * 1e3

        ping = measured(echo, n, pings)
        th.start()
        stream = measured(echo, n, lambda: paced_round_trips(send, n, rate, received))
        return stream, ping
    finally:
        done.set()
        if th.is_alive():
            th.join()
        port.close()
        echo.stop()


def sleep_until(t: float) -> None:
    delay = t - time.monotonic()
    if delay > 0:
        time.sleep(delay)


def protocol_ping_pong(t, n: int, rate: float) -> np.ndarray:
    """One frame in flight at a time, one every 1/rate s: the round trip without queueing."""
    rng = random.Random(1)
    frames = [sensor_frame(i, rng) for i in range(n)]
    rtt, t0 = [], time.monotonic()
    for i, msgs in enumerate(frames):
        sleep_until(t0 + i / rate)
        t1 = time.monotonic()
        t.send("sensors", msgs)
        t_end = t1 + 1.0
        while (left := t_end - time.monotonic()) > 0:
            got = t.recv(left)
            if got is not None and got.msgs == msgs:
                rtt.append(got.t_recv - t1)  # arrival, as the bare reader thread stamps it
                break
    return np.array(rtt) * 1e3


def protocol_run(t, echo: EchoProcess, n: int, rate: float) -> tuple[Run, Run]:
    run_link_test(t, 1)  # the echo is up and answering before we count its CPU
    ping = measured(echo, n, lambda: protocol_ping_pong(t, n, rate))
    rtts: list = []
    echo0 = process_cpu_s(echo.proc.pid)
    result = run_link_test(t, n, rate_hz=rate, rtt_sink=rtts)
    echo_cpu = process_cpu_s(echo.proc.pid) - echo0
    # the bench's CPU over the paced run only, not while it made the frames
    return Run(np.array(rtts), result["bench_cpu_s"] / n * 1e6, echo_cpu / n * 1e6), ping


def protocol_serial(link: LinkedPty, n: int, rate: float) -> tuple[Run, Run]:
    echo = EchoProcess(echo_command("serial", {"port": link.b_path}))
    t = open_transport("serial", role="bench", port=link.a_path)
    try:
        return protocol_run(t, echo, n, rate)
    finally:
        t.close()
        echo.stop()


def bare_zenoh(n: int, rate: float, size: int) -> tuple[Run, Run]:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    # open_session: explicit loopback endpoints, multicast scouting and gossip off
    session = open_session([endpoint], [])
    echo = EchoProcess(echo_command("zenoh", {"endpoint": endpoint, "mode": "connect"},
                                    bare=True))
    received: dict = {}
    arrived = threading.Event()

    def on_sample(sample):
        received[_SEQ.unpack_from(sample.payload.to_bytes())[0]] = time.monotonic()
        arrived.set()

    pub = session.declare_publisher(BARE_ZENOH_KEYS[0],
                                    congestion_control=zenoh.CongestionControl.BLOCK, express=True)
    sub = session.declare_subscriber(BARE_ZENOH_KEYS[1], on_sample)
    filler = bytes(size - _SEQ.size)
    send = lambda i: pub.put(_SEQ.pack(i) + filler)

    def pings():
        rtt, t0 = [], time.monotonic()
        for i in range(n):
            sleep_until(t0 + i / rate)
            arrived.clear()
            t1 = time.monotonic()
            send(i)
            t_end = t1 + 1.0
            while i not in received and (left := t_end - time.monotonic()) > 0:
                arrived.wait(left)
                arrived.clear()
            if i in received:
                rtt.append(received[i] - t1)
        received.clear()
        return np.array(rtt) * 1e3

    try:
        wait_for_echo(send, received, "zenoh")
        ping = measured(echo, n, pings)
        return measured(echo, n, lambda: paced_round_trips(send, n, rate, received)), ping
    finally:
        sub.undeclare()
        pub.undeclare()
        session.close()
        echo.stop()


def protocol_zenoh(n: int, rate: float) -> tuple[Run, Run]:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    t = open_transport("zenoh", role="bench", endpoint=endpoint, mode="listen")
    echo = EchoProcess(echo_command("zenoh", {"endpoint": endpoint, "mode": "connect"}))
    try:
        return protocol_run(t, echo, n, rate)
    finally:
        t.close()
        echo.stop()


def latency_row(name: str, proto: list[Run], bare: list[Run], n: int) -> str:
    # each round's protocol run against the bare run just before it, median over rounds: load
    # from other processes changes between rounds more than within one
    def ratio(q):
        return np.median([np.percentile(p.rtt_ms, q) / np.percentile(b.rtt_ms, q)
                          for p, b in zip(proto, bare)])

    p_all = np.concatenate([r.rtt_ms for r in proto])
    b_all = np.concatenate([r.rtt_ms for r in bare])
    p50, p99 = np.percentile(p_all, [50, 99])
    b50, b99 = np.percentile(b_all, [50, 99])
    return (f"| {name} | {p50:.3f} | {p99:.3f} | {b50:.3f} | {b99:.3f} | {ratio(50):.2f} | "
            f"{ratio(99):.2f} | {n - p_all.size} / {n - b_all.size} |")


def cpu_row(name: str, proto: list[Run], bare: list[Run]) -> str:
    pb, pe, bb, be = (np.median([getattr(r, a) for r in runs]) for runs, a in
                      ((proto, "bench_cpu_us"), (proto, "echo_cpu_us"), (bare, "bench_cpu_us"),
                       (bare, "echo_cpu_us")))
    return f"| {name} | {pb:.0f} | {pe:.0f} | {bb:.0f} | {be:.0f} | {(pb + pe) / (bb + be):.2f} |"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int_arg("--frames", low=1), default=500,
                    help="messages per round and case")
    ap.add_argument("--rounds", type=int_arg("--rounds", low=1), default=4,
                    help="rounds, bare and protocol alternating")
    ap.add_argument("--rate", type=number_arg("--rate", low=0, low_open=True), default=1000.0,
                    help="send rate, Hz")
    args = ap.parse_args()
    n, total = args.frames, args.frames * args.rounds
    frame = sensor_frame(0, random.Random(0))
    packet_size = len(encode_packet(pack(frame)))
    payload_size = len(pack(frame))
    media = [(f"pty serial ({packet_size} B packets)", None),
             (f"Zenoh tcp loopback ({payload_size} B payloads)", None)]
    runs = {m: {"bare": [], "proto": [], "bare_ping": [], "proto_ping": []} for m, _ in media}
    with LinkedPty(relay="process") as link:  # relay off our GIL, as a UART driver would be
        r = runs[media[0][0]]
        for _ in range(args.rounds):
            for key, (stream, ping) in (("bare", bare_serial(link, n, args.rate, packet_size)),
                                        ("proto", protocol_serial(link, n, args.rate))):
                r[key].append(stream)
                r[key + "_ping"].append(ping)
    r = runs[media[1][0]]
    for _ in range(args.rounds):
        for key, (stream, ping) in (("bare", bare_zenoh(n, args.rate, payload_size)),
                                    ("proto", protocol_zenoh(n, args.rate))):
            r[key].append(stream)
            r[key + "_ping"].append(ping)
    print(f"Round trips at {args.rate:g} Hz, {total} messages per case ({args.rounds} rounds of "
          f"{n}), echo in another process; load average {os.getloadavg()[0]:.1f}")
    head = ("| medium | protocol p50 ms | protocol p99 ms | bare p50 ms | bare p99 ms "
            "| ratio p50 | ratio p99 | lost (protocol / bare) |\n|---|---:|---:|---:|---:|---:|---:|---:|")
    print("\nPing-pong: one message in flight, one sent every 1/rate s\n")
    print(head)
    for m, r in runs.items():
        print(latency_row(m, r["proto_ping"], r["bare_ping"], total))
    print("\nStream: sent every 1/rate s whatever is in flight (`bench link test --rate`)\n")
    print(head)
    for m, r in runs.items():
        print(latency_row(m, r["proto"], r["bare"], total))
    print("\nCPU per round trip in the stream, µs (median over rounds)\n")
    print("| medium | protocol: bench | protocol: echo | bare: bench | bare: echo "
          "| ratio (both ends) |")
    print("|---|---:|---:|---:|---:|---:|")
    for m, r in runs.items():
        print(cpu_row(m, r["proto"], r["bare"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
