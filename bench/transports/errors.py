"""Transport errors, split by phase the way python-can splits CanError.

    TransportError                      base of all (a bench.errors.BenchError)
    ├── TransportOpenError              cannot open: bad option, unknown name, a port or endpoint
    │   └── TransportOptionError        that does not open (UserInputError: exit 2)
    ├── TransportIOError                the link was open and a send or receive failed, or it is
    │                                   closed (RunFailure: exit 1)
    └── TransportTimeoutError           the far end did not answer in time (RunFailure: exit 1)
"""

from __future__ import annotations

from bench.errors import BenchError, RunFailure, UserInputError


class TransportError(BenchError):
    """Any transport failure; the message names the port, endpoint or interface."""


class TransportOpenError(TransportError, UserInputError):
    """The transport could not be opened: the user's name, option, port or endpoint is wrong."""


class TransportOptionError(TransportOpenError):
    """One option is unknown or has a bad value; the message names it as ``where.key``."""


class TransportIOError(TransportError, RunFailure):
    """A send or receive on an opened transport failed (or the transport is closed)."""


class TransportTimeoutError(TransportError, RunFailure):
    """The far end did not answer within the time allowed."""
