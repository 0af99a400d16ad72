"""TelemetryPublisher: the loop listener that turns a run into one telemetry sample per frame.

A sample gathers what the loop hands its listeners for frame k — the plant's truth (a subset),
the applied actuators, the firmware's telemetry and state — and is published once the frame is
whole: when its telemetry has come in after its actuators, or when the next frame's actuators
show it will not (the firmware sent none in time), or at the run's end. Samples carry a counter
that rises by one per sample over the service's life, so a subscriber sees any gap.

    pub = TelemetryPublisher(put, run_id="r0001", frame_rate=100.0, counter=itertools.count())
    run_scenario(scn, "sil", out, listeners=[pub])      # put("telemetry", {...}) per frame
"""

from __future__ import annotations

import math
import threading
from typing import Callable

from bench.serve.keys import EVENTS, TELEMETRY

# the plant truth a dashboard draws (the full truth is in the run's archive)
PLANT_SUBSET = ("theta1", "theta2", "omega1", "omega2", "motor_current", "F_orthogonal",
                "ee_x", "ee_y", "caught", "collided", "holding_a", "holding_b")


class Counter:
    """The service-wide sample counter (thread-safe; one per service, shared by its runs)."""

    def __init__(self, start: int = 0):
        self._next, self._lock = start, threading.Lock()

    def take(self) -> int:
        with self._lock:
            n = self._next
            self._next += 1
            return n

    @property
    def next(self) -> int:
        return self._next


def _num(v: float):
    v = float(v)
    return v if math.isfinite(v) else None


class TelemetryPublisher:
    name = "telemetry publisher"

    def __init__(self, put: Callable[[str, dict], None], run_id: str, frame_rate: float,
                 counter: Counter | None = None):
        self.put, self.run_id = put, run_id
        self.dt = 1.0 / frame_rate
        self.counter = counter or Counter()
        self._names: dict[str, tuple] = {}
        self._states: dict[int, str] = {}
        self._pending: dict[int, dict] = {}
        self._events = 0
        self.published = 0      # samples of this run
        self.first_sample: int | None = None
        self.last_seq = -1

    # -- listener calls ---------------------------------------------------------------------------
    def start(self, groups: dict, units: dict, choices: dict) -> None:
        self._names = {g: tuple(n) for g, n in groups.items()}
        self._states = {int(c): str(n) for c, n in choices.get("telemetry.fsm_state", {}).items()}

    def row(self, group: str, t: float, row) -> None:
        k = int(round(t / self.dt))
        if k <= self.last_seq:
            return          # a frame already published (telemetry that came after its time)
        names = self._names.get(group, ())
        if group == "plant":
            part = {n: _num(v) for n, v in zip(names, row) if n in PLANT_SUBSET}
        elif group in ("actuators", "telemetry"):
            part = {n: _num(v) for n, v in zip(names, row)}
        else:
            return
        sample = self._pending.setdefault(k, {"t": k * self.dt})
        sample[group] = part
        if group == "actuators":
            self._flush(below=k)            # earlier frames' telemetry had its chance
        if "actuators" in sample and "telemetry" in sample:
            self._flush(below=k + 1)

    def event(self, t: float, kind: str, info: dict) -> None:
        self._events += 1
        self.put(EVENTS, {"run_id": self.run_id, "n": self._events, "t": t, "kind": kind,
                          "info": {k: v if isinstance(v, (int, float, str, bool)) or v is None
                                   else str(v) for k, v in info.items()}})

    def end(self, result) -> None:
        self._flush(below=math.inf)

    # -- publishing -------------------------------------------------------------------------------
    def _flush(self, below: float) -> None:
        for k in sorted(s for s in self._pending if s < below):
            self._publish(k, self._pending.pop(k))

    def _publish(self, k: int, parts: dict) -> None:
        tel = parts.get("telemetry")
        st = tel.get("fsm_state") if tel else None
        n = self.counter.take()
        if self.first_sample is None:
            self.first_sample = n
        self.put(TELEMETRY, {"sample": n, "run_id": self.run_id, "seq": k, "t": parts["t"],
                             "plant": parts.get("plant", {}),
                             "actuators": parts.get("actuators"), "telemetry": tel,
                             "state": self._states.get(int(st), st) if st is not None else None})
        self.published += 1
        self.last_seq = k
