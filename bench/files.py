"""Output files: checked before any work, written whole (never half a file), never over an input.

Every command that writes checks its output paths first (`check_output_file`, `check_output_dir`)
and writes through `write_json` / `write_csv` / `write_text`, which write a temporary file beside
the target and rename it, so a crash mid-write leaves the old file or the new one, never a torn one.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np

from bench.errors import UserInputError


class OutputPathError(UserInputError):
    """An output path that cannot be written, or that names one of the command's inputs."""


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def _check_not_input(path: Path, flag: str, inputs: Iterable) -> None:
    for src in inputs:
        if src is None:
            continue
        src = Path(src)
        if _same_file(path, src) or path.resolve() == src.resolve():
            raise OutputPathError(f"{flag} {path}: is an input of this command ({src}); "
                                  f"choose another output path")


def _check_makeable(folder: Path, path: Path, flag: str) -> None:
    """`folder` exists as a writable folder, or can be made in its nearest existing ancestor."""
    existing = folder
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise OutputPathError(f"{flag} {path}: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK):
        raise OutputPathError(f"{flag} {path}: cannot write in {existing}")


def check_output_file(path, *, flag: str = "output", inputs: Iterable = ()) -> Path:
    """`path` can be written as a file: not a folder, its folder exists or can be made, not an input."""
    path = Path(path)
    _check_not_input(path, flag, inputs)
    if path.is_dir():
        raise OutputPathError(f"{flag} {path}: is a folder; give a file name")
    _check_makeable(path.parent, path, flag)
    if path.exists() and not os.access(path, os.W_OK):
        raise OutputPathError(f"{flag} {path}: the file is not writable")
    return path


def check_output_dir(path, *, flag: str = "--out", inputs: Iterable = ()) -> Path:
    """`path` can be used as an output folder: absent or a folder, makeable, holding no input."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputPathError(f"{flag} {path}: is a file; give a folder")
    for src in inputs:
        if src is None:
            continue
        src = Path(src).resolve()
        if path.resolve() == src:
            raise OutputPathError(f"{flag} {path}: is an input of this command")
    _check_makeable(path, path, flag)
    return path


def make_dir(path, *, flag: str = "--out") -> Path:
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputPathError(f"{flag} {path}: cannot create the folder ({exc.strerror})") from None
    return path


def _atomic_write(path: Path, write) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", newline="") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        ordinary_mode(tmp)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def ordinary_mode(path) -> None:
    """mkstemp makes 0600; an output is an ordinary file (0666 less the umask)."""
    os.chmod(path, 0o666 & ~_umask())


def write_text(path, text: str) -> Path:
    return _atomic_write(Path(path), lambda fh: fh.write(text))


def to_json_value(o):
    """Plain JSON values: numpy scalars/arrays unwrapped, paths as text, NaN/inf as null."""
    if isinstance(o, Mapping):
        return {str(k): to_json_value(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [to_json_value(v) for v in o]
    if isinstance(o, np.ndarray):
        return to_json_value(o.tolist())
    if isinstance(o, (bool, np.bool_)):
        return bool(o)
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, (float, np.floating)):
        return float(o) if math.isfinite(o) else None
    if isinstance(o, Path):
        return str(o)
    return o


def dumps_json(data) -> str:
    return json.dumps(to_json_value(data), indent=2, allow_nan=False) + "\n"


def write_json(path, data) -> Path:
    """Strict JSON (NaN/inf as null), written whole."""
    return write_text(path, dumps_json(data))


def write_csv(path, columns: Mapping[str, np.ndarray], *, comment: str | None = None,
              float_format: str = "%.9g", formats: Mapping[str, str] | None = None) -> Path:
    """Columns in the given order; integer columns as integers, floats with `float_format`."""
    names = list(columns)
    cols = [np.asarray(columns[n]) for n in names]
    lengths = {len(c) for c in cols}
    if len(lengths) > 1:
        raise ValueError(f"write_csv: columns differ in length: {sorted(lengths)}")
    formats = dict(formats or {})
    fmts = [formats.get(n) or ("%d" if np.issubdtype(c.dtype, np.integer) or c.dtype == bool
                               else float_format) for n, c in zip(names, cols)]

    def write(fh: io.TextIOBase) -> None:
        if comment:
            for line in comment.splitlines():
                fh.write(f"# {line}\n")
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(names)
        for i in range(len(cols[0]) if cols else 0):
            w.writerow([f % c[i] for f, c in zip(fmts, cols)])

    return _atomic_write(Path(path), write)
