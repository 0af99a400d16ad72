"""Apply each known bug in mutation/mutants/ to a copy of the work tree and expect its tests to fail.

    python -m mutation.run            # every mutant
    python -m mutation.run --only NAME [--only NAME ...] [--keep] [--list]

A mutant is *killed* when at least one of its listed tests fails on the mutated copy, and
*survives* when they all pass. Before any mutant, the union of the listed tests is run once on an
unmutated copy: a listed test that does not exist or already fails makes the check fail (a mutant
"killed" by a broken test proves nothing). Exit 0 only when every mutant is killed.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MUTANTS = Path(__file__).resolve().parent / "mutants"
REBUILD = {
    "fmu": [sys.executable, "-m", "plant_fmu.build"],
    "firmware": [sys.executable, "-m", "firmware.build"],
}
COPIED_ARTIFACTS = ("plant_fmu/dist",)  # ignored by git but needed; rebuilt when a mutant says so
TEST_TIMEOUT = 900


@dataclass
class Mutant:
    name: str
    description: str
    file: str
    find: str
    replace: str
    tests: list[str]
    rebuild: list[str] = field(default_factory=list)


def load_mutants(only: list[str] | None = None) -> list[Mutant]:
    out = []
    for path in sorted(MUTANTS.glob("*.toml")):
        if only and path.stem not in only:
            continue
        with path.open("rb") as fh:
            d = tomllib.load(fh)
        missing = [k for k in ("description", "file", "find", "replace", "tests") if k not in d]
        if missing:
            raise SystemExit(f"{path}: missing key(s) {', '.join(missing)}")
        rebuild = d.get("rebuild", [])
        rebuild = [rebuild] if isinstance(rebuild, str) else list(rebuild)
        bad = [r for r in rebuild if r not in REBUILD]
        if bad:
            raise SystemExit(f"{path}: rebuild {bad}: known are {', '.join(REBUILD)}")
        if d["file"].startswith("plant_fmu/") and d["file"].endswith((".c", ".h")) \
                and "fmu" not in rebuild:
            rebuild.append("fmu")
        out.append(Mutant(path.stem, d["description"], d["file"], d["find"], d["replace"],
                          list(d["tests"]), rebuild))
    if only:
        unknown = set(only) - {m.name for m in out}
        if unknown:
            raise SystemExit(f"no such mutant(s): {', '.join(sorted(unknown))}")
    return out


def copy_tree(dest: Path) -> None:
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT,
                           check=True, capture_output=True).stdout.split(b"\0")
    for rel in files:
        if not rel:
            continue
        src = ROOT / os.fsdecode(rel)
        if not src.is_file():
            continue
        dst = dest / os.fsdecode(rel)
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, dst)
    for art in COPIED_ARTIFACTS:
        if (ROOT / art).exists():
            shutil.copytree(ROOT / art, dest / art, dirs_exist_ok=True)


def apply(m: Mutant, tree: Path) -> None:
    path = tree / m.file
    text = path.read_text()
    n = text.count(m.find)
    if n != 1:
        raise ValueError(f"{m.name}: `find` occurs {n} times in {m.file} (must be exactly once)")
    path.write_text(text.replace(m.find, m.replace))


def _env(tree: Path) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(tree) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.pop("BENCH_PLANT_FMU_DIR", None)  # the copy uses its own built FMUs
    return env


def run_tests(tree: Path, tests: list[str], log: Path) -> int:
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests]
    with log.open("w") as fh:
        try:
            return subprocess.run(cmd, cwd=tree, env=_env(tree), stdout=fh, stderr=subprocess.STDOUT,
                                  timeout=TEST_TIMEOUT).returncode
        except subprocess.TimeoutExpired:
            fh.write(f"\n[mutation] timed out after {TEST_TIMEOUT} s\n")
            return -1


def rebuild(m: Mutant, tree: Path, log: Path) -> bool:
    with log.open("a") as fh:
        for r in m.rebuild:
            rc = subprocess.run(REBUILD[r], cwd=tree, env=_env(tree), stdout=fh,
                                stderr=subprocess.STDOUT).returncode
            if rc != 0:
                return False
    return True


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mutation.run", description=__doc__.split("\n")[0])
    ap.add_argument("--only", action="append", metavar="NAME", help="run only this mutant (repeatable)")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--keep", action="store_true", help="keep the scratch copies and logs")
    ap.add_argument("--no-baseline", action="store_true",
                    help="skip the check that the listed tests pass on the unmutated tree")
    args = ap.parse_args(argv)
    mutants = load_mutants(args.only)
    if args.list:
        for m in mutants:
            print(f"{m.name:32s} {m.file}: {m.description}")
        return 0
    if not mutants:
        print("mutation: no mutants found", file=sys.stderr)
        return 1
    scratch = Path(tempfile.mkdtemp(prefix="bench-mutation-"))
    failures = 0
    try:
        if not args.no_baseline:
            base = scratch / "baseline"
            copy_tree(base)
            tests = sorted({t for m in mutants for t in m.tests})
            t0 = time.monotonic()
            print(f"[mutation] baseline: {len(tests)} test id(s) on the unmutated tree ...", flush=True)
            rc = run_tests(base, tests, scratch / "baseline.log")
            if rc != 0:
                print(f"[mutation] baseline FAILED (pytest exit {rc}): the listed tests must exist and "
                      f"pass on the unmutated tree; log: {scratch / 'baseline.log'}")
                args.keep = True
                return 1
            print(f"[mutation] baseline passed in {time.monotonic() - t0:.0f} s", flush=True)
            shutil.rmtree(base, ignore_errors=True)
        for i, m in enumerate(mutants, 1):
            tree = scratch / m.name
            log = scratch / f"{m.name}.log"
            t0 = time.monotonic()
            copy_tree(tree)
            try:
                apply(m, tree)
            except ValueError as exc:
                print(f"[mutation] {i}/{len(mutants)} {m.name}: DOES NOT APPLY: {exc}")
                failures += 1
                continue
            if not rebuild(m, tree, log):
                verdict = "killed (build fails)"
            else:
                rc = run_tests(tree, m.tests, log)
                verdict = "killed" if rc not in (0, 5) else "SURVIVED"
                if rc == 5:
                    verdict = "SURVIVED (no test ran)"
            if verdict.startswith("SURVIVED"):
                failures += 1
                args.keep = True
            print(f"[mutation] {i}/{len(mutants)} {m.name}: {verdict} "
                  f"({time.monotonic() - t0:.0f} s) - {m.description}", flush=True)
            if not args.keep:
                shutil.rmtree(tree, ignore_errors=True)
        print(f"[mutation] {len(mutants) - failures} of {len(mutants)} mutants killed")
        return 1 if failures else 0
    finally:
        if args.keep:
            print(f"[mutation] scratch copies and logs kept in {scratch}")
        else:
            shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
