"""The scenario's faults on the bench's clock: when sensor and transport fault windows open and
close (as events), and the firmware faults the loop carries out itself (kill, freeze and thaw)."""

from __future__ import annotations

import threading
from typing import Callable

EPS = 1e-12   # bench times are k / frame_rate: a window starting at 1.5 s opens at frame 150


class FaultTimers:
    """`due(t, event)` at each frame's bench time t: logs window starts and ends through
    event(t, kind, **info) and kills or freezes the link's firmware when its fault is due.

    windows: (start, end, kind, target, layer) of the sensor and transport faults;
    firmware: FirmwareFault items (kill_firmware, freeze_firmware with a wall-time duration)."""

    def __init__(self, link, windows=(), firmware=()):
        self.link = link
        self._windows = [{"start": a, "end": b, "kind": k, "target": tg, "layer": layer,
                          "on": False, "done": False} for a, b, k, tg, layer in sorted(windows)]
        self._open_transport = 0   # transport windows open now (asked every poll: kept, not counted)
        self._firmware = sorted(firmware, key=lambda f: f.start)
        self._thawed: list = []
        self._timers: list[threading.Timer] = []

    @property
    def none(self) -> bool:
        """No fault at all in this run (the native lane runs only then)."""
        return not (self._windows or self._firmware or self._thawed)

    def transport_fault_on(self) -> bool:
        """A transport fault window is open: frames may be lost by design."""
        return self._open_transport > 0

    def due(self, t: float, event: Callable) -> None:
        for w in self._windows:
            if not w["on"] and not w["done"] and w["start"] <= t + EPS:
                w["on"] = True
                self._open_transport += w["layer"] == "transport"
                event(t, "fault_start", fault=w["kind"], target=w["target"])
            if w["on"] and w["end"] <= t + EPS:
                w["on"], w["done"] = False, True
                self._open_transport -= w["layer"] == "transport"
                event(t, "fault_end", fault=w["kind"], target=w["target"])
        while self._thawed:
            self._thawed.pop()
            event(t, "fault_end", fault="freeze_firmware")
        while self._firmware and self._firmware[0].start <= t + EPS:
            f = self._firmware.pop(0)
            if f.kind == "kill_firmware":
                event(t, "fault_start", fault="kill_firmware")
                self.link.kill()
            elif f.kind == "freeze_firmware":
                event(t, "fault_start", fault="freeze_firmware", duration=f.duration)
                self.link.freeze()
                timer = threading.Timer(f.duration, self._thaw)
                timer.daemon = True
                timer.start()
                self._timers.append(timer)

    def _thaw(self) -> None:
        # noted before the firmware runs again: the fault's end is logged at the frame after
        # the one the freeze held up, however the thaw and the answer race
        self._thawed.append(True)
        self.link.thaw()

    def cancel(self) -> None:
        for timer in self._timers:
            timer.cancel()
        self.link.thaw()
