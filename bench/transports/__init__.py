"""Transports: one interface for every medium between the bench and a firmware.

Chosen by name, the way python-can chooses a bus::

    from bench.transports import open_transport
    with open_transport("serial", role="bench", port="/dev/ttyUSB0", baud=1_000_000) as t:
        t.send("sensors", msgs)
        got = t.recv(timeout=0.1)          # Frame (unpacks as (kind, msgs); .t_recv) or None

Each transport's options are declared once, in bench.transports.options; see
docs/transports.md.
"""

from __future__ import annotations

import importlib
from typing import Any, Callable

from bench.lazy import lazy_names
from bench.transports.base import ROLES, Frame, Transport
from bench.transports.errors import (TransportError, TransportIOError, TransportOpenError,
                                     TransportOptionError, TransportTimeoutError)
from bench.transports.names import TRANSPORT_NAMES

# The option tables (bench.transports.options: a dataclass per transport, ~8 ms to build) load
# when first used: a run at `sil` opens no transport and checks no option.
__getattr__, __dir__ = lazy_names(__name__, dict.fromkeys(
    ("BYTE_TRANSPORTS", "OPTIONS", "TransportOptions", "parse_options", "resolve"), "options"),
    globals())

__all__ = ["BYTE_TRANSPORTS", "Frame", "ROLES", "TRANSPORT_NAMES", "Transport", "TransportError",
           "TransportIOError", "TransportOpenError", "TransportOptionError",
           "TransportOptions", "TransportTimeoutError", "open_transport", "parse_options",
           "register_transport", "transport_names"]

# Factories added at run time (tests, plug-ins): name -> factory(role=..., **options).
_EXTRA: dict[str, str | Callable[..., Transport]] = {}


def register_transport(name: str, factory: str | Callable[..., Transport]) -> None:
    """Add a transport: ``factory(role=..., **options)`` or a "module:Class" path."""
    if name in TRANSPORT_NAMES:
        raise TransportOpenError(f"transport {name!r} is built in")
    _EXTRA[name] = factory


def transport_names() -> list[str]:
    """The built-in names (TRANSPORT_NAMES) and any registered ones."""
    return [*TRANSPORT_NAMES, *sorted(_EXTRA)]


def _load(entry: str | Callable[..., Transport]) -> Callable[..., Transport]:
    if callable(entry):
        return entry
    module, _, cls = entry.partition(":")
    return getattr(importlib.import_module(module), cls)


def open_transport(name: str, role: str = "bench", options: TransportOptions | None = None,
                   **keywords: Any) -> Transport:
    """Open transport ``name`` as ``role`` ("bench" or "firmware").

    Options as keywords (checked against the transport's declaration: an unknown or bad one is a
    TransportOptionError naming it) or as an options object (``parse_options``).
    """
    if role not in ROLES:
        raise TransportOpenError(f"unknown role {role!r}; roles are: {', '.join(ROLES)}")
    if name in TRANSPORT_NAMES:
        from bench.transports.options import OPTIONS, resolve
        cls = OPTIONS[name]
        opts = resolve(cls, options, keywords)
        return _load(cls.factory)(role=role, options=opts)
    if name in _EXTRA:
        if options is not None:
            keywords = {**options.kwargs(), **keywords}
        return _load(_EXTRA[name])(role=role, **keywords)
    raise TransportOpenError(f"unknown transport {name!r}; known transports: "
                             f"{', '.join(transport_names())}")
