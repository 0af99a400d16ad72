"""The reference firmware core with one protocol abuse on top, as a program on a serial port:
what a firmware team's buggy HAL might do. The control itself is the reference's, so the robot
swings and catches: only the protocol check can fail the run.

    python -m tests.hostile_firmware --port /dev/pts/N --abuse duplicate|reset|unsent_telemetry|garbage|good
"""

from __future__ import annotations

import argparse
import sys

ABUSES = ("good", "duplicate", "reset", "unsent_telemetry", "garbage")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", required=True)
    ap.add_argument("--abuse", choices=ABUSES, required=True)
    ap.add_argument("--set", action="append", default=[])
    args = ap.parse_args(argv)
    from bench.firmware import FirmwareCore
    from bench.transports import open_transport
    from protocols import codec, frames

    config = {k: float(v) for k, v in (a.split("=", 1) for a in args.set)}
    core = FirmwareCore(config)
    t = open_transport("serial", role="firmware", port=args.port)
    reset = frames.pack(codec.encode("control", {"message": "RESET", "reset_flags": 0}))
    try:
        while True:
            f = t.recv(1.0)
            if f is None:
                continue
            payload = getattr(f, "payload", None) or frames.pack(f.msgs)
            if f.kind == "control":
                replies = core.control(payload)
                if codec.decode(f.msgs)[1].get("message") == "STOP":
                    return 0
            else:
                replies = core.step(payload)
            for kind, out in replies:
                t.send_payload(kind, out)
                if kind == "actuators" and args.abuse == "duplicate":
                    t.send_payload(kind, out)        # every answer twice
                if kind == "actuators" and args.abuse == "reset":
                    t.send_payload("control", reset)  # a RESET after every answer
                if kind == "actuators" and args.abuse == "garbage":   # no closing message
                    t.send_payload(kind, frames.pack(frames.unpack(out)[:1]))
                if kind == "telemetry" and args.abuse == "unsent_telemetry":
                    _, v = codec.decode(frames.unpack(out))
                    v.update(seq=4_000_000_000, fsm_state=7)   # DONE, for a frame never sent
                    t.send("telemetry", codec.encode("telemetry", v))
    except KeyboardInterrupt:
        return 0
    finally:
        t.close()


if __name__ == "__main__":
    sys.exit(main())
