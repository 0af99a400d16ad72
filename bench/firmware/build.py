"""Find (building if needed) the C firmware's artefacts: firmware.build into build/firmware/."""

from __future__ import annotations

import os
import threading
from pathlib import Path

from bench.errors import RunFailure

_lock = threading.Lock()
_cache: dict[tuple[str, bool], dict[str, Path]] = {}


def firmware_paths(build_dir: str | Path | None = None, sanitize: bool = False) -> dict[str, Path]:
    """{artefact name: path} after an incremental `python -m firmware.build` (cheap when current).

    ``build_dir`` defaults to $BRACHIATOR_FIRMWARE_BUILD or build/firmware(-asan). Raises
    RunFailure when the build fails (gcc/cmake missing, a compile error)."""
    from firmware.build import DEFAULT_BUILD_DIR, BuildError, build

    if build_dir is None:
        env = os.environ.get("BRACHIATOR_FIRMWARE_BUILD")
        build_dir = Path(env) if env else (
            DEFAULT_BUILD_DIR.with_name("firmware-asan") if sanitize else DEFAULT_BUILD_DIR)
    key = (str(Path(build_dir).resolve()), sanitize)
    with _lock:
        if key not in _cache:
            try:
                _cache[key] = build(build_dir, sanitize=sanitize)
            except BuildError as exc:
                raise RunFailure(str(exc)) from None
        return _cache[key]


def shared_library_path(build_dir: str | Path | None = None) -> Path:
    """libbrachiator.so, the core for in-process (`sil`) use."""
    return firmware_paths(build_dir)["libbrachiator.so"]
