"""A package's names loaded on first use (PEP 562): one helper for every package that has some.

    __getattr__, __dir__ = lazy_names(__name__, {"McapRecorder": "recorder", ...}, globals())

A name is looked up in its module (`package.module`) the first time it is asked for, then kept
in the package's namespace, so the package's import does not import that module: a run loads
what it uses (the recorder, not the reader; the dashboard's geometry, not its viewer), and a
module of the package can be imported without the package's other modules (no import cycle).
"""

from __future__ import annotations

import importlib
from typing import Callable, Mapping


def lazy_names(package: str, homes: Mapping[str, str],
               namespace: dict) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """(__getattr__, __dir__) for `package`: each name of `homes` from its module there."""
    def __getattr__(name: str):
        module = homes.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted({*namespace, *homes})

    return __getattr__, __dir__
