"""Events from the plant's flags: a catch, a let-go, a collision, the hand-over, as they change;
and the time of the plant's own event lines (its log's logEvents)."""

from __future__ import annotations

import numpy as np

FLAGS = ("caught", "detached", "collided", "holding_b")


def event_line(line: str) -> tuple[float, str] | None:
    """(bench time, text) of one of the plant's event lines ("t=2.343250 s: catch: the jaw closes
    ...", as the FMU logs them and verdict.json's plant_events keeps them); None without a time."""
    head, sep, text = line.partition(" s: ")
    if sep and head.startswith("t="):
        try:
            return float(head[2:]), text
        except ValueError:
            return None
    return None


class FlagEvents:
    """Watches the plant's flag outputs frame by frame; `changes(truth)` gives the events
    ("caught_on", "collided_off", ...) of the flags that changed since the last frame."""

    def __init__(self, output_index: dict[str, int]):
        self._watch = [(f, output_index[f]) for f in FLAGS if f in output_index]
        self._last: dict[str, float] = {}

    def changes(self, truth) -> list[str]:
        out = []
        for flag, i in self._watch:
            v = float(truth[i])
            last = self._last.get(flag)
            if last is not None and v != last:
                out.append(f"{flag}_{'on' if v > 0.5 else 'off'}")
            self._last[flag] = v
        return out

    def block_changes(self, truth) -> list[tuple[int, str]]:
        """changes() of each row of `truth` (frames in order): [(row, event)], by row, then in
        FLAGS order."""
        out = []
        for order, (flag, i) in enumerate(self._watch):
            col = truth[:, i]
            last = self._last.get(flag)
            prev = np.concatenate([[col[0] if last is None else last], col[:-1]])
            changed = col != prev
            if last is None and len(col):
                changed[0] = False   # the first row ever: nothing to change from
            for r in np.flatnonzero(changed).tolist():
                out.append((r, order, f"{flag}_{'on' if col[r] > 0.5 else 'off'}"))
            if len(col):
                self._last[flag] = float(col[-1])
        out.sort()
        return [(r, kind) for r, _order, kind in out]
