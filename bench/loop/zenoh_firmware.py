"""The reference firmware as its own process over Zenoh (the `zenoh` rung).

The C core has no Zenoh HAL (zenoh-c is not on the package registries), so this host process
loads the same core (libbrachiator.so) and speaks Zenoh through the bench's own transport: a
separate process, a real Zenoh session, the firmware's own clock from the frames.

    python -m bench.loop.zenoh_firmware --endpoint tcp/127.0.0.1:7447 [--set key=value ...]
                                        [--lifeline FD]

It exits when the bench's lifeline closes (bench/lifeline.py), so a killed bench leaves no host
behind; on SIGTERM it closes its session first. The `zenoh` rung ends it with SIGKILL when its
link closes (bench/loop/rungs.py): it has nothing to report, and its peer is gone by then.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time

from bench import lifeline
from bench.errors import BenchError


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.loop.zenoh_firmware", description=__doc__.split("\n")[0])
    ap.add_argument("--endpoint", required=True, help="the bench's Zenoh endpoint (tcp/127.0.0.1:PORT)")
    ap.add_argument("--bench-id", default="default")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a field of the core's configuration (repeatable)")
    ap.add_argument("--idle-exit", type=float, default=30.0,
                    help="exit after this many seconds without a frame (default %(default)s)")
    lifeline.add_argument(ap)
    args = ap.parse_args(argv)
    lifeline.watch(args.lifeline, "zenoh_firmware")
    from bench.firmware import FirmwareCore
    from bench.transports.zenohlink import ZenohTransport
    from bench.values import parse_assignments, parse_number

    def value(text, where):
        if "," in text:
            return [parse_number(x, where) for x in text.split(",")]
        return parse_number(text, where)

    try:
        core = FirmwareCore(parse_assignments(args.set, "--set", convert=value))
        t = ZenohTransport.between_ours("firmware", args.endpoint, "connect",
                                        args.bench_id)   # as the bench's end
    except BenchError as exc:
        print(f"zenoh_firmware: error: {exc}", file=sys.stderr)
        return 2
    from protocols import codec, frames
    signal.signal(signal.SIGTERM, _interrupt)   # unwind from here on: the session is closed
    last = time.monotonic()
    realtime = False   # the wall-clock watchdog acts only in a real-time run, as on the MCU HAL:
    try:               # in lockstep the firmware's only clock is the frames' bench time
        while True:
            f = t.recv(0.01)
            now = time.monotonic()
            if f is None:
                if now - last > args.idle_exit:
                    return 0
                replies = core.idle(int((now - last) * 1e6)) if realtime else []
            else:
                last = now
                payload = getattr(f, "payload", None) or frames.pack(f.msgs)
                if f.kind == "control":
                    realtime = _start_mode(codec, f.msgs, realtime)
                    replies = core.control(payload)
                else:
                    replies = core.step(payload)
            for kind, out in replies:
                t.send_payload(kind, out)   # the core's packed reply, as it is
    except KeyboardInterrupt:
        return 0
    finally:
        t.close()


def _start_mode(codec, msgs, realtime: bool) -> bool:
    """START says lockstep (0) or real time (1); STOP and RESET end a real-time run."""
    try:
        _, v = codec.decode(msgs)
    except Exception:  # noqa: BLE001 - the core refuses a bad frame itself
        return realtime
    if v.get("message") == "START":
        return int(v.get("start_mode", 0)) == 1
    if v.get("message") in ("STOP", "RESET"):
        return False
    return realtime


if __name__ == "__main__":
    sys.exit(main())
