"""Reading the bench's input files (TOML, JSON) safely, and saying where a key sits in them.

Every input file goes through `read_toml` / `read_json`: size bounded, UTF-8 checked, deep nesting
and absurd integers refused with a one-line `InputFileError` naming the file (never a traceback).
`key_line` finds the line a dotted key (or a table) was written on, so a semantic error can name
file, line and key.
"""

from __future__ import annotations

import json
import re
import sys
import tomllib
from pathlib import Path

from bench.errors import UserInputError

MAX_INPUT_BYTES = 16 * 1024 * 1024
MAX_DEPTH = 64
MAX_INT_DIGITS = 30


class InputFileError(UserInputError):
    """An input file that cannot be read or parsed; the message names the file (and line)."""


def read_text(path, what: str = "file", *, max_bytes: int = MAX_INPUT_BYTES) -> str:
    path = Path(path)
    try:
        size = path.stat().st_size
        if path.is_dir():
            raise InputFileError(f"{path}: is a folder, not a {what}")
        if size > max_bytes:
            raise InputFileError(f"{path}: {size} bytes is too large for a {what} "
                                 f"(at most {max_bytes})")
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputFileError(f"{path}: no such {what}") from None
    except OSError as exc:
        raise InputFileError(f"{path}: cannot read the {what}: {exc.strerror}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise InputFileError(f"{path}:{line}: not UTF-8 text") from None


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


def read_toml(path, what: str = "TOML file") -> dict:
    path = Path(path)
    text = read_text(path, what)
    _check_shape(path, text)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputFileError(f"{path}: not valid TOML: {exc}") from None
    except (ValueError, RecursionError) as exc:
        raise InputFileError(f"{path}: not valid TOML: {exc}") from None


def read_json(path, what: str = "JSON file"):
    path = Path(path)
    text = read_text(path, what)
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
