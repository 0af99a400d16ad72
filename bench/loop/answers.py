"""Counting the firmware's answers: each actuator frame must echo the seq of the sensor frame
it answers, once, in order (the firmware conversation classifies, these count)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class AnswerCounts:
    """How the firmware's answers came: counts by kind."""

    answered: int = 0        # answers to the frame just sent, in time
    late: int = 0            # answers to an earlier frame, after the bench gave up on it
    missing: int = 0         # frames that got no answer in time
    duplicated: int = 0      # a second answer to the same frame
    out_of_order: int = 0    # an answer to a frame not yet sent (a wrong seq)
    unexpected: int = 0      # frames from the firmware that do not decode

    def to_json(self) -> dict[str, int]:
        return {"answered": self.answered, "late": self.late, "missing": self.missing,
                "duplicated": self.duplicated, "out_of_order": self.out_of_order,
                "unexpected": self.unexpected}
