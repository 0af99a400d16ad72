"""Command-line options naming a transport, shared by `bench link test` and the echo peer."""

from __future__ import annotations

import argparse
from typing import Any

from bench.transports.serialport import DEFAULT_BAUD

LINK_TRANSPORTS = ("serial", "zenoh", "can", "inproc")


def add_transport_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("transport")
    g.add_argument("--transport", required=True, choices=LINK_TRANSPORTS,
                   help="the medium to test")
    g.add_argument("--port", metavar="DEV",
                   help="serial: the device (e.g. /dev/ttyUSB0); can: the adapter's channel "
                        "(e.g. /dev/ttyACM0 for slcan, can0 for socketcan)")
    g.add_argument("--baud", type=int, default=DEFAULT_BAUD,
                   help="serial: line rate in baud (default %(default)s; slcan: the adapter's "
                        "tty baud rate)")
    g.add_argument("--endpoint", metavar="tcp/HOST:PORT",
                   help="zenoh: the endpoint one side listens on and the other connects to "
                        "(default tcp/127.0.0.1:7447, or a free loopback port for a started peer)")
    g.add_argument("--zenoh-mode", choices=("listen", "connect"),
                   help="zenoh: whether this side listens or connects (default: the bench "
                        "listens, the firmware connects)")
    g.add_argument("--bench-id", default="default",
                   help="zenoh: the <bench_id> chunk of the key space (default %(default)s)")
    g.add_argument("--interface", default=None,
                   help="can: any python-can interface (virtual, socketcan, slcan, pcan, ...; "
                        "default slcan)")
    g.add_argument("--channel", default=None,
                   help="can: the python-can channel (same as --port)")
    g.add_argument("--bitrate", type=int, default=None, help="can: bus bitrate in bit/s")
    g.add_argument("--can-option", action="append", default=[], metavar="KEY=VALUE",
                   help="can: extra keyword for can.Bus (repeatable), e.g. sleep_after_open=0")


def _literal(text: str) -> Any:
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return text


def can_options(pairs: list[str]) -> dict:
    out = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise ValueError(f"--can-option {pair!r}: expected KEY=VALUE")
        out[key] = _literal(value)
    return out


def transport_options(args: argparse.Namespace) -> dict:
    """open_transport() keyword options from parsed arguments (without role)."""
    t = args.transport
    if t == "serial":
        return {"port": args.port, "baud": args.baud}
    if t == "zenoh":
        opts = {"bench_id": args.bench_id}
        if args.endpoint:
            opts["endpoint"] = args.endpoint
        if args.zenoh_mode:
            opts["mode"] = args.zenoh_mode
        return opts
    if t == "can":
        opts = {"interface": args.interface or "slcan", "channel": args.channel or args.port}
        if args.bitrate:
            opts["bitrate"] = args.bitrate
        if opts["interface"] == "slcan":
            opts["tty_baudrate"] = args.baud
        opts.update(can_options(args.can_option))
        return opts
    return {}
