"""`bench link test`: check a link the way a user checks a new board.

Sends N numbered sensor frames to an echo peer (started here over a medium set up here, or with
--port a board running an echo firmware) and writes what came back to a JSON file.
Exit codes: 0 the link works, 1 the link is broken (no answer), 2 bad input, 3 worse than
--max-loss.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict
from pathlib import Path

from bench.errors import UserError

EXIT_BROKEN = 1
EXIT_DEGRADED = 3


def register(subparsers) -> None:
    from bench.transports.options import add_transport_arguments

    link = subparsers.add_parser("link", help="check a transport link (serial, Zenoh, CAN)",
                                 description="Transport link checks.")
    sub = link.add_subparsers(dest="link_command", metavar="SUBCOMMAND")
    sub.required = True
    p = sub.add_parser(
        "test", help="send N sensor frames to an echo peer and report loss and round-trip time",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_transport_arguments(p)
    p.add_argument("--frames", type=int, default=1000, metavar="N",
                   help="sensor frames to send (default %(default)s)")
    p.add_argument("--json", required=True, metavar="OUT", help="write the results here")
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="pace the frames at HZ (default: as fast as the link takes them)")
    p.add_argument("--fault", action="append", default=[], metavar="KIND=VALUE[@DIR]",
                   help="inject a fault at this end (repeatable): drop_messages, corrupt_bytes, "
                        "drop_bytes (probabilities), latency, jitter (s); DIR both (default), "
                        "sensors (outgoing) or actuators (incoming)")
    p.add_argument("--seed", type=int, default=0, help="seed of frame contents and faults")
    p.add_argument("--external-peer", action="store_true",
                   help="do not start an echo peer: one is already there (implied by --port)")
    p.add_argument("--connect-timeout", type=float, default=10.0, metavar="S",
                   help="give up if the peer has not answered after S seconds (default 10)")
    p.add_argument("--drain-timeout", type=float, default=1.0, metavar="S",
                   help="after the last frame, wait S seconds of silence before counting the "
                        "rest as lost (default 1)")
    p.add_argument("--max-loss", type=float, default=None, metavar="FRACTION",
                   help="exit 3 if more than this fraction of frames is lost (corrupt ones "
                        "included)")
    p.set_defaults(func=run)


def _say(msg: str) -> None:
    print(f"link test: {msg}", file=sys.stderr, flush=True)


def run(args) -> int:
    from bench.transports import TransportError, open_transport
    from bench.transports.faults import FaultyTransport, parse_fault_option, split_by_direction
    from bench.transports.linktest import RESULT_KEYS, EchoPeer, LinkBroken, LinkBrokenWith, \
        run_link_test
    from bench.transports.options import transport_options

    if args.frames < 1:
        raise UserError(f"--frames must be at least 1, got {args.frames}")
    if args.rate is not None and not (args.rate > 0 and math.isfinite(args.rate)):
        raise UserError(f"--rate must be a positive number of Hz, got {args.rate}")
    if args.connect_timeout <= 0 or args.drain_timeout <= 0:
        raise UserError("--connect-timeout and --drain-timeout must be positive")
    if args.max_loss is not None and not 0 <= args.max_loss <= 1:
        raise UserError(f"--max-loss must be a fraction in [0, 1], got {args.max_loss}")
    try:
        fault_opts = [parse_fault_option(f) for f in args.fault]
        send_faults, recv_faults = split_by_direction(fault_opts, role="bench")
        options = transport_options(args)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    out = Path(args.json)
    if out.is_dir():
        raise UserError(f"--json {out}: is a directory; give a file name")
    external = args.external_peer or bool(args.port)
    if args.transport == "serial" and external and not args.port:
        raise UserError("--external-peer with serial needs --port DEV")
    if args.transport == "inproc" and external:
        raise UserError("inproc has no external peer: it is in this process")

    peer = None
    transport = None
    result = None
    try:
        try:
            if not external:
                _say(f"starting an echo peer over {args.transport}")
                peer = EchoPeer(args.transport, options)
                options = peer.bench_options
            transport = open_transport(args.transport, role="bench", **options)
            if send_faults or recv_faults:
                transport = FaultyTransport(transport, send=send_faults, recv=recv_faults,
                                            seed=args.seed)
        except TransportError as exc:
            raise UserError(str(exc)) from None
        try:
            result = run_link_test(transport, args.frames, rate_hz=args.rate, seed=args.seed,
                                   connect_timeout=args.connect_timeout,
                                   drain_timeout=args.drain_timeout, progress=_say)
            error = None
        except LinkBroken as exc:
            result = getattr(exc, "result", None) if isinstance(exc, LinkBrokenWith) else None
            error = str(exc) + (peer.describe_failure() if peer else "")
        except TransportError as exc:
            error = f"the link failed: {exc}"
    finally:
        if transport is not None:
            transport.close()
        if peer is not None:
            peer.close()

    if result is None:
        result = {"transport": args.transport, "frames": args.frames, "rate_hz": args.rate,
                  "sent": 0, "received": 0, "lost": 0, "reordered": 0, "duplicated": 0,
                  "corrupt": 0}
    result.update(peer="external" if external else "started", ok=error is None, error=error,
                  faults={"sensors": asdict(send_faults), "actuators": asdict(recv_faults)},
                  seed=args.seed)
    for key in RESULT_KEYS:
        result.setdefault(key, None)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result, indent=2, default=str) + "\n")
    except OSError as exc:
        raise UserError(f"--json {out}: cannot write: {exc.strerror}") from None
    if error is not None:
        print(f"bench: link broken: {error}", file=sys.stderr)
        return EXIT_BROKEN
    _say(f"results in {out}")
    if args.max_loss is not None:
        bad = result["lost"] / max(1, result["sent"])  # a corrupt frame is a lost one too
        if bad > args.max_loss:
            print(f"bench: link degraded: {bad:.4%} of frames lost, more than "
                  f"--max-loss {args.max_loss:.4%}", file=sys.stderr)
            return EXIT_DEGRADED
    return 0
