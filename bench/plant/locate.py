"""Where the plant FMUs are: an explicit path, else $BENCH_PLANT_FMU_DIR, else plant_fmu/dist/:
in a checkout what `python -m plant_fmu.build` writes, in an installed bench the FMUs setup.py's
build hook built at install and shipped there as package data (same path beside the packages)."""

from __future__ import annotations

import os
from pathlib import Path

from bench.plant.errors import FmuNotFoundError

FMU_DIR_ENV = "BENCH_PLANT_FMU_DIR"
FMU_NAMES = {3: "brachiator_plant.fmu", 2: "brachiator_plant_fmi2.fmu"}
REPO_ROOT = Path(__file__).resolve().parents[2]
FMU_DIST = REPO_ROOT / "plant_fmu" / "dist"
BUILD_HINT = "build it with `.venv/bin/python -m plant_fmu.build` (or `make fmu`)"
REINSTALL_HINT = "reinstall the bench (`pip install --force-reinstall` from where it came)"


def checkout() -> bool:
    """True in the bench's checkout (the FMU's C sources are there); False in an installed bench,
    which ships the built FMUs but not their sources."""
    return (REPO_ROOT / "plant_fmu" / "c").is_dir()


def fmu_dir() -> tuple[Path, str]:
    """The folder the FMUs are looked up in, and why that one (for messages)."""
    env = os.environ.get(FMU_DIR_ENV)
    if env:
        return Path(env), f"${FMU_DIR_ENV}"
    return FMU_DIST, ("the repository's build output" if checkout() else "the installed bench")


def default_fmu_path(fmi: int = 3, path: str | Path | None = None) -> Path:
    """The plant FMU for FMI version 3 or 2: ``path`` if given (a .fmu file or an extracted
    folder), else the standard file name in `fmu_dir()`. Raises FmuNotFoundError if missing."""
    if fmi not in FMU_NAMES:
        raise ValueError(f"fmi must be 2 or 3, not {fmi!r}")
    if path is not None:
        path = Path(path)
        if not path.exists():
            raise FmuNotFoundError(f"plant FMU {path} not found")
        return path
    folder, why = fmu_dir()
    found = folder / FMU_NAMES[fmi]
    if not found.is_file():
        hint = (BUILD_HINT + f" with --dist {folder}, or unset {FMU_DIR_ENV}"
                if why.startswith("$") else BUILD_HINT if checkout() else REINSTALL_HINT)
        raise FmuNotFoundError(f"plant FMU {found} not found (looked in {why}): {hint}")
    return found
