"""Errors raised by the protocol layer; each message names the message or signal at fault."""

from __future__ import annotations


class ProtocolError(Exception):
    """Base of every protocol error."""


class FrameError(ProtocolError, ValueError):
    """A byte frame or message group that cannot be taken apart.

    ``kind`` is a short machine-readable reason (``"version"``, ``"truncated"``, ``"length"``,
    ``"unknown_id"``, ``"range"``, ``"missing"``, ``"duplicate"``, ``"mixed"``, ...).
    """

    def __init__(self, message: str, kind: str = "frame"):
        super().__init__(message)
        self.kind = kind


class DecodeError(FrameError):
    """A message whose content does not match the database (length, id, range)."""


class EncodeError(ProtocolError, ValueError):
    """Values that cannot be encoded (missing, out of range, wrong type)."""
