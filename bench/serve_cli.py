"""`bench serve`: the telemetry service — the plant and the loop behind Zenoh (docs/serve.md)."""

from __future__ import annotations

import signal
import sys
from pathlib import Path

from bench.console import QUIET, add_verbosity, verbosity


def register(sub) -> None:
    from bench.files import output_arg
    from bench.transports.endpoints import DEFAULT_ENDPOINT
    p = sub.add_parser(
        "serve", help="a long-running service: runs on request, telemetry on Zenoh",
        description="Host the plant and the loop; publish each run's telemetry, events and status "
                    "on Zenoh under brachiator/<bench-id>/service/ and take requests (start, stop, "
                    "status, set) through queryables under brachiator/<bench-id>/service/ctl/. "
                    "Listens on loopback with multicast scouting and gossip off unless "
                    "--zenoh-config says otherwise (docs/serve.md: a lab network behind a router). "
                    "Runs until SIGINT or SIGTERM.")
    p.add_argument("--endpoint", default=DEFAULT_ENDPOINT, metavar="tcp/HOST:PORT",
                   help="where the service listens (default %(default)s; an address on all "
                        "interfaces is refused)")
    p.add_argument("--bench-id", default="default", metavar="ID",
                   help="the <bench_id> chunk of the key space (default %(default)s)")
    p.add_argument("--runs", type=output_arg("--runs"), default=Path("runs/service"), metavar="DIR",
                   help="where each run's folder goes (default %(default)s)")
    p.add_argument("--zenoh-config", type=Path, metavar="FILE",
                   help="a Zenoh JSON5 config (router, TLS, access control) instead of the "
                        "loopback peer; --endpoint is then ignored")
    add_verbosity(p)
    p.set_defaults(func=cmd_serve)


def cmd_serve(args) -> int:
    from bench.errors import UserInputError
    from bench.serve import Service
    from bench.serve import keys as K
    from bench.transports.endpoints import key_chunk_error, loopback_endpoint_error

    if msg := key_chunk_error(args.bench_id):
        raise UserInputError(f"--bench-id {args.bench_id!r}: {msg}")
    if args.zenoh_config is None and (msg := loopback_endpoint_error(args.endpoint)):
        raise UserInputError(f"--endpoint {args.endpoint!r}: {msg}")
    if args.zenoh_config is not None and not args.zenoh_config.is_file():
        raise UserInputError(f"--zenoh-config {args.zenoh_config}: no such file")
    log = None if verbosity(args) == QUIET else (lambda line: print(f"bench serve: {line}", file=sys.stderr, flush=True))
    from bench.files import check_output_dir
    check_output_dir(args.runs, flag="--runs")   # a bad runs folder: exit 2 now, not per request
    svc = Service(args.endpoint, args.bench_id, args.runs, config_file=args.zenoh_config, log=log)
    signal.signal(signal.SIGTERM, lambda *_: svc.close())
    where = args.zenoh_config or args.endpoint
    print(f"serving on {where}: streams {K.stream_key(args.bench_id, '{telemetry,events,state}')}, "
          f"requests {K.request_key(args.bench_id, '{start,stop,status,set}')}", flush=True)
    try:
        while not svc.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        svc.close()
    return 0
