"""A small TOML writer for resolved scenarios: tables, arrays of tables, scalars, nested lists.

tomllib reads TOML but does not write it; the values a scenario holds are few, so this stays small.
Reading the output back with tomllib gives the same data (tested through Scenario round trips).
"""

from __future__ import annotations

import json
import math
import re

_BARE = re.compile(r"[A-Za-z0-9_-]+")


def key(name: str) -> str:
    return name if _BARE.fullmatch(name) else json.dumps(name, ensure_ascii=False)


def value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            raise ValueError("TOML output: nan is not a scenario value")
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)  # a JSON string is a TOML basic string
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(value(x) for x in v) + "]"
    raise TypeError(f"TOML output: cannot write {type(v).__name__} {v!r}")


def _table(lines: list[str], header: tuple[str, ...], table: dict, array: bool = False) -> None:
    scalars = {k: v for k, v in table.items() if not isinstance(v, dict)}
    subtables = {k: v for k, v in table.items() if isinstance(v, dict)}
    name = ".".join(key(h) for h in header)
    if scalars or array or not subtables:
        lines.append(f"[[{name}]]" if array else f"[{name}]")
        lines.extend(f"{key(k)} = {value(v)}" for k, v in scalars.items())
        lines.append("")
    for k, sub in subtables.items():
        if array:  # an inline table keeps it inside this array item
            lines.insert(len(lines) - 1, f"{key(k)} = {_inline(sub)}")
        else:
            _table(lines, (*header, k), sub)


def _inline(table: dict) -> str:
    parts = [f"{key(k)} = {_inline(v) if isinstance(v, dict) else value(v)}"
             for k, v in table.items()]
    return "{" + ", ".join(parts) + "}"


def dumps(doc: dict, comments: list[str] = ()) -> str:
    """`doc`: section name -> dict (a table) or list of dicts (an array of tables)."""
    lines = ["# " + " ".join(c.splitlines()) for c in comments]
    if lines:
        lines.append("")
    for name, content in doc.items():
        if isinstance(content, list):
            for item in content:
                _table(lines, (name,), item, array=True)
        else:
            _table(lines, (name,), content)
    return "\n".join(lines).rstrip("\n") + "\n"
