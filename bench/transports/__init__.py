"""Transports: one interface for every medium between the bench and a firmware.

Chosen by name, the way python-can chooses a bus::

    from bench.transports import open_transport
    with open_transport("serial", role="bench", port="/dev/ttyUSB0", baud=1_000_000) as t:
        t.send("sensors", msgs)
        got = t.recv(timeout=0.1)          # (kind, msgs) or None

See docs/transports.md for each transport's options.
"""

from __future__ import annotations

import importlib
from typing import Any, Callable

from bench.transports.base import ROLES, Transport, TransportError

__all__ = ["ROLES", "Transport", "TransportError", "open_transport", "register_transport",
           "transport_names"]

# name -> "module:Class"; imported lazily so a serial user never pays for importing zenoh.
_REGISTRY: dict[str, str | Callable[..., Transport]] = {
    "serial": "bench.transports.serialport:SerialTransport",
    "zenoh": "bench.transports.zenohlink:ZenohTransport",
    "can": "bench.transports.canbus:CanTransport",
    "inproc": "bench.transports.inproc:InprocTransport",
}


def register_transport(name: str, factory: str | Callable[..., Transport]) -> None:
    """Add a transport: ``factory(role=..., **options)`` or a "module:Class" path."""
    _REGISTRY[name] = factory


def transport_names() -> list[str]:
    return sorted(_REGISTRY)


def _factory(name: str) -> Callable[..., Transport]:
    try:
        entry = _REGISTRY[name]
    except KeyError:
        raise TransportError(
            f"unknown transport {name!r}; known transports: {', '.join(transport_names())}"
        ) from None
    if callable(entry):
        return entry
    module, _, cls = entry.partition(":")
    return getattr(importlib.import_module(module), cls)


def open_transport(name: str, role: str = "bench", **options: Any) -> Transport:
    """Open transport ``name`` as ``role`` ("bench" or "firmware") with its own options."""
    if role not in ROLES:
        raise TransportError(f"unknown role {role!r}; roles are: {', '.join(ROLES)}")
    return _factory(name)(role=role, **options)
