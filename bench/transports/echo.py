"""An echo peer: sends every frame it receives straight back (``bench link test`` talks to it).

    python -m bench.transports.echo --transport serial --port /dev/pts/7
    python -m bench.transports.echo --transport zenoh --endpoint tcp/127.0.0.1:7447
    python -m bench.transports.echo --transport can --interface slcan --port /dev/pts/9

It plays the firmware role. ``--bare`` echoes raw bytes (serial) or raw samples (zenoh) without
the protocol layers: the baseline of benchmarks/bench_latency.py. Runs until SIGTERM / SIGINT,
until ``--idle-exit`` seconds pass without traffic, or until its ``--lifeline`` closes (the
process that started it is gone: bench/lifeline.py).
"""

from __future__ import annotations

import argparse
import signal
import sys
import time

from bench import lifeline
from bench.errors import BenchError
from bench.values import number_arg
from bench.transports import open_transport
from bench.transports.endpoints import DEFAULT_ENDPOINT, ZENOH_KEY_ROOT as KEY_ROOT
from bench.transports.options import add_transport_arguments, options_from_args
from protocols.errors import FrameError

BARE_ZENOH_KEYS = (f"{KEY_ROOT}/bare/ping", f"{KEY_ROOT}/bare/pong")


class _Stop(Exception):
    pass


def _on_signal(signum, frame):
    raise _Stop()


def echo_frames(args, opts) -> int:
    t = open_transport(opts.transport, role="firmware", options=opts)
    print(f"echo: {opts.transport} ready", file=sys.stderr, flush=True)
    last = time.monotonic()
    try:
        while True:
            frame = t.recv(0.2)
            if frame is not None:
                try:
                    t.send(frame.kind, frame.msgs)
                except FrameError as exc:  # one bad frame must not end the peer
                    print(f"echo: not echoed: {exc}", file=sys.stderr, flush=True)
                last = time.monotonic()
            elif args.idle_exit and time.monotonic() - last > args.idle_exit:
                return 0
    finally:
        t.close()


def echo_bare_serial(args, opts) -> int:
    import serial

    port = serial.serial_for_url(opts.port, baudrate=opts.baud, timeout=0.2)
    print("echo: bare serial ready", file=sys.stderr, flush=True)
    last = time.monotonic()
    try:
        while True:
            data = port.read(max(1, port.in_waiting))
            if data:
                port.write(data)
                last = time.monotonic()
            elif args.idle_exit and time.monotonic() - last > args.idle_exit:
                return 0
    finally:
        port.close()


def echo_bare_zenoh(args, opts) -> int:
    import threading

    import zenoh

    from bench.transports.zenohlink import open_session

    endpoint = opts.endpoint or DEFAULT_ENDPOINT
    listen = opts.mode == "listen"
    # open_session: explicit loopback endpoints, multicast scouting and gossip off
    session = open_session([endpoint] if listen else [], [] if listen else [endpoint])
    pub = session.declare_publisher(BARE_ZENOH_KEYS[1],
                                    congestion_control=zenoh.CongestionControl.BLOCK, express=True)
    seen = threading.Event()
    sub = session.declare_subscriber(
        BARE_ZENOH_KEYS[0], lambda s: (pub.put(s.payload.to_bytes()), seen.set()))
    print("echo: bare zenoh ready", file=sys.stderr, flush=True)
    try:
        while True:
            if not seen.wait(args.idle_exit or None) and args.idle_exit:
                return 0
            seen.clear()
    finally:
        sub.undeclare()
        pub.undeclare()
        session.close()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.transports.echo",
                                     description="Echo every received frame back (firmware role).")
    add_transport_arguments(parser)
    parser.add_argument("--bare", action="store_true",
                        help="echo raw bytes / samples, without the protocol (serial, zenoh)")
    parser.add_argument("--idle-exit", type=number_arg("--idle-exit", low=0), default=0.0,
                        metavar="S",
                        help="exit after S seconds without traffic (default: never)")
    lifeline.add_argument(parser)
    args = parser.parse_args(argv)
    signal.signal(signal.SIGTERM, _on_signal)
    lifeline.watch(args.lifeline, "echo")
    try:
        opts = options_from_args(args)
        if args.bare:
            if args.transport == "serial":
                return echo_bare_serial(args, opts)
            if args.transport == "zenoh":
                return echo_bare_zenoh(args, opts)
            parser.error("--bare is for serial and zenoh")
        return echo_frames(args, opts)
    except (_Stop, KeyboardInterrupt):
        return 0
    except (BenchError, ValueError) as exc:
        print(f"echo: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
