"""Output files: checked before any work, written whole (never half a file), never over an input.

Every command that writes checks its output paths first (`check_output_file`, `check_output_dir`;
`output_arg` refuses an empty path at the flag) and writes through `write_json` / `write_csv` /
`write_text`, which write a temporary file beside the target and rename it, so a crash mid-write
leaves the old file or the new one, never a torn one.

A folder one writer fills (a run folder) is `check_owned_dir`-ed before any work and used through
`owned_dir`: locked while it is written (`FolderLock`), empty, or emptied of an earlier run's
files on request — never of anything else.
"""

from __future__ import annotations

import fcntl
import io
import json
import math
import os
import tempfile
from contextlib import contextmanager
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


def output_arg(flag: str):
    """An argparse `type=` for an output path: "" is refused, since Path("") is the current
    folder and `--out ""` would write into wherever the command was started."""
    import argparse

    def convert(text: str) -> Path:
        if not text.strip():
            raise argparse.ArgumentTypeError("an empty path (it would mean the current folder); "
                                             "give a path")
        return Path(text)
    convert.__name__ = "path"
    return convert


class FolderBusyError(OutputPathError):
    """A folder another writer holds (FolderLock)."""


class FolderLock:
    """An exclusive lock on a folder while one writer fills it: flock on the folder's own
    descriptor, so it leaves no file behind and dies with the process (a SIGKILLed run never
    leaves its folder locked). A second FolderLock on the folder, from any process, is refused."""

    def __init__(self, path, flag: str = "--out"):
        self.path = Path(path)
        try:
            self._fd = os.open(self.path, os.O_RDONLY | os.O_DIRECTORY)
        except OSError as exc:
            raise OutputPathError(f"{flag} {path}: cannot open the folder "
                                  f"({exc.strerror})") from None
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(self._fd)
            raise FolderBusyError(f"{flag} {path}: a run is writing this folder (its lock is "
                                  f"held); wait for that run to end or choose another "
                                  f"folder") from None

    def release(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)    # closing the descriptor drops the lock
            self._fd = -1

    def __enter__(self) -> "FolderLock":
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def _own(entry: os.DirEntry, own_files: Iterable[str]) -> bool:
    """An entry a writer of `own_files` leaves: one of them, or a hidden file named after one
    (`.NAME.*`: a temporary file of an atomic write, the recorder's `.run.mcap.reserve`)."""
    if entry.is_dir(follow_symlinks=False):
        return False
    return any(entry.name == n or entry.name.startswith(f".{n}.") for n in own_files)


def _listing(names: list[str], most: int = 4) -> str:
    more = f" and {len(names) - most} more" if len(names) > most else ""
    return ", ".join(names[:most]) + more


def _replaceable(path: Path, flag: str, own_files, replace: bool) -> list[Path]:
    """What `owned_dir` removes from an existing folder: nothing when it is empty; with
    `replace`, an earlier run's files; anything else is refused, with or without it."""
    with os.scandir(path) as it:
        entries = sorted(it, key=lambda e: e.name)
    if not entries:
        return []
    names = [e.name + ("/" if e.is_dir(follow_symlinks=False) else "") for e in entries]
    foreign = [n for e, n in zip(entries, names) if not _own(e, own_files)]
    if replace and foreign:
        raise OutputPathError(f"{flag} {path}: --replace deletes only a run's files, and this "
                              f"folder holds others ({_listing(foreign)}); choose another folder")
    if not replace:
        if foreign:
            raise OutputPathError(f"{flag} {path}: the folder is not empty ({_listing(names)}); "
                                  f"a run writes into an empty folder (or, with --replace, over "
                                  f"an earlier run)")
        raise OutputPathError(f"{flag} {path}: holds an earlier run ({_listing(names)}); give "
                              f"--replace to replace it, or choose another folder")
    return [Path(e.path) for e in entries]


