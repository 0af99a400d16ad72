"""`bench c-sources --out DIR`: the C a firmware repository builds against, from this bench.

Copies the protocol's codec (protocols/c: framing and the generated messages) into DIR/protocol/
and the reference firmware's core (firmware/brachiator: estimator, control, state machine, its
generated tables) into DIR/reference/, from the checkout or the installed package alike, and
prints the two folders. A firmware repository calls it from its build (examples/firmware-repo),
so its protocol always matches the bench it is tested with (docs/install.md).
"""

from __future__ import annotations

import shutil
from pathlib import Path

from bench.console import add_verbosity
from bench.errors import UserInputError

PROTOCOL = ("brp_framing.c", "brp_framing.h", "brp_messages.c", "brp_messages.h")
# firmware/brachiator's own test, benchmark and shared-library glue are the bench's, not the core
NOT_CORE = ("test_bra_core.c", "bench_bra_core.c", "bra_shared.c")


def source_dirs() -> tuple[Path, Path]:
    """protocols/c and firmware/brachiator, wherever the bench's packages are."""
    import firmware
    import protocols
    return Path(protocols.__file__).parent / "c", Path(firmware.__file__).parent / "brachiator"


def core_files(core: Path) -> list[Path]:
    """The reference core's C sources and headers, relative to firmware/brachiator."""
    return sorted(p.relative_to(core) for sub in (core, core / "gen") for p in sub.iterdir()
                  if p.suffix in (".c", ".h") and p.name not in NOT_CORE)


def copy_sources(out: Path) -> tuple[Path, Path]:
    """Copy both sets into out/protocol and out/reference (replacing older copies)."""
    if out.exists() and not out.is_dir():
        raise UserInputError(f"--out {out}: not a folder")
    protocol, core = source_dirs()
    targets = (out / "protocol", out / "reference")
    for name in PROTOCOL:
        _copy(protocol / name, targets[0] / name)
    for rel in core_files(core):
        _copy(core / rel, targets[1] / rel)
    return targets


def _copy(src: Path, dst: Path) -> None:
    if not src.is_file():   # a bench installed without its package data
        raise UserInputError(f"{src}: missing from this bench (reinstall it)")
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, dst)


def register(sub) -> None:
    p = sub.add_parser("c-sources", help="copy the protocol's and the reference core's C sources",
                       description="Copy the C sources a firmware repository builds against: the "
                                   "protocol's codec into DIR/protocol/ (brp_framing, "
                                   "brp_messages) and the reference firmware's core into "
                                   "DIR/reference/ (bra_*.c/.h, gen/: estimator, control, state "
                                   "machine), and print the two folders (docs/install.md).")
    p.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="the folder to copy into (made if missing; older copies are replaced)")
    add_verbosity(p)
    p.set_defaults(func=cmd_c_sources)


def cmd_c_sources(args) -> int:
    for folder in copy_sources(args.out):
        print(folder)
    return 0
