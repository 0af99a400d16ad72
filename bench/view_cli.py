"""`bench view DIR`: open a finished run in rerun with the dashboard's blueprint."""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from bench.console import add_verbosity
from bench.errors import UserInputError


def register(sub) -> None:
    from bench.values import int_arg
    p = sub.add_parser("view", help="open a finished run in the rerun dashboard",
                       description="Open a run folder in rerun with the live dashboard's blueprint "
                                   "(docs/dashboard.md): the native viewer (needs a display) or, "
                                   "with --serve, the web viewer on 127.0.0.1 only. The run's "
                                   "run.rrd is written from its record when it has none, into "
                                   "the viewer as it goes.")
    p.add_argument("run_dir", type=Path, metavar="DIR", help="a run folder (bench run --out DIR)")
    p.add_argument("--serve", action="store_true",
                   help="serve the web viewer on 127.0.0.1 and print its URL (Ctrl-C stops it)")
    p.add_argument("--web-port", type=int_arg("--web-port", low=0, high=65535), default=None,
                   metavar="N", help="the web viewer's HTTP port with --serve (default 9090; 0 = any free)")
    p.add_argument("--regenerate", action="store_true",
                   help="write run.rrd again from the record (e.g. after a dashboard change)")
    p.add_argument("--allow-partial", action="store_true",
                   help="write run.rrd from a partial archive (cut short, or of a run that did "
                        "not end) when the run has nothing whole; without it that is an error "
                        "(exit 1)")
    add_verbosity(p)
    p.set_defaults(func=cmd_view)


def cmd_view(args) -> int:
    import dashboards
    from dashboards import viewer as V
    from dashboards.replay import run_parameters, send_rrd
    run_dir: Path = args.run_dir
    if not run_dir.is_dir():
        raise UserInputError(f"{run_dir}: no such run folder")
    if args.web_port is not None and not args.serve:
        raise UserInputError("--web-port: only with --serve")
    if not args.serve:
        V.require_display()          # before any work: a clear error without a display
    rrd = run_dir / dashboards.RRD_FILE
    remake = args.regenerate or not rrd.is_file()
    if remake:                       # a folder that is no (whole) run fails before a viewer starts
        from bench.record import open_run
        open_run(run_dir, allow_partial=args.allow_partial)
    with tempfile.TemporaryDirectory(prefix="bench-view-") as tmp:
        # The viewer first and announced at once: a browser loads the web viewer (43 MB of wasm)
        # while the run is logged into it. The run goes over gRPC, never as a file the viewer
        # loads (dashboards/viewer.py: rerun's server would spin a core while it serves).
        log = Path(tmp) / "rerun.log"
        if args.serve:
            proc = V.start_web(web_port=args.web_port, log_path=log)
            print(f"serving {run_dir} on 127.0.0.1 only; Ctrl-C stops", flush=True)
            V.announce(proc, sys.stdout)
        else:
            proc = V.start_native(log_path=log)
            print(f"{run_dir}: opening in the native viewer", flush=True)
        try:
            if remake:
                dashboards.log_run(run_dir, allow_partial=args.allow_partial, viewer=proc)
                print(f"{rrd}: written from the record", flush=True)
            else:
                send_rrd(rrd, proc, run_parameters(run_dir))
                print(f"{rrd}: sent to the viewer", flush=True)
        except BaseException:
            proc.stop()
            raise
        status = proc.wait()
    return 0 if status in (0, 130, -15) else 1
