"""`bench record info | recover | import-robot`: look into, repair and make run archives (MCAP)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from bench.console import add_verbosity


def register(sub) -> None:
    from bench.files import output_arg
    p = sub.add_parser("record", help="run archives (MCAP): info, recover, import-robot",
                       description="Look into, repair and make run archives (MCAP files, "
                                   "docs/recording.md).")
    rs = p.add_subparsers(dest="record_command", metavar="ACTION")
    rs.required = True

    q = rs.add_parser("info", help="what an archive holds",
                      description="Channels, row counts, time span, frames, events and metadata of "
                                  "an archive; says whether it is whole or cut short.")
    q.add_argument("file", type=Path, metavar="FILE")
    q.add_argument("--json", action="store_true", help="print JSON instead of text")
    add_verbosity(q)
    q.set_defaults(func=cmd_info)

    q = rs.add_parser("recover", help="make a cut-short archive whole",
                      description="Copy every whole record of an archive cut short (SIGKILL, "
                                  "full disk) into a new, indexed archive. Never writes its input.")
    q.add_argument("file", type=Path, metavar="IN.mcap")
    q.add_argument("--out", type=output_arg("--out"), required=True, metavar="OUT.mcap")
    add_verbosity(q)
    q.set_defaults(func=cmd_recover)

    q = rs.add_parser("import-robot", help="the real robot's logs as an archive",
                      description="The on-board logger's CSV (columns mapped by a TOML mapping "
                                  "file, docs/recording.md) and optionally the motor controller's "
                                  "current export, written as an archive sysid and the dashboard "
                                  "read like a simulated run.")
    q.add_argument("log", type=Path, metavar="LOG.csv")
    q.add_argument("--mapping", type=Path, required=True, metavar="MAP.toml")
    q.add_argument("--current", type=Path, metavar="ESCON.csv",
                   help="the controller's current export (one sample per 15.7 ms)")
    q.add_argument("--out", type=output_arg("--out"), required=True, metavar="OUT.mcap")
    add_verbosity(q)
    q.set_defaults(func=cmd_import_robot)


def summary(path: Path) -> dict:
    from bench.record.reader import open_archive
    a = open_archive(path)
    groups = {}
    for g in a.groups():
        t, _ = a._rows(g)
        groups[g] = {"rows": int(len(t)), "signals": len(a.group_names(g)),
                     "t_first": float(t[0]) if len(t) else None,
                     "t_last": float(t[-1]) if len(t) else None}
    return {"file": str(path), "complete": a.complete, "indexed": a.indexed, "damage": a.damage,
            "partial": a.partial, "chunks": a.chunks,
            "messages": a.message_count, "groups": groups, "frames": len(a.wire()),
            "events": len(a.events()), "metadata": a.metadata, "result": a.result}


def cmd_info(args) -> int:
    s = summary(args.file)
    if args.json:
        from bench.files import dumps_json
        print(dumps_json(s), end="")
        return 0
    if s["complete"]:
        state = "whole" + ("" if s["indexed"] else " (no index: `bench record recover` adds one)")
        if s["partial"]:
            state += f", but PARTIAL: {s['partial']}"
    else:
        state = (f"CUT SHORT ({s['damage'] or 'no footer'}); `bench record recover` makes it "
                 f"whole")
    print(f"{s['file']}: {state}")
    print(f"  {s['messages']} messages in {s['chunks']} chunks; {s['frames']} wire frames, "
          f"{s['events']} events")
    for g, d in s["groups"].items():
        span = (f"t {d['t_first']:.3f} .. {d['t_last']:.3f} s" if d["rows"] else "no rows")
        print(f"  {g:<12} {d['rows']:>8} rows  {d['signals']:>3} signals  {span}")
    if s["metadata"]:
        print("  metadata: " + ", ".join(f"{k}={v}" for k, v in s["metadata"].items()))
    if s["result"]:
        print("  result: " + json.dumps({k: s["result"][k] for k in ("reason", "lost", "bench_s")
                                         if k in s["result"]}))
    return 0


def cmd_recover(args) -> int:
    from bench.record.recover import recover
    r = recover(args.file, args.out)
    state = "was whole (copied)" if r["complete"] else f"was cut short: {r['damage'] or 'no footer'}"
    print(f"{args.file}: {state}")
    print(f"{args.out}: {r['messages']} messages from {r['chunks']} chunks, indexed")
    return 0


def cmd_import_robot(args) -> int:
    from bench.record.robot_import import import_robot
    r = import_robot(args.log, args.mapping, args.out, current=args.current)
    print(f"{args.out}: {r['rows']} logger rows ({', '.join(r['groups'])}), "
          f"{r['current_samples']} current samples, {r['duration_s']:.2f} s")
    return 0


if __name__ == "__main__":   # pragma: no cover - for trying it out before bench.cli lists it
    import sys

    from bench.errors import BenchError
    ap = argparse.ArgumentParser(prog="bench")
    register(ap.add_subparsers(dest="command"))
    a = ap.parse_args(sys.argv[1:])
    try:
        sys.exit(a.func(a))
    except BenchError as exc:
        print(f"bench: error: {exc}", file=sys.stderr)
        sys.exit(exc.exit_code)
