"""One spelling of units in what the bench writes for other programs (exports, their sidecars).

The sources spell units their own way: the FMU as FMI's unit names (`N.m`, `m/s2`, `kg.m2`, `1`),
the DBC as `N.m`, `count`, the sensor models as `m/s^2`. `spell` maps each to one form, so a
reader sees one spelling of each unit: products with a space (`N m`), powers with `^`
(`m/s^2`, `kg m^2`), a count as `count`, and no unit (dimensionless, a flag, a name) as "".
"""

from __future__ import annotations

import re

_POWER = re.compile(r"(?<=[A-Za-z])(-?\d+)")   # m/s2 -> m/s^2, kg.m2 -> kg.m^2
_WORDS = {"1": "", "-": "", "counts": "count", "cnt": "count"}


def spell(unit: str | None) -> str:
    """The one spelling of `unit` (idempotent: spell(spell(u)) == spell(u))."""
    text = (unit or "").strip()
    if text in _WORDS:
        return _WORDS[text]
    if "^" not in text:
        text = _POWER.sub(r"^\1", text)
    return " ".join(text.replace(".", " ").replace("*", " ").split())
