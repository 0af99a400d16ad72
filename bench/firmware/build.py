"""Find the C firmware's artefacts: build/firmware/ of a checkout (written by `python -m
firmware.build`), or firmware/dist/ of an installed bench (built at install by setup.py).

A run never builds: set-up does (`make firmware`). Here a run checks, in about a millisecond,
that the build exists and that its stamp (the sources' sizes and mtimes when it was built) still
matches the sources; if not, it says how to rebuild (exit 2) instead of running an old firmware.
"""

from __future__ import annotations

import os
import threading
from pathlib import Path

from bench.errors import UserInputError

_lock = threading.Lock()
_cache: dict[tuple[str, bool], dict[str, Path]] = {}
REBUILD = "`make firmware` (or `.venv/bin/python -m firmware.build{flags}`)"
REINSTALL = "a reinstall of the bench (`pip install --force-reinstall` from where it came)"


class FirmwareBuildError(UserInputError):
    """The firmware build is missing or older than its sources: set-up must (re)build it."""


def default_build_dir(sanitize: bool = False) -> Path:
    """$BRACHIATOR_FIRMWARE_BUILD, else an installed bench's firmware/dist, else the checkout's
    build/firmware (build/firmware-asan with sanitize: an install builds no sanitized copy)."""
    from firmware.build import DEFAULT_BUILD_DIR, INSTALLED_DIR, installed
    env = os.environ.get("BRACHIATOR_FIRMWARE_BUILD")
    if env:
        return Path(env)
    if sanitize:
        return DEFAULT_BUILD_DIR.with_name("firmware-asan")
    return INSTALLED_DIR if installed() else DEFAULT_BUILD_DIR


def firmware_paths(build_dir: str | Path | None = None, sanitize: bool = False) -> dict[str, Path]:
    """{artefact name: path} of a current firmware build; FirmwareBuildError (exit 2) naming the
    rebuild command when it is missing or its sources changed since."""
    from firmware.build import INSTALLED_DIR, LIBRARIES, PROGRAMS, stale_sources

    build_dir = Path(build_dir) if build_dir is not None else default_build_dir(sanitize)
    given = (str(build_dir), sanitize) if build_dir.is_absolute() else None
    if given in _cache:   # (an absolute path found before: no resolve, a few calls a run)
        return _cache[given]
    key = (str(build_dir.resolve()), sanitize)
    with _lock:
        if key in _cache:
            if given:
                _cache[given] = _cache[key]
            return _cache[key]
        flags = (f" --build-dir {build_dir}" if build_dir != default_build_dir(sanitize) else "") \
            + (" --sanitize" if sanitize else "")
        how = (REINSTALL if build_dir.resolve() == INSTALLED_DIR.resolve()
               else REBUILD.format(flags=flags))
        out = {name: build_dir / name for name in PROGRAMS + LIBRARIES}
        missing = [n for n, p in out.items() if not p.is_file()]
        if missing:
            raise FirmwareBuildError(f"the firmware is not built ({build_dir / missing[0]} is "
                                     f"missing): build it with {how}")
        stale = stale_sources(build_dir)
        if stale:
            more = f" and {len(stale) - 1} more" if len(stale) > 1 else ""
            raise FirmwareBuildError(f"the firmware build in {build_dir} is older than its "
                                     f"sources ({stale[0]}{more}): rebuild it with {how}")
        _cache[key] = out
        if given:
            _cache[given] = out
        return out


def shared_library_path(build_dir: str | Path | None = None) -> Path:
    """libbrachiator.so, the core for in-process (`sil`) use."""
    return firmware_paths(build_dir)["libbrachiator.so"]
