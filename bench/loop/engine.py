"""The HIL loop: lockstep (bench time waits for every answer) and real time (the wall clock sets
the pace, answers apply when they arrive).

Per frame k at bench time t_k = k / frame_rate:
  truth(t_k) -> sensor counts -> SENSORS frame {.., bench_time_us, seq=k} -> firmware
  firmware -> ACTUATORS frame {.., seq=k} (+ TELEMETRY) -> applied -> plant steps to t_{k+1}
Lockstep moves to k+1 only once the answer to k has arrived; how long it waits, and how a dead
firmware is told from a slow one, is the firmware conversation's (bench/loop/conversation.py).
Real time holds the last answer (zero-order hold) and ends the run after `lost_after` frames in a
row without one.

The loop composes; the other jobs live beside it: the conversation (handshake, answers, abuse),
fault_timers (fault windows and the kill/freeze faults), plant_events (events from the plant's
flags), schema (the record's channels and the run's counters), lane (lockstep frames run in C,
a block at a time, handed to listeners as bench.loop.block.FrameBlocks; the Python path below
is its reference and takes every frame the lane hands back).
"""

from __future__ import annotations

import operator
import threading
import time
from time import perf_counter
from typing import Callable, Optional

import numpy as np

from protocols import codec, frames

from bench.loop.block import FrameBlock, expand
from bench.loop.conversation import Conversation, ConversationFailed, Incoming
from bench.loop.fault_timers import FaultTimers
from bench.loop.lane import PYTHON, STEP_FAIL, open_lane
from bench.loop.links import FirmwareLink
from bench.loop.plant_events import FlagEvents
from bench.loop.plant_side import PlantSide
from bench.loop.record import RecordListener, RunRecord
from bench.loop.schema import ACTUATOR_FIELDS, KIND_RANK, RUN_SCALARS, layout  # noqa: F401 (API)
from bench.loop.types import BenchClock, FirmwareFault, LoopConfig, LoopResult  # noqa: F401 (API)

STOP_REASONS = {"NORMAL": 0, "FAULT": 1, "TIMEOUT": 2, "USER": 3}
HELLO = {"message": "HELLO", "protocol_version": codec.PROTOCOL_VERSION, "role": 0}


def _getter(names) -> Callable[[dict], tuple]:
    """values -> (values[n] for n in names), as one tuple (operator.itemgetter's speed)."""
    get = operator.itemgetter(*names)
    return get if len(names) > 1 else (lambda values: (get(values),))


class _Held:
    """The listeners' calls made before they start (the handshake's frames), in order: they
    start while the first lane block runs (Loop._start_listeners), then hear these."""

    def __init__(self):
        self.calls: list[tuple[str, tuple]] = []

    def row(self, *args):
        self.calls.append(("row", args))

    def frame(self, *args):
        self.calls.append(("frame", args))

    def event(self, *args):
        self.calls.append(("event", args))


class _Aborted(Exception):
    """A listener failed (e.g. the disk filled up) or a stop was asked for: the run ends here."""


