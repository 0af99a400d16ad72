"""`bench link test`: check a link the way a user checks a new board.

Sends N numbered sensor frames to an echo peer (started here over a medium set up here, or with
--port a board running an echo firmware) and writes what came back to a JSON file.
Exit codes: 0 the link works, 1 the link is broken (no answer, the peer died, the link stalled),
2 bad input, 3 more frames lost than --max-loss allows (default 0: any lost or corrupt frame).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import asdict

from bench.console import add_verbosity
from bench.errors import UserError
from bench.values import int_arg, number_arg

EXIT_BROKEN = 1
EXIT_DEGRADED = 3


def register(subparsers) -> None:
    from bench.files import output_arg
    from bench.transports.options import add_transport_arguments

    link = subparsers.add_parser("link", help="check a transport link (serial, Zenoh, CAN)",
                                 description="Transport link checks.")
    sub = link.add_subparsers(dest="link_command", metavar="SUBCOMMAND")
    sub.required = True
    p = sub.add_parser(
        "test", help="send N sensor frames to an echo peer and report loss and round-trip time",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_transport_arguments(p)
    p.add_argument("--frames", type=int_arg("--frames", low=1, high=10_000_000), default=1000,
                   metavar="N",
                   help="sensor frames to send (default %(default)s)")
    p.add_argument("--json-out", type=output_arg("--json-out"), metavar="OUT",
                   help="write the results as JSON here")
    p.add_argument("--json", action="store_true", help="print the results as JSON on stdout")
    p.add_argument("--rate", type=number_arg("--rate", low=0, high=1e6, low_open=True),
                   default=None, metavar="HZ",
                   help="pace the frames at HZ (default: as fast as the link takes them)")
    p.add_argument("--fault", action="append", default=[], metavar="KIND=VALUE[@DIR]",
                   help="inject a fault at this end for the whole run (repeatable), checked as a "
                        "scenario's [[faults]] table: drop_messages, corrupt_bytes, drop_bytes "
                        "(probabilities in [0, 1]), latency, jitter (s); DIR both (default), "
                        "sensors (outgoing) or actuators (incoming)")
    p.add_argument("--seed", type=int_arg("--seed", low=0), default=0, help="seed of frame contents and faults")
    p.add_argument("--external-peer", action="store_true",
                   help="do not start an echo peer: one is already there (implied by --port)")
    p.add_argument("--connect-timeout", type=number_arg("--connect-timeout", low=0, high=3600,
                                                        low_open=True),
                   default=10.0, metavar="S",
                   help="give up if the peer has not answered after S seconds, or once a send "
                        "has blocked that long with nothing received (default 10)")
    p.add_argument("--drain-timeout", type=number_arg("--drain-timeout", low=0, high=3600,
                                                      low_open=True),
                   default=1.0, metavar="S",
                   help="after the last frame, wait S seconds of silence before counting the "
                        "rest as lost (default 1)")
    p.add_argument("--max-loss", type=number_arg("--max-loss", low=0, high=1), default=0.0,
                   metavar="FRACTION",
                   help="the link passes (ok, exit 0) only if at most this fraction of the frames "
                        "is lost, corrupt ones included; else exit 3 (default 0: any loss fails; "
                        "give one with --fault)")
    add_verbosity(p)
    p.set_defaults(func=run)


def _say(msg: str) -> None:
    print(f"link test: {msg}", file=sys.stderr, flush=True)


def _passes(result: dict, max_loss: float) -> bool:
    """The link check's verdict on loss: at most ``max_loss`` of the sent frames lost."""
    return result["lost"] <= max_loss * result["sent"]


def run(args) -> int:
    from bench.faults import check_byte_faults, link_faults, parse_fault_option
    from bench.faults.injector import FaultyTransport
    from bench.files import check_output_file, dumps_json, write_json
    from bench.transports import TransportError, open_transport
    from bench.transports.linktest import RESULT_KEYS, EchoPeer, LinkBroken, LinkBrokenWith, \
        run_link_test
    from bench.transports.options import options_from_args

    faults = [parse_fault_option(text, i) for i, text in enumerate(args.fault)]
    check_byte_faults(faults, args.transport, label=lambda f: f"--fault {args.fault[f.index]!r}")
    send_faults, recv_faults = link_faults(faults, args.transport, role="bench")
    options = options_from_args(args)
    out = check_output_file(args.json_out, flag="--json-out") if args.json_out else None
    external = args.external_peer or bool(args.port)
    if args.transport == "serial" and external and not args.port:
        raise UserError("--external-peer with serial needs --port DEV")
    if args.transport == "inproc" and external:
        raise UserError("inproc has no external peer: it is in this process")

    peer = None
    transport = None
    result = None
    try:
        if not external:
            _say(f"starting an echo peer over {args.transport}")
            peer = EchoPeer(args.transport, options)
            options = peer.bench
        transport = open_transport(args.transport, role="bench", options=options)
        if faults:
            transport = FaultyTransport(transport, send=send_faults, recv=recv_faults,
                                        seed=args.seed)
        try:
            result = run_link_test(transport, args.frames, rate_hz=args.rate, seed=args.seed,
                                   connect_timeout=args.connect_timeout,
                                   drain_timeout=args.drain_timeout, progress=_say,
                                   peer_gone=peer.gone if peer else None)
            error = None
        except LinkBroken as exc:
            result = exc.result if isinstance(exc, LinkBrokenWith) else None
            error = str(exc)
        except TransportError as exc:
            if transport is None:
                raise
            error = f"the link failed: {exc}"
    finally:
        if transport is not None:
            transport.close()
        if peer is not None:
            peer.close()

    if result is None:
        result = {"transport": args.transport, "frames": args.frames, "rate_hz": args.rate,
                  "sent": 0, "received": 0, "lost": 0, "in_flight": 0, "reordered": 0,
                  "duplicated": 0, "corrupt": 0}
    passed = error is None and _passes(result, args.max_loss)
    result.update(peer="external" if external else "started", ok=passed, error=error,
                  max_loss=args.max_loss,
                  faults={"sensors": asdict(send_faults), "actuators": asdict(recv_faults)},
                  seed=args.seed)
    for key in RESULT_KEYS:
        result.setdefault(key, None)
    if out is not None:
        write_json(out, result)
    if args.json:
        sys.stdout.write(dumps_json(result))
    if error is not None:
        print(f"bench: link broken: {error}", file=sys.stderr)
        return EXIT_BROKEN
    if out is not None:
        _say(f"results in {out}")
    if not passed:
        print(f"bench: link degraded: {result['lost']} of {result['sent']} frames lost "
              f"({result['lost'] / max(1, result['sent']):.4%}), more than --max-loss "
              f"{args.max_loss:.4%}", file=sys.stderr)
        return EXIT_DEGRADED
    return 0
