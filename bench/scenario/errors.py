"""Scenario errors, and where a key came from: `FILE:LINE: section.key: reason` or `--set KEY: ...`."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from bench.errors import UserInputError
from bench.textfiles import key_line


class ScenarioError(UserInputError):
    """A scenario mistake; the message names the file, line, key and reason (or the --set flag)."""


KeyPath = tuple  # ("plant", "t_close") or ("faults", 2, "duration"): ints index array items


def dotted(path: KeyPath) -> str:
    """("faults", 2, "start") -> "faults[2].start"; ("plant", "t_close") -> "plant.t_close"."""
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def closest(name: str, candidates) -> str | None:
    """The candidate closest to a misspelt name (difflib, as Python's own errors), or None."""
    import difflib   # only for a suggestion in an error: not at every import
    close = difflib.get_close_matches(str(name), [str(c) for c in candidates], n=1, cutoff=0.6)
    return close[0] if close else None


def suggest(name: str, candidates) -> str:
    """"; did you mean X?" for the closest candidate, or ""."""
    close = closest(name, candidates)
    return f"; did you mean {close}?" if close else ""


@dataclass(frozen=True)
class SourceFile:
    """A file the scenario was read from: its path and text, for line numbers."""

    path: Path
    text: str

    def line(self, path: KeyPath, item: int | None = None) -> int | None:
        """The line of `path`; `item` is the position of its array table within this file."""
        names = [p for p in path if not isinstance(p, int)]
        if item is not None:
            return _array_item_line(self.text, names[0], item, names[1:])
        for n in range(len(names), 0, -1):  # the key, else its closest enclosing table
            line = key_line(self.text, ".".join(names[:n]))
            if line is None:
                line = _first_header_within(self.text, names[:n])
            if line is not None:
                return line
        return None


# Patterns of the error paths are compiled on first use (re caches them), not at every import.
_TABLE = r"^\s*\[\[?\s*([^\]]+?)\s*\]\]?\s*(#.*)?$"


def _first_header_within(text: str, names: list[str]) -> int | None:
    """Line of the first table header inside `names` (`[senors.pot]` for `senors`)."""
    for i, raw in enumerate(text.splitlines(), start=1):
        m = re.match(_TABLE, raw)
        if m and [p.strip().strip('"') for p in m.group(1).split(".")][:len(names)] == names:
            return i
    return None


_HEADER = r"^\s*\[\[\s*([^\]]+?)\s*\]\]\s*(#.*)?$"
_ANY_HEADER = r"^\s*\["


def _array_item_line(text: str, table: str, index: int, keys: list[str]) -> int | None:
    """Line of key `keys` inside the index-th `[[table]]` (else the header's line)."""
    count = -1
    header_line = None
    for i, raw in enumerate(text.splitlines(), start=1):
        m = re.match(_HEADER, raw)
        ours = bool(m) and m.group(1).strip('"') == table
        if header_line is None:
            count += ours
            if ours and count == index:
                header_line = i
            continue
        if re.match(_ANY_HEADER, raw):  # the item's table has ended
            break
        key, sep, _ = raw.partition("=")
        if keys and sep and key.strip().strip('"') == keys[0]:
            return i
    return header_line


@dataclass
class Locator:
    """Turns a key path into the message prefix: the file and line, or the --set flag."""

    source: SourceFile | None = None
    overrides: dict = field(default_factory=dict)  # dotted name -> the --set text's key
    items: dict = field(default_factory=dict)  # (section, index) -> (SourceFile, index in file)

    def where(self, path: KeyPath) -> str:
        name = dotted(path)
        for n in range(len(path), 0, -1):
            key = _plain(path[:n])
            if key in self.overrides:
                return f"--set {self.overrides[key]}"
        inner = [k for k in self.overrides if k.startswith(_plain(path) + ".")]
        if inner:  # a table whose entry an override set (transport.bus_options.x)
            return f"--set {self.overrides[inner[0]]}"
        source, item = self.source, None
        if len(path) > 1 and isinstance(path[1], int):  # an array item: which file, which table
            source, item = self.items.get((path[0], path[1]), (self.source, path[1]))
        if source is None:
            return name
        line = source.line(path, item)
        return f"{source.path}:{line}: {name}" if line else f"{source.path}: {name}"

    def error(self, path: KeyPath, reason: str) -> ScenarioError:
        return ScenarioError(f"{self.where(path)}: {reason}")


def _plain(path: KeyPath) -> str:
    return ".".join(str(p) for p in path)