class Loop:
    def __init__(self, side: PlantSide, link: FirmwareLink, config: LoopConfig,
                 firmware_faults: list[FirmwareFault] | None = None,
                 progress: Callable[[int, int], None] | None = None,
                 listeners: list | None = None, clock: BenchClock | None = None,
                 stop: threading.Event | None = None, fault_windows=(),
                 lane: bool | None = None):
        """fault_windows: (start, end, kind, target, layer) of the sensor and transport faults;
        lane: the native lane for lockstep frames (bench/loop/lane.py; None: wherever it is
        exact, unless BENCH_LANE=python is set; False: never)."""
        self.side, self.link, self.cfg = side, link, config
        self.faults = FaultTimers(link, fault_windows, firmware_faults or ())
        self.conv = Conversation(link, config.patience(), on_receive=self._received,
                                 lossy=self.faults.transport_fault_on, realtime=config.realtime)
        self.answers = self.conv.counts
        self.stop = stop   # set from another thread (a service's stop request): ends the run
        self.clock = clock or BenchClock()
        # the in-memory record is the first listener: every row, frame and event reaches it
        # (and the recorder, dashboard, publisher after it) the same way
        self._record = RecordListener(frames=config.keep_frames)
        self.listeners = [self._record, *(listeners or [])]
        self._abort: Optional[str] = None
        self._held: _Held | None = None   # the listeners' calls while they wait to start
        self._bind_listeners()
        self.loop_s = 0.0   # wall time of the frames alone (no handshake, no set-up)
        self.progress = progress
        self._layout = layout(side.output_names, side.plant.variables)
        self.record: RunRecord | None = None   # the run's record, once it has ended
        self.timing: dict[str, list] = {}       # wall-time series: outside the record's digest
        self.telemetry_names = self._layout[0]["telemetry"]
        self._telemetry_of = _getter(self.telemetry_names)
        self._sensor_names = self._layout[0]["sensors"]
        self._sensors_of = _getter(self._sensor_names)
        self._flags = FlagEvents(side._idx)
        # Where a frame's wall time goes (s, summed over the run); the firmware's own time is
        # split out of "link" where the link can tell (the in-process core).
        self.profile = {k: 0.0 for k in ("plant", "sensors", "codec", "link", "firmware", "record",
                                         "lane")}
        self._lane = None
        self._lane_option = lane
        self._lane_wanted = lane is not False
        self.lane_frames = 0   # frames the lane ran whole
        self._k = 0
        self._act = dict(config.initial_actuators)
        self._sent_at = 0.0

    # -- the record of frames ------------------------------------------------------------------
    def _keep_frame(self, k, direction, kind, t, payload):
        where = "to_firmware" if direction == 0 else "from_firmware"
        for lst, fn in self._on_frame:
            try:
                fn(t, where, kind, payload)
            except Exception as exc:  # noqa: BLE001 - any listener failure ends the run cleanly
                self._listener_failed(lst, exc)

    def _send(self, kind: str, values: dict, k: int) -> None:
        t0 = perf_counter()
        payload = frames.encode(kind, values)
        t1 = perf_counter()
        if kind == "sensors":
            self.conv.send_sensors(payload, k)
        else:
            self.conv.send(kind, payload)
        self.profile["codec"] += t1 - t0
        self.profile["link"] += perf_counter() - t1
        self._keep_frame(k, 0, kind, k * self.cfg.frame_dt, payload)

    def _received(self, inc: Incoming) -> None:
        """Every frame the conversation accepted from the firmware: into the record."""
        dt = self.cfg.frame_dt
        if inc.what in ("answer", "late", "watchdog"):
            self._keep_frame(inc.seq, 1, inc.kind, inc.seq * dt, inc.payload)
            if inc.what == "answer":
                self._time("answer_latency_s", inc.t_recv - self._sent_at)
        elif inc.what == "telemetry":
            self._keep_frame(inc.seq, 1, inc.kind, inc.seq * dt, inc.payload)
            self._add("telemetry", inc.seq * dt, tuple(map(float, self._telemetry_of(inc.values))))
        elif inc.what in ("hello", "heartbeat", "abuse"):
            # an abusive frame's bytes are kept (at its seq when that was sent, else now), its
            # values never: it is no answer, no telemetry row, no measurement
            k = (0 if inc.what == "hello" else
                 inc.seq if inc.seq is not None and inc.seq <= self.conv.sent else self._k)
            self._keep_frame(k, 1, inc.kind, k * dt, inc.payload)

    # -- live listeners (recorder, dashboard, telemetry publisher) -------------------------------
    # Each listener's method for an item is looked up once (_bind_listeners); rows, frames and
    # events, a few per frame, go straight to those methods. A listener that fails ends the run
    # (the record so far is kept), it never takes the loop down with a traceback.
    def _bind_listeners(self) -> None:
        def methods(what):
            return tuple((lst, fn) for lst in self.listeners
                         if (fn := getattr(lst, what, None)) is not None)
        self._on_row, self._on_frame, self._on_event = methods("row"), methods("frame"), methods("event")
        # a block goes whole to a listener that takes blocks, item by item to the others
        self._on_block = tuple((lst, getattr(lst, "block", None)) for lst in self.listeners)
        self._on = {"start": methods("start"), "end": methods("end")}

    def _listener_failed(self, lst, exc: Exception) -> None:
        if self._abort is None:
            name = getattr(lst, "name", type(lst).__name__)
            self._abort = f"{name} failed: {exc}"
        self.listeners = [x for x in self.listeners if x is not lst]
        self._bind_listeners()

    def _emit(self, what: str, *args) -> None:
        """Hand the run's start or end to every listener."""
        for lst, fn in self._on[what]:
            try:
                fn(*args)
            except Exception as exc:  # noqa: BLE001 - any listener failure ends the run cleanly
                self._listener_failed(lst, exc)

    def _add(self, group: str, t: float, row) -> None:
        for lst, fn in self._on_row:
            try:
                fn(group, t, row)
            except Exception as exc:  # noqa: BLE001 - any listener failure ends the run cleanly
                self._listener_failed(lst, exc)

    def _event(self, t: float, kind: str, **info) -> None:
        for lst, fn in self._on_event:
            try:
                fn(t, kind, info)
            except Exception as exc:  # noqa: BLE001 - any listener failure ends the run cleanly
                self._listener_failed(lst, exc)

    def _time(self, name: str, value: float) -> None:
        self.timing.setdefault(name, []).append(value)

    def _time_many(self, name: str, values: list) -> None:
        self.timing.setdefault(name, []).extend(values)

    @staticmethod
    def _item_methods(lst):
        def nothing(*_):
            return None
        return tuple(getattr(lst, what, None) or nothing for what in ("row", "frame", "event"))

    def _check_stop(self) -> None:
        if self._abort:
            raise _Aborted(self._abort)
        if self.stop is not None and self.stop.is_set():
            raise _Aborted("stopped by request")

    # -- the run ------------------------------------------------------------------------------------
    def _hold_listeners(self) -> None:
        """Until _start_listeners, what the listeners would hear is held (in order)."""
        self._held = held = _Held()
        self._on_row, self._on_frame, self._on_event = (
            ((held, held.row),), ((held, held.frame),), ((held, held.event),))

    def _start_listeners(self) -> None:
        """The listeners' start, then the calls held for them; once. A lockstep run on the lane
        makes it while its first block runs (their set-up, an archive's header and drawing, and
        the block's C frames then share the machine's cores); any other run before its frames."""
        held, self._held = self._held, None
        if held is None:
            return
        self._bind_listeners()
        groups, units, choices = self._layout
        self._emit("start", dict(groups), dict(units), {k: dict(v) for k, v in choices.items()})
        on = {"row": "_on_row", "frame": "_on_frame", "event": "_on_event"}
        for what, args in held.calls:
            for lst, fn in getattr(self, on[what]):
                try:
                    fn(*args)
                except Exception as exc:  # noqa: BLE001 - any listener failure ends the run cleanly
                    self._listener_failed(lst, exc)

    def run(self) -> LoopResult:
        wall0 = time.monotonic()
        self._hold_listeners()
        start = {"message": "START", "start_mode": 1 if self.cfg.realtime else 0}
        try:
            reason = self.conv.handshake(
                codec.encode("control", HELLO), codec.encode("control", start),
                on_send=lambda kind, p: self._keep_frame(0, 0, kind, 0.0, p))
        finally:
            if self.cfg.realtime or not self._lane_wanted:
                self._start_listeners()
        k = 0
        lost = reason is not None
        if lost:
            self._start_listeners()
        else:
            runner = self._realtime if self.cfg.realtime else self._lockstep
            loop0 = time.monotonic()
            try:
                k, reason, lost = runner()
            except _Aborted as exc:
                k, reason, lost = self._record.plant_rows, f"run stopped: {exc}", True
                self._event(k * self.cfg.frame_dt, "stopped", reason=str(exc))
            finally:
                self._start_listeners()   # (a runner that failed before its frames)
            self.loop_s = time.monotonic() - loop0
        stop = codec.encode("control", {"message": "STOP",
                                        "stop_reason": STOP_REASONS["FAULT" if lost else "NORMAL"]})
        payload = self.conv.stop(stop)
        if payload is not None:
            self._keep_frame(k, 0, "control", k * self.cfg.frame_dt, payload)
        self.faults.cancel()
        bench_s = k * self.cfg.frame_dt
        scalars = self._scalars(bench_s, lost)
        if lost:
            self._event(bench_s, "run_failed", reason=reason)
        if self._abort and not lost:   # a listener failed in the last frame or at the drain
            reason, lost = f"run stopped: {self._abort}", True
            scalars["run.lost"] = 1.0
            self._event(bench_s, "run_failed", reason=reason)
        self.record = self._record.finish(scalars, self.timing)
        fw = getattr(self.link, "firmware_time", 0.0)
        self.profile["firmware"] = fw
        self.profile["link"] = max(0.0, self.profile["link"] - fw)
        result = LoopResult(self.record, self.answers, reason or "", lost, bench_s,
                            time.monotonic() - wall0, k, dict(self.profile), self.loop_s,
                            self.lane_frames)
        self._emit("end", result)
        if self._abort and not result.lost:   # the recorder could not finish its archive
            result.reason, result.lost = f"run stopped: {self._abort}", True
        return result

    def _scalars(self, bench_s: float, lost: bool) -> dict:
        sc = {f"answers.{n}": float(v) for n, v in self.answers.to_json().items()}
        sc["run.bench_s"] = bench_s
        late = self.timing.get("tick_lateness_s")   # real time: how far behind the clock
        sc["run.max_tick_lateness_s"] = float(max(late)) if late else float("nan")
        sc["run.p99_tick_lateness_s"] = float(np.percentile(late, 99)) if late else float("nan")
        sc["run.lost"] = float(lost)
        return sc

    def _frame_out(self, k: int) -> None:
        self._check_stop()
        t = k * self.cfg.frame_dt
        self._k = k
        self.clock.t = t
        self.faults.due(t, self._event)
        p0 = perf_counter()
        truth = self.side.truth()
        p1 = perf_counter()
        self._add("plant", t, truth)
        for kind in self._flags.changes(truth):
            self._event(t, kind)
        p2 = perf_counter()
        values = self.side.sensor_values(t, k)
        p3 = perf_counter()
        self._add("sensors", t, self._sensors_of(values))
        prof = self.profile
        prof["plant"] += p1 - p0
        prof["sensors"] += p3 - p2
        prof["record"] += (p2 - p1) + (perf_counter() - p3)
        self._sent_at = time.monotonic()
        self._send("sensors", values, k)

    def _lockstep(self):
        n = self.cfg.n_frames
        k = 0
        while k < n:
            if self._lane_wanted:
                k, why, partial = self._lane_frames(k, n)
                if why:
                    return k, why, True
                if k >= n:
                    break
                if partial is not None:   # frame k half done in C: the Python path finishes it
                    why = self._finish_frame(k, partial)
                    if why:
                        return k, why, True
                    k += 1
                    continue
            self._frame_out(k)
            why = self._answer_and_step(k)
            if why:
                return k, why, True
            k += 1
        why = self.conv.drain(n - 1, self.link.drain_wait)
        return n, why or "", why is not None

    def _answer_and_step(self, k: int) -> str | None:
        """The second half of a lockstep frame: await the answer, apply it, step the plant."""
        w0 = perf_counter()
        answer, why = self.conv.await_answer(k, k * self.cfg.frame_dt, on_wait=self._check_stop)
        self.profile["link"] += perf_counter() - w0
        if why:
            self.answers.missing += 1
            return why
        w0 = perf_counter()
        self._act = self._answer_to_act(answer.values)
        self.side.apply(self._act)
        self._record_actuators(k, True)
        self.side.advance()
        self.profile["plant"] += perf_counter() - w0
        if self.progress and k % 100 == 0:
            self.progress(k, self.cfg.n_frames)
        return None

    # -- the native lane (bench/loop/lane.py): blocks of frames in C ---------------------------------
    def _open_lane(self):
        """The lane, made at its first use."""
        if self._lane is None:
            self._lane = open_lane(self.side, self.link, self.cfg, self.faults.none,
                                   self._lane_option)
            self._lane_wanted = self._lane is not None
        return self._lane

    def _lane_frames(self, k: int, n: int):
        """Blocks of frames from k while the lane can take them: (next k, failure, partial) —
        partial: frame k half done (its sensor frame sent, the core's replies in hand).

        Each block's listeners hear it while the lane runs the next (Lane.start: a thread that
        holds no Python lock), so the C frames and the listeners' Python share the machine's
        cores. What they hear is the same, in the same order: a block is booked (the
        conversation, the flags) before the next is run, heard before anything after it, and a
        listener's failure or a stop asked for while it hears ends the run where that block
        ends — the block run meanwhile is beyond the record and is dropped. The listeners start
        while the first block runs (_start_listeners); one that fails to ends the run at k."""
        lane = self._open_lane()
        heard = None   # the block booked last, its listeners not yet called
        try:
            while lane is not None and k < n and self.link.holds_only_telemetry(k - 1):
                self._check_stop()
                seen = self.conv.has_telemetry(k - 1)
                # the frame before's telemetry, still waiting: the block's, handed on in frame k
                # as the Python path would (a second one is the conversation's to judge)
                prev = self.link.take_waiting() if self.link.pending() and not seen else None
                if self.link.pending():   # more than that waits: the conversation's to judge
                    if prev is not None:
                        self.link.hold([prev])
                    break
                p0 = perf_counter()
                if heard is None and self._held is None:   # nothing to do meanwhile
                    stop, done = lane.run(k, n, seen, prev)
                else:   # the listeners start (the first block), or hear the block before
                    lane.start(k, n, seen, prev)
                    try:
                        h0 = perf_counter()
                        if heard is None:
                            self._start_listeners()
                        else:
                            block, heard = heard, None
                            self._hear_block(block)
                        p0 += perf_counter() - h0
                    finally:
                        stop, done = lane.wait()
                    # a listener failed to start, or on the block before, or a stop was asked
                    # for: the run ends there
                    self._check_stop()
                self.profile["lane"] += perf_counter() - p0
                if done > k:
                    heard = self._book_block(lane, k, done)
                partial = lane.settle(stop, k, done)   # what the link must hold for the Python path
                if partial is not None:   # replied: the rest of frame `done` is the Python path's
                    return done, None, partial
                if stop == STEP_FAIL:
                    lane.raise_step_failure(done)
                k = done
                if stop == PYTHON:   # the Python path takes frame k whole
                    break
            return k, None, None
        finally:
            self._start_listeners()   # (no block ran: the Python path's frames come next)
            if heard is not None:   # before any frame after it, and before a failure's end
                self._hear_block(heard)

    def _book_block(self, lane, k0: int, k1: int) -> FrameBlock:
        """Frames k0 .. k1 - 1 of the lane as a block, with the loop's own account of them (the
        conversation, the flags' events, the answer latencies, the last actuators)."""
        b = lane.block_of(k0, k1)
        self.lane_frames += k1 - k0
        b.events = [(i, float(b.t[i]), kind, {}) for i, kind in self._flags.block_changes(b.plant)]
        arrived = k0 - 1 + np.flatnonzero(b.telemetry_arrived())   # the seqs of their telemetry
        self.conv.accept_block(k0, k1 - 1, arrived.tolist())
        self._time_many("answer_latency_s", lane.latency[:k1 - k0].tolist())
        self._act = dict(zip(ACTUATOR_FIELDS, b.actuators[-1, :-1].tolist()))
        self._k = k1 - 1
        self.clock.t = (k1 - 1) * self.cfg.frame_dt
        if k1 < self.cfg.n_frames:
            b.t_next = k1 * self.cfg.frame_dt
        return b

    def _hear_block(self, b: FrameBlock) -> None:
        """The listeners hear a booked block."""
        for lst, fn in self._on_block:
            try:
                if fn is not None:
                    fn(b)
                else:
                    expand(b, *self._item_methods(lst))
            except Exception as exc:  # noqa: BLE001 - any listener failure ends the run cleanly
                self._listener_failed(lst, exc)
        if self.progress:
            k0, k1 = b.k0, b.k0 + b.n
            for k in range(k0 + (-k0) % 100, k1, 100):
                self.progress(k, self.cfg.n_frames)

    def _finish_frame(self, k: int, partial: dict) -> str | None:
        """Frame k after the lane sent it (its replies are with the link already): its first
        half recorded as _frame_out would, then the Python path's second half."""
        t = k * self.cfg.frame_dt
        self._k = k
        self.clock.t = t
        truth = partial["truth"]
        self.side._last = truth
        self._add("plant", t, truth)
        for kind in self._flags.changes(truth):
            self._event(t, kind)
        self._add("sensors", t, partial["wire"])
        self._sent_at = time.monotonic()
        self.conv.note_sent(k)
        self._keep_frame(k, 0, "sensors", t, partial["sent"])
        return self._answer_and_step(k)

    def _realtime(self):
        n = self.cfg.n_frames
        dt = self.cfg.frame_dt
        sub = self.side.n_sub
        h = dt / sub
        t0 = time.monotonic()
        missing_run = 0
        for k in range(n):
            tick = t0 + k * dt
            now = time.monotonic()
            if now < tick:
                time.sleep(tick - now)
            self._time("tick_lateness_s", time.monotonic() - tick)
            self._frame_out(k)
            answered = heard = False
            count = 0
            for j in range(sub):
                sub_deadline = tick + (j + 1) * h
                while True:
                    try:
                        inc = self.conv.receive(max(0.0, sub_deadline - time.monotonic()))
                    except ConversationFailed as exc:
                        return k, str(exc), True
                    if inc is None:
                        break
                    count += 1
                    if count > self.cfg.babble_limit:
                        return k, f"firmware babbling: {count} frames in frame {k}'s period", True
                    if inc.what in ("answer", "late", "watchdog"):
                        # zero-order hold: the newest answer acts from this sub-step on, a late
                        # one or the watchdog's motor-off too (the firmware's latest command)
                        self._act = self._answer_to_act(inc.values)
                        answered |= inc.what == "answer"
                        heard = True
                self.side.apply(self._act)
                self.side.plant.step(1)
            self._record_actuators(k, answered)
            if not answered:
                self.answers.missing += 1
            if heard:
                missing_run = 0   # a firmware that answers, even late, is not lost
            else:
                missing_run += 1
                dead = self.link.dead()
                if dead or missing_run >= self.cfg.lost_after:
                    why = dead or f"no answer for {missing_run} frames ({missing_run * dt * 1e3:.0f} ms)"
                    return k + 1, f"firmware lost at t = {(k + 1) * dt:.3f} s: {why}", True
            if self.progress and k % 100 == 0:
                self.progress(k, n)
        # real time keeps its deadlines: the last frame's telemetry gets a short grace, no more
        why = self.conv.drain(n - 1, 0.02, wait_telemetry=False)
        return n, why or "", why is not None

    def _answer_to_act(self, values: dict) -> dict:
        return {n: float(values[n]) for n in ACTUATOR_FIELDS}

    def _record_actuators(self, k, answered):
        act = self._act
        self._add("actuators", k * self.cfg.frame_dt,
                  (*[act[n] for n in ACTUATOR_FIELDS], float(answered)))
