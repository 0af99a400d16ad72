"""Text to values, strictly: one parser for numbers and one for NAME=VALUE assignments.

Python's own `int`/`float` accept `1_0`, full-width digits and 5000-digit integers; a bench input
must not. Every flag, CSV field and override that holds a number goes through `parse_number`.
"""

from __future__ import annotations

import math
import re
from typing import Any

from bench.errors import UserInputError

_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII)
_INTEGER = re.compile(r"[+-]?\d+", re.ASCII)
MAX_NUMBER_CHARS = 64
_WORDS = {"inf": math.inf, "+inf": math.inf, "-inf": -math.inf, "nan": math.nan}


class ValueTextError(UserInputError):
    """Text that is not the value it should be; the message names where it came from."""


def parse_number(text: str, where: str = "value", *, allow_nonfinite: bool = False) -> float:
    """A finite decimal number in plain ASCII (`1.5`, `-2e-3`); `inf`/`nan` only when allowed."""
    s = text.strip()
    if len(s) > MAX_NUMBER_CHARS:
        raise ValueTextError(f"{where}: {len(s)} characters is not a number (at most "
                             f"{MAX_NUMBER_CHARS})")
    low = s.lower()
    if low in _WORDS:
        if allow_nonfinite:
            return _WORDS[low]
        raise ValueTextError(f"{where}: must be a finite number, got {s!r}")
    if not _NUMBER.fullmatch(s):
        raise ValueTextError(f"{where}: not a number: {s!r}")
    value = float(s)
    if not math.isfinite(value) and not allow_nonfinite:
        raise ValueTextError(f"{where}: {s!r} overflows a double")
    return value


def parse_int(text: str, where: str = "value") -> int:
    s = text.strip()
    if len(s) > 20 or not _INTEGER.fullmatch(s):
        raise ValueTextError(f"{where}: not a whole number: {s[:40]!r}")
    return int(s)


def parse_literal(text: str, where: str = "value") -> Any:
    """`true`/`false`, a number (int when integral text), else the text itself."""
    s = text.strip()
    low = s.lower()
    if low in ("true", "false"):
        return low == "true"
    if _INTEGER.fullmatch(s) and len(s) <= 20:
        return int(s)
    if _NUMBER.fullmatch(s) or low in _WORDS:
        return parse_number(s, where, allow_nonfinite=True)
    return s


def parse_assignment(item: str, flag: str = "--set", *, example: str = "NAME=VALUE") -> tuple[str, str]:
    """`NAME=VALUE` -> (name, value text); the name may be dotted (`plant.t_close`)."""
    name, sep, value = item.partition("=")
    name = name.strip()
    if not sep or not name or not value.strip():
        raise ValueTextError(f"{flag} {item!r}: expected {example}")
    return name, value.strip()


def parse_assignments(items, flag: str = "--set", *, convert=parse_literal,
                      example: str = "NAME=VALUE") -> dict[str, Any]:
    """Repeated `NAME=VALUE` flags -> {name: value}; a name given twice is an error."""
    out: dict[str, Any] = {}
    for item in items or ():
        name, text = parse_assignment(item, flag, example=example)
        if name in out:
            raise ValueTextError(f"{flag} {name} given twice")
        out[name] = convert(text, f"{flag} {name}")
    return out


def finite(value: float, flag: str, *, low: float | None = None, high: float | None = None,
           low_open: bool = False) -> float:
    """Check a parsed flag value: finite and within [low, high] ((low, high] with low_open)."""
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueTextError(f"{flag} {value!r}: must be a finite number")
    if low is not None and (value <= low if low_open else value < low):
        raise ValueTextError(f"{flag} {value!r}: must be {'>' if low_open else '>='} {low:g}")
    if high is not None and value > high:
        raise ValueTextError(f"{flag} {value!r}: must be <= {high:g}")
    return value


def number_arg(flag: str, *, low: float | None = None, high: float | None = None,
               low_open: bool = False):
    """An argparse `type=` that parses strictly and checks the range (nan/inf refused)."""
    import argparse

    def convert(text: str) -> float:
        try:
            return finite(parse_number(text, flag), flag, low=low, high=high, low_open=low_open)
        except ValueTextError as exc:
            raise argparse.ArgumentTypeError(
                str(exc).removeprefix(f"{flag}: ").removeprefix(f"{flag} ")) from None
    convert.__name__ = "number"
    return convert


def int_arg(flag: str, *, low: int | None = None, high: int | None = None):
    import argparse

    def convert(text: str) -> int:
        try:
            v = parse_int(text, flag)
        except ValueTextError as exc:
            raise argparse.ArgumentTypeError(str(exc).removeprefix(f"{flag}: ")) from None
        if low is not None and v < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {v}")
        if high is not None and v > high:
            raise argparse.ArgumentTypeError(f"must be <= {high}, got {v}")
        return v
    convert.__name__ = "integer"
    return convert
