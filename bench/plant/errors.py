"""Errors of the plant wrapper, in the bench's one tree (bench.errors).

    PlantError (BenchError, exit 1)
    ├── FmuStatusError        an FMI call returned error/fatal/discard; .log = the FMU's messages
    │   └── InitializationRefused  at initialisation: the values given (also UserInputError, exit 2)
    ├── FmuNotFoundError      no FMU where it was looked for (also UserInputError, FileNotFoundError)
    ├── UnknownVariableError  a name the FMU does not have (also UserInputError, LookupError)
    └── BadValueError         a value that cannot be the variable's type (also UserInputError)
"""

from __future__ import annotations

from typing import Sequence

from bench.errors import BenchError, UserInputError

STATUS_LABELS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]


def status_label(status: int) -> str:
    return STATUS_LABELS[status] if 0 <= status < len(STATUS_LABELS) else str(status)


class PlantError(BenchError):
    """Base class of every error raised by the plant wrapper."""


class FmuNotFoundError(PlantError, UserInputError, FileNotFoundError):
    """The plant FMU file is missing (the message says where it was looked for, how to build)."""


class UnknownVariableError(PlantError, UserInputError, LookupError):
    """A variable name the FMU does not have (or of the wrong causality)."""


class BadValueError(PlantError, UserInputError):
    """A value that cannot be converted to the variable's type."""


class FmuStatusError(PlantError):
    """An FMI call returned error, fatal or discard; ``log`` holds the FMU's messages."""

    def __init__(self, function: str, status: int, log: Sequence[str], context: str = ""):
        self.function = function
        self.status = status
        self.log = list(log)
        where = f" ({context})" if context else ""
        text = "; ".join(self.log) if self.log else "the FMU logged nothing"
        super().__init__(f"{function} returned {status_label(status)}{where}: {text}")

    @property
    def reason(self) -> str:
        """What the FMU said, for a user: its messages without the "[LEVEL] category: " prefix."""
        return "; ".join(line.split(": ", 1)[-1] for line in self.log) or str(self)


# The start of the FMU's message when it refuses a start pose (PLANT_START_REFUSED, model.h)
START_REFUSED = "impossible start pose"


class InitializationRefused(FmuStatusError, UserInputError):
    """The FMU refused to initialise with the given parameters, start pose or initial inputs (its
    cross-checks, e.g. lc1 <= l1, or a start pose the robot cannot be in): bad input, exit 2. The
    message leads with the FMU's reason."""

    def __init__(self, function: str, status: int, log: Sequence[str], context: str = ""):
        super().__init__(function, status, log, context)
        Exception.__init__(self, f"the plant refuses to start: {self.reason} ({function} "
                                 f"returned {status_label(status)}; {context})")

    @property
    def start_pose(self) -> bool:
        """Refused for its start pose (the robot cannot be there), not for its parameters."""
        return self.reason.startswith(START_REFUSED)