def check_owned_dir(path, *, flag: str = "--out", inputs: Iterable = (),
                    own_files: Iterable[str] = (), replace: bool = False) -> Path:
    """Before any work: `path` can be filled by one writer — a usable output folder with no
    input inside, not being written (FolderLock), and empty or, with `replace`, holding only
    `own_files` (an earlier run's, which owned_dir then deletes)."""
    path = check_output_dir(path, flag=flag, inputs=inputs)
    inputs = [Path(p) for p in inputs if p is not None]
    for src in inputs:
        if src.resolve().is_relative_to(path.resolve()):
            raise OutputPathError(f"{flag} {path}: holds {src}, an input of this run; a run "
                                  f"would write over its input (or, with --replace, delete "
                                  f"it); choose another folder")
    if path.is_dir():
        FolderLock(path, flag).release()     # a folder being written: say so now
        _replaceable(path, flag, own_files, replace)
    return path


@contextmanager
def owned_dir(path, *, flag: str = "--out", inputs: Iterable = (),
              own_files: Iterable[str] = (), replace: bool = False):
    """The folder `path` for the block: checked (check_owned_dir), made, locked, and with
    `replace` emptied of an earlier run's files (checked again under the lock: no stale file
    of the earlier run survives, and nothing else is ever deleted)."""
    inputs = list(inputs)
    check_owned_dir(path, flag=flag, inputs=inputs, own_files=own_files, replace=replace)
    path = make_dir(path, flag=flag)
    with FolderLock(path, flag):
        for old in _replaceable(path, flag, own_files, replace):
            try:
                old.unlink()
            except OSError as exc:
                raise OutputPathError(f"{flag} {path}: cannot delete {old.name} of the earlier "
                                      f"run ({exc.strerror})") from None
        yield path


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


def write_by_name(path, write, suffix: str = ".tmp") -> Path:
    """Write `path` whole through a library that takes a file name (pyarrow, matplotlib):
    write(tmp) fills a temporary file beside it, which then replaces `path`; on failure the
    temporary file goes and `path` is left as it was."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        ordinary_mode(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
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
    t = type(o)   # the plain types first (an event's info, a verdict): no ABC checks for them
    if t is str or t is int or t is bool or o is None:
        return o
    if t is float:
        return o if math.isfinite(o) else None
    if t is dict:
        return {k if type(k) is str else str(k): to_json_value(v) for k, v in o.items()}
    if t is list or t is tuple:
        return [to_json_value(v) for v in o]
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
              float_format: str | None = "%.9g", formats: Mapping[str, str] | None = None) -> Path:
    """Columns in the given order; integer columns as integers, floats with `float_format`
    (None: Python's shortest round-trip text, repr, which a reader never takes for an integer)."""
    names = list(columns)
    cols = [np.asarray(columns[n]) for n in names]
    lengths = {len(c) for c in cols}
    if len(lengths) > 1:
        raise ValueError(f"write_csv: columns differ in length: {sorted(lengths)}")
    formats = dict(formats or {})
    fmts = [formats.get(n) or ("%d" if np.issubdtype(c.dtype, np.integer) or c.dtype == bool
                               else float_format) for n, c in zip(names, cols)]
    texts = [c.tolist() if f is None else None for f, c in zip(fmts, cols)]

    def write(fh: io.TextIOBase) -> None:
        if comment:
            for line in comment.splitlines():
                fh.write(f"# {line}\n")
        import csv      # CSV writers only: not at every import of this module
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(names)
        for i in range(len(cols[0]) if cols else 0):
            w.writerow([repr(float(x[i])) if f is None else f % c[i]
                        for f, c, x in zip(fmts, cols, texts)])

    return _atomic_write(Path(path), write)


def csv_metadata_path(csv_path) -> Path:
    """Where a CSV's metadata goes: CSV on the Web's `FILE.csv-metadata.json` (W3C), so the CSV
    itself is nothing but a header line and rows, as every reader takes it."""
    csv_path = Path(csv_path)
    return csv_path.with_name(csv_path.name + "-metadata.json")


def write_csv_metadata(csv_path, columns: list[dict], **about) -> Path:
    """The CSVW sidecar of `csv_path`: its columns ({name, datatype, schema:unitText, ...}) and
    what it is (`about`: dc:title, dc:description, dc:source ...)."""
    csv_path = Path(csv_path)
    doc = {"@context": "http://www.w3.org/ns/csvw", "url": csv_path.name, **about,
           "tableSchema": {"columns": [{"titles": c["name"], **c} for c in columns]}}
    return write_text(csv_metadata_path(csv_path), dumps_json(doc))
