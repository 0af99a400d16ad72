"""Counting the firmware's answers: each actuator frame must echo the seq of the sensor frame
it answers, once, in order."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class AnswerCounts:
    answered: int = 0        # answers to the frame just sent, in time
    late: int = 0            # answers to an earlier frame, after the bench gave up on it
    missing: int = 0         # frames that got no answer in time
    duplicated: int = 0      # a second answer to the same frame
    out_of_order: int = 0    # an answer to a frame not yet sent (a wrong seq)
    unexpected: int = 0      # frames of a kind the firmware should not send mid-run
    _seen: set = field(default_factory=set, repr=False)

    def classify(self, seq: int, current: int) -> str:
        """'current' | 'late' | 'duplicated' | 'out_of_order' for an actuator answer with `seq`."""
        if len(self._seen) > 4096:   # bounded memory on long runs: old frames are settled
            self._seen = {x for x in self._seen if x >= current - 1024}
        if seq in self._seen:
            self.duplicated += 1
            return "duplicated"
        if seq == current:
            self._seen.add(seq)
            self.answered += 1
            return "current"
        if seq < current:
            self._seen.add(seq)
            self.late += 1
            return "late"
        self.out_of_order += 1
        return "out_of_order"

    def to_json(self) -> dict[str, int]:
        return {"answered": self.answered, "late": self.late, "missing": self.missing,
                "duplicated": self.duplicated, "out_of_order": self.out_of_order,
                "unexpected": self.unexpected}
