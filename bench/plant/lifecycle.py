"""The plant wrapper's lifecycle as an explicit type: which phase it is in, which moves are
legal, and the one message per phase saying why a call is refused.

    NEW ──initialise──► STEPPING ──(FMI error)──► FAILED ──reset──► STEPPING
                           │ ──(the FMU ends the run)──► TERMINATED ──reset──► STEPPING
    any ──close──► CLOSED (final)
"""

from __future__ import annotations

import enum

from bench.plant.errors import PlantError


class Phase(enum.Enum):
    NEW = "new"                # constructed, not initialised yet
    STEPPING = "stepping"      # initialised: inputs, steps, reads
    FAILED = "failed"          # an FMI call failed: only reset() (or close) goes on
    TERMINATED = "terminated"  # the FMU ended the simulation: reset() to run again
    CLOSED = "closed"          # freed; nothing works any more


_MOVES = {
    Phase.NEW: {Phase.STEPPING, Phase.FAILED, Phase.CLOSED},
    Phase.STEPPING: {Phase.STEPPING, Phase.FAILED, Phase.TERMINATED, Phase.CLOSED},
    Phase.FAILED: {Phase.STEPPING, Phase.FAILED, Phase.CLOSED},
    Phase.TERMINATED: {Phase.STEPPING, Phase.FAILED, Phase.CLOSED},
    Phase.CLOSED: set(),
}

_WHY = {
    Phase.NEW: "the plant is not initialised",
    Phase.FAILED: "an FMI call failed; call reset() first",
    Phase.TERMINATED: "the FMU ended the simulation; call reset() first",
    Phase.CLOSED: "the plant is closed",
}


class Lifecycle:
    """The present phase, moved only along `_MOVES`."""

    def __init__(self) -> None:
        self.phase = Phase.NEW

    def move(self, to: Phase) -> None:
        if to not in _MOVES[self.phase]:
            raise PlantError(f"plant lifecycle: cannot go from {self.phase.value} to {to.value}")
        self.phase = to

    @property
    def closed(self) -> bool:
        return self.phase is Phase.CLOSED

    def require_open(self) -> None:
        if self.phase is Phase.CLOSED:
            raise PlantError(_WHY[Phase.CLOSED])

    def require(self, phase: Phase, doing: str) -> None:
        """Raise PlantError saying why ``doing`` is not possible unless in ``phase``."""
        if self.phase is not phase:
            self.require_open()
            raise PlantError(f"cannot {doing}: {_WHY.get(self.phase, 'plant is ' + self.phase.value)}")
