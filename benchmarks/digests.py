"""The record digest of every built-in scenario at sil (and seed 0), as JSON on stdout.

    python benchmarks/digests.py [--out FILE] [--compare FILE]

A speed change must not change what a run records: print the digests before the change, again
after, and compare (`--compare` exits 1 naming the scenarios whose digest moved). Not a test with
golden values: the digest depends on the C library's libm and the compiler, which CI may differ in.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from bench.run import run_scenario
from bench.scenario.builtin import builtin_scenarios, load_scenario


def digests(rung: str = "sil") -> dict[str, str]:
    got = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in builtin_scenarios():
            v = run_scenario(load_scenario(name), rung, Path(tmp) / name)
            got[name] = v.extra["record_sha256"]
            print(f"{name}: {got[name][:16]}  ({'pass' if v.passed else 'FAIL'})", file=sys.stderr)
    return got


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rung", default="sil")
    ap.add_argument("--out", type=Path, help="write the digests here as well")
    ap.add_argument("--compare", type=Path, help="digests printed earlier: exit 1 on any change")
    a = ap.parse_args(argv)
    got = digests(a.rung)
    text = json.dumps(got, indent=1, sort_keys=True)
    print(text)
    if a.out:
        a.out.write_text(text + "\n")
    if a.compare:
        old = json.loads(a.compare.read_text())
        moved = sorted(n for n in old.keys() | got.keys() if old.get(n) != got.get(n))
        if moved:
            print(f"digest changed: {', '.join(moved)}", file=sys.stderr)
            return 1
        print("every digest unchanged", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
