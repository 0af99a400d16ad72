"""Reading the bench's input files (TOML, JSON, CSV) safely, and saying where a key sits in them.

Every input file goes through `read_bytes` (and `read_text` / `read_toml` / `read_json` on top of
it): opened without blocking, required to be a regular file (a FIFO, a device such as /dev/zero, a
socket or a folder is refused), size bounded before a byte is read and read at most to the bound,
UTF-8 checked, deep nesting and absurd integers refused, each with a one-line `InputFileError`
naming the file (never a traceback, never a hang). `key_line` finds the line a dotted key (or a
table) was written on, so a semantic error can name file, line and key.
"""

from __future__ import annotations

import errno
import json
import os
import re
import stat
import sys
import tomllib
from pathlib import Path

from bench.errors import UserInputError

MAX_INPUT_BYTES = 16 * 1024 * 1024
MAX_DEPTH = 64
MAX_INT_DIGITS = 30
# O_NONBLOCK: opening a FIFO without a writer (or a modem line) must not wait; O_NOCTTY: a
# terminal named as an input must not become ours. Both only matter until fstat refuses it.
_OPEN_FLAGS = os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | os.O_CLOEXEC
_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


class InputFileError(UserInputError):
    """An input file that cannot be read or parsed; the message names the file (and line)."""


def _not_regular(path: Path, mode: int, what: str) -> InputFileError:
    kind = next((name for test, name in _KINDS if test(mode)), "a special file")
    return InputFileError(f"{path}: is {kind}, not a {what} (only regular files are read)")


def _open_regular(path: Path, what: str, max_bytes: int | None) -> int:
    """A descriptor of `path`, checked on the opened file itself (no race with a rename)."""
    try:
        fd = os.open(path, _OPEN_FLAGS)
    except FileNotFoundError:
        raise InputFileError(f"{path}: no such {what}") from None
    except OSError as exc:
        if exc.errno == errno.ENXIO:  # a socket (or a FIFO on some systems): nothing to read
            raise InputFileError(f"{path}: is a socket or an absent device, not a {what} "
                                 "(only regular files are read)") from None
        raise InputFileError(f"{path}: cannot read the {what}: {exc.strerror}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise _not_regular(path, st.st_mode, what)
        if max_bytes is not None and st.st_size > max_bytes:
            raise _too_large(path, st.st_size, what, max_bytes)
    except BaseException:
        os.close(fd)
        raise
    return fd


def _too_large(path: Path, size: int, what: str, max_bytes: int) -> InputFileError:
    return InputFileError(f"{path}: {size} bytes is too large for a {what} (at most {max_bytes})")


def check_regular(path, what: str = "file", *, max_bytes: int | None = None) -> None:
    """Refuse what `read_bytes` refuses, for a reader that opens the file itself (a binary log)."""
    os.close(_open_regular(Path(path), what, max_bytes))


def read_bytes(path, what: str = "file", *, max_bytes: int = MAX_INPUT_BYTES) -> bytes:
    """The bytes of a regular file of at most `max_bytes`; never more than that is read."""
    path = Path(path)
    fd = _open_regular(path, what, max_bytes)
    try:
        with os.fdopen(fd, "rb", closefd=True) as fh:
            data = fh.read(max_bytes + 1)  # a file that grew since fstat is still bounded
    except OSError as exc:
        raise InputFileError(f"{path}: cannot read the {what}: {exc.strerror}") from None
    if len(data) > max_bytes:
        raise _too_large(path, len(data), what, max_bytes)
    return data


def decode_utf8(path, data: bytes, what: str = "file") -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise InputFileError(f"{path}:{line}: not UTF-8 text") from None


def read_text(path, what: str = "file", *, max_bytes: int = MAX_INPUT_BYTES) -> str:
    return decode_utf8(path, read_bytes(path, what, max_bytes=max_bytes), what)


def _depth_ok(text: str) -> int | None:
    """Line of the first bracket nested deeper than MAX_DEPTH (strings ignored roughly), or None."""
    depth = 0
    line = 1
    in_str: str | None = None
    for ch in text:
        if ch == "\n":
            line += 1
        if in_str:
            if ch == in_str:
                in_str = None
            continue
        if ch in "\"'":
            in_str = ch
        elif ch in "[{":
            depth += 1
            if depth > MAX_DEPTH:
                return line
        elif ch in "]}":
            depth = max(0, depth - 1)
    return None


_LONG_INT = re.compile(r"(?<![\w.])[+-]?\d{%d,}" % (MAX_INT_DIGITS + 1))


def _check_shape(path: Path, text: str) -> None:
    deep = _depth_ok(text)
    if deep is not None:
        raise InputFileError(f"{path}:{deep}: nested more than {MAX_DEPTH} levels deep")
    m = _LONG_INT.search(text)
    if m:
        line = text.count("\n", 0, m.start()) + 1
        raise InputFileError(f"{path}:{line}: a number with {len(m.group().lstrip('+-'))} digits "
                             f"is not a value the bench takes")


def parse_toml(path, text: str) -> dict:
    """TOML text already read from `path` (read_text): shape checked, parse errors naming it."""
    path = Path(path)
    _check_shape(path, text)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputFileError(f"{path}: not valid TOML: {exc}") from None
    except (ValueError, RecursionError) as exc:
        raise InputFileError(f"{path}: not valid TOML: {exc}") from None


def read_toml(path, what: str = "TOML file") -> dict:
    return parse_toml(path, read_text(path, what))


def parse_json(path, text: str):
    """JSON text already read from `path` (read_text): shape checked, parse errors naming it."""
    path = Path(path)
    _check_shape(path, text)
    limit = sys.getrecursionlimit()
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputFileError(f"{path}:{exc.lineno}: not valid JSON: {exc.msg}") from None
    except (ValueError, RecursionError) as exc:
        raise InputFileError(f"{path}: not valid JSON: {exc}") from None
    finally:
        sys.setrecursionlimit(limit)


def read_json(path, what: str = "JSON file"):
    return parse_json(path, read_text(path, what))


def key_line(text: str, dotted: str) -> int | None:
    """The 1-based line where `a.b.c` (table `[a]`/`[[a]]` then key, or the table itself) is set.

    Good enough for error messages in the files the bench writes and reads (no inline-table
    gymnastics); None when it cannot tell.
    """
    parts = dotted.split(".")
    lines = text.splitlines()
    header = re.compile(r"^\s*\[\[?\s*([^\]]+?)\s*\]\]?\s*(#.*)?$")
    current: list[str] = []
    for i, raw in enumerate(lines, start=1):
        m = header.match(raw)
        if m:
            current = [p.strip().strip('"') for p in m.group(1).split(".")]
            if current == parts:
                return i
            continue
        key, sep, _ = raw.partition("=")
        if not sep:
            continue
        full = current + [p.strip().strip('"') for p in key.strip().split(".")]
        if full == parts:
            return i
    return None
