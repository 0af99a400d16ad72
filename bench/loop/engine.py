"""The HIL loop: lockstep (bench time waits for every answer) and real time (the wall clock sets
the pace, answers apply when they arrive).

Per frame k at bench time t_k = k / frame_rate:
  truth(t_k) -> sensor counts -> SENSORS frame {.., bench_time_us, seq=k} -> firmware
  firmware -> ACTUATORS frame {.., seq=k} (+ TELEMETRY) -> applied -> plant steps to t_{k+1}
Lockstep moves to k+1 only once the answer to k has arrived; a missing answer within the
answer timeout ends the run with a "firmware lost" reason (never a hang). Real time holds the last
answer (zero-order hold) and ends the run after `lost_after` frames in a row without one.
"""

from __future__ import annotations

import threading
import time
from time import perf_counter
from typing import Callable, Optional

import numpy as np

from protocols import codec, frames
from protocols.errors import ProtocolError

from bench.loop.answers import AnswerCounts
from bench.loop.links import FirmwareLink
from bench.loop.plant_side import PlantSide
from bench.loop.record import RunRecord
from bench.loop.types import BenchClock, FirmwareFault, LoopConfig, LoopResult  # noqa: F401 (API)

ACTUATOR_FIELDS = ("motor_duty", "drive_cmd", "gripper_cmd", "motor_enable")
STOP_REASONS = {"NORMAL": 0, "FAULT": 1, "TIMEOUT": 2, "USER": 3}
HELLO_REPEAT = 0.25
KIND_RANK = {"control": 0, "actuators": 1, "telemetry": 2, "sensors": 3}


class _Aborted(Exception):
    """A listener failed (e.g. the disk filled up): the run ends at this frame."""


class Loop:
    def __init__(self, side: PlantSide, link: FirmwareLink, config: LoopConfig,
                 firmware_faults: list[FirmwareFault] | None = None,
                 progress: Callable[[int, int], None] | None = None,
                 listeners: list | None = None, clock: BenchClock | None = None,
                 stop: threading.Event | None = None, fault_windows=()):
        self.side, self.link, self.cfg = side, link, config
        # (start, end, kind, target) of the scenario's sensor and transport faults, for events
        self._windows = [{"start": a, "end": b, "kind": k, "target": tg, "on": False, "done": False}
                         for a, b, k, tg in sorted(fault_windows)]
        self._thawed: list = []
        self.stop = stop   # set from another thread (a service's stop request): ends the run
        self.clock = clock or BenchClock()
        self.listeners = list(listeners or [])
        self._abort: Optional[str] = None
        self.loop_s = 0.0   # wall time of the frames alone (no handshake, no set-up)
        self.faults = sorted(firmware_faults or [], key=lambda f: f.start)
        self.progress = progress
        self.answers = AnswerCounts()
        self.record = empty_record(side.output_names, side.plant.variables)
        self.telemetry_names = self.record.group_names("telemetry")
        self._telemetry: dict[int, tuple] = {}
        self._sensor_names = self.record.group_names("sensors")
        # Where a frame's wall time goes (s, summed over the run); the firmware's own time is
        # split out of "link" where the link can tell (the in-process core).
        self.profile = {k: 0.0 for k in ("plant", "sensors", "codec", "link", "firmware", "record")}
        self._frames: list[tuple] = []   # (k, dir, kind rank, order, bench t, payload)
        self._order = 0
        self._act = dict(config.initial_actuators)
        self._answer: Optional[dict] = None
        self._late: Optional[dict] = None
        self._flags_last: dict[str, float] = {}
        self._timers: list[threading.Timer] = []

    # -- wire helpers ------------------------------------------------------------------------------
    def _send(self, kind: str, values: dict, k: int, keep: bool = True) -> None:
        t0 = perf_counter()
        msgs = codec.encode(kind, values)
        t1 = perf_counter()
        payload = self.link.send(kind, msgs)
        self.profile["codec"] += t1 - t0
        self.profile["link"] += perf_counter() - t1
        if keep:   # repeated HELLOs stay out of the record: it must not depend on link timing
            self._keep_frame(k, 0, kind, k * self.cfg.frame_dt, payload)

    def _keep_frame(self, k, direction, kind, t, payload):
        self._frames.append((k, direction, KIND_RANK.get(kind, 9), self._order, t, payload))
        self._order += 1
        self._emit("frame", t, "to_firmware" if direction == 0 else "from_firmware", kind, payload)

    # -- live listeners (recorder, dashboard, telemetry publisher) -------------------------------
    def _emit(self, what: str, *args) -> None:
        """Hand a record item to every listener; a listener that fails ends the run (the record
        so far is kept), it never takes the loop down with a traceback."""
        for lst in self.listeners:
            fn = getattr(lst, what, None)
            if fn is None:
                continue
            try:
                fn(*args)
            except Exception as exc:  # noqa: BLE001 - any listener failure ends the run cleanly
                if self._abort is None:
                    name = getattr(lst, "name", type(lst).__name__)
                    self._abort = f"{name} failed: {exc}"
                self.listeners = [x for x in self.listeners if x is not lst]

    def _add(self, group: str, t: float, row) -> None:
        self.record.add(group, t, row)
        self._emit("row", group, t, row)

    def _event(self, t: float, kind: str, **info) -> None:
        self.record.event(t, kind, **info)
        self._emit("event", t, kind, info)

    def _take(self, frame, k: int) -> Optional[str]:
        """Handle one frame from the firmware; returns 'answer' when it answers frame k."""
        try:
            kind, values = codec.decode(frame.msgs)
        except ProtocolError:
            self.answers.unexpected += 1
            return None
        payload = getattr(frame, "payload", None) or frames.pack(frame.msgs)
        if kind == "actuators":
            seq = int(values["seq"])
            self._keep_frame(seq, 1, kind, seq * self.cfg.frame_dt, payload)
            what = self.answers.classify(seq, k)
            if what == "current":
                self.record.time("answer_latency_s", frame.t_recv - self._sent_at)
                self._answer = values
                return "answer"
            if what == "late" and self.cfg.realtime:
                self._late = values   # real time: a late answer still updates the hold
                return "late"
            return None
        if kind == "telemetry":
            seq = int(values["seq"])
            self._keep_frame(seq, 1, kind, seq * self.cfg.frame_dt, payload)
            row = tuple(float(values[n]) for n in self.telemetry_names)
            self._telemetry[seq] = row
            self._emit("row", "telemetry", seq * self.cfg.frame_dt, row)
            return None
        if kind == "control":
            if values.get("message") == "HELLO":
                return None   # the answer to a repeated HELLO of the handshake
            self._keep_frame(k, 1, kind, k * self.cfg.frame_dt, payload)
            if values.get("message") != "HEARTBEAT":
                self.answers.unexpected += 1
            return None
        self.answers.unexpected += 1   # a firmware sending SENSORS frames is confused
        return None

    # -- handshake ----------------------------------------------------------------------------------
    def handshake(self) -> Optional[str]:
        """HELLO both ways, then START. Returns a failure reason, or None."""
        hello = {"message": "HELLO", "protocol_version": codec.PROTOCOL_VERSION, "role": 0}
        self._send("control", hello, 0)
        deadline = time.monotonic() + self.cfg.handshake_timeout
        # HELLO again every HELLO_REPEAT s: a link that drops what it carries before the far end
        # listens (Zenoh before the firmware's subscriber exists, a board still booting) loses it.
        next_hello = time.monotonic() + HELLO_REPEAT
        other = 0
        while True:
            now = time.monotonic()
            left = deadline - now
            if left <= 0:
                break
            if now >= next_hello:
                self._send("control", hello, 0, keep=False)
                next_hello = now + HELLO_REPEAT
            f = self.link.recv(min(left, 0.05))
            if f is None:
                dead = self.link.dead()
                if dead:
                    return f"firmware lost before the handshake: {dead}"
                continue
            try:
                kind, values = codec.decode(f.msgs)
            except ProtocolError:
                other += 1
                continue
            if kind == "control" and values.get("message") == "HELLO" and int(values["role"]) == 1:
                self._keep_frame(0, 1, kind, 0.0, getattr(f, "payload", None) or frames.pack(f.msgs))
                v = int(values["protocol_version"])
                if v != codec.PROTOCOL_VERSION:
                    return (f"firmware speaks protocol version {v}; the bench speaks "
                            f"{codec.PROTOCOL_VERSION}")
                mode = 1 if self.cfg.realtime else 0
                self._send("control", {"message": "START", "start_mode": mode}, 0)
                return None
            other += 1
        errs = self.link.errors()
        if errs or other:
            detail = ", ".join(f"{n} {k}" for k, n in errs.items())
            return ("firmware sends garbage: no valid HELLO within "
                    f"{self.cfg.handshake_timeout:g} s ({detail or f'{other} frames that are not HELLO'})")
        return (f"firmware silent: no HELLO within {self.cfg.handshake_timeout:g} s"
                + (f" ({self.link.dead()})" if self.link.dead() else ""))

    # -- firmware faults -----------------------------------------------------------------------------
    def _fire_faults(self, t: float) -> None:
        for w in self._windows:   # sensor and transport faults: when they start and end
            if not w["on"] and not w["done"] and w["start"] <= t + 1e-12:
                w["on"] = True
                self._event(t, "fault_start", fault=w["kind"], target=w["target"])
            if w["on"] and w["end"] <= t + 1e-12:
                w["on"], w["done"] = False, True
                self._event(t, "fault_end", fault=w["kind"], target=w["target"])
        while self._thawed:
            self._thawed.pop()
            self._event(t, "fault_end", fault="freeze_firmware")
        while self.faults and self.faults[0].start <= t + 1e-12:
            f = self.faults.pop(0)
            if f.kind == "kill_firmware":
                self._event(t, "fault_start", fault="kill_firmware")
                self.link.kill()
            elif f.kind == "freeze_firmware":
                self._event(t, "fault_start", fault="freeze_firmware", duration=f.duration)
                self.link.freeze()
                timer = threading.Timer(f.duration, self._thaw)
                timer.daemon = True
                timer.start()
                self._timers.append(timer)

    def _thaw(self) -> None:
        self.link.thaw()
        self._thawed.append(True)   # the loop logs the fault's end at its next frame

    # -- the run ------------------------------------------------------------------------------------
    def run(self) -> LoopResult:
        wall0 = time.monotonic()
        self._emit("start", {g: self.record.group_names(g) for g in ("plant", "sensors", "actuators", "telemetry")},
                   dict(self.record.units), {k: dict(v) for k, v in self.record._choices.items()})
        reason = self.handshake()
        k = 0
        lost = reason is not None
        if not lost:
            runner = self._realtime if self.cfg.realtime else self._lockstep
            loop0 = time.monotonic()
            try:
                k, reason, lost = runner()
            except _Aborted as exc:
                k, reason, lost = len(self.record._groups["plant"].t), f"run stopped: {exc}", True
                self._event(k * self.cfg.frame_dt, "stopped", reason=str(exc))
            self.loop_s = time.monotonic() - loop0
        stop = "FAULT" if lost else "NORMAL"
        try:
            self._send("control", {"message": "STOP", "stop_reason": STOP_REASONS[stop]}, k)
        except Exception:
            pass   # the firmware may be gone; the record is what matters
        for timer in self._timers:
            timer.cancel()
        self.link.thaw()
        self._finish()
        bench_s = k * self.cfg.frame_dt
        self.record.scalars.update({f"answers.{n}": float(v) for n, v in self.answers.to_json().items()})
        self.record.scalars["run.bench_s"] = bench_s
        late = self.record.timing.get("tick_lateness_s")   # real time: how far behind the clock
        self.record.scalars["run.max_tick_lateness_s"] = float(max(late)) if late else float("nan")
        self.record.scalars["run.p99_tick_lateness_s"] = \
            float(np.percentile(late, 99)) if late else float("nan")
        self.record.scalars["run.lost"] = float(lost)
        if lost:
            self._event(bench_s, "run_failed", reason=reason)
        if self._abort and not lost:   # a listener failed in the last frame or at the drain
            reason, lost = f"run stopped: {self._abort}", True
            self.record.scalars["run.lost"] = 1.0
            self._event(bench_s, "run_failed", reason=reason)
        fw = getattr(self.link, "firmware_time", 0.0)
        self.profile["firmware"] = fw
        self.profile["link"] = max(0.0, self.profile["link"] - fw)
        result = LoopResult(self.record, self.answers, reason or "", lost, bench_s,
                            time.monotonic() - wall0, k, dict(self.profile), self.loop_s)
        self._emit("end", result)
        if self._abort and not result.lost:   # the recorder could not finish its archive
            result.reason, result.lost = f"run stopped: {self._abort}", True
        return result

    def _frame_out(self, k: int) -> None:
        if self._abort:
            raise _Aborted(self._abort)
        if self.stop is not None and self.stop.is_set():
            raise _Aborted("stopped by request")
        t = k * self.cfg.frame_dt
        self.clock.t = t
        self._fire_faults(t)
        p0 = perf_counter()
        truth = self.side.truth()
        p1 = perf_counter()
        self._add("plant", t, truth)
        self._events_from_truth(t, truth)
        p2 = perf_counter()
        values = self.side.sensor_values(t, k)
        p3 = perf_counter()
        self._add("sensors", t, [values[n] for n in self._sensor_names])
        prof = self.profile
        prof["plant"] += p1 - p0
        prof["sensors"] += p3 - p2
        prof["record"] += (p2 - p1) + (perf_counter() - p3)
        self._answer = None
        self._sent_at = time.monotonic()
        self._send("sensors", values, k)

    def _lockstep(self):
        n = self.cfg.n_frames
        for k in range(n):
            self._frame_out(k)
            deadline = self._sent_at + self.cfg.answer_timeout
            got = False
            count = 0
            while not got:
                left = deadline - time.monotonic()
                w0 = perf_counter()
                f = self.link.recv(max(0.0, min(left, 0.05)) if left > 0 else 0.0)
                self.profile["link"] += perf_counter() - w0
                if f is None:
                    dead = self.link.dead()
                    if dead:
                        self.answers.missing += 1
                        return k, f"firmware lost at t = {k * self.cfg.frame_dt:.3f} s: {dead}", True
                    if left <= 0:
                        self.answers.missing += 1
                        return k, (f"firmware lost at t = {k * self.cfg.frame_dt:.3f} s: no answer "
                                   f"to frame {k} within {self.cfg.answer_timeout * 1e3:.0f} ms"), True
                    continue
                count += 1
                if count > self.cfg.babble_limit:
                    return k, (f"firmware babbling: {count} frames without an answer to frame {k}"), True
                w0 = perf_counter()
                got = self._take(f, k) == "answer"
                self.profile["codec"] += perf_counter() - w0
                bad = self._bad_answers(k)
                if bad:
                    self.answers.missing += 0 if got else 1
                    return k, bad, True
            w0 = perf_counter()
            self._apply(k, answered=True)
            self.side.advance()
            self.profile["plant"] += perf_counter() - w0
            if self.progress and k % 100 == 0:
                self.progress(k, n)
        self._drain(self.link.drain_wait)
        return n, "", False

    def _bad_answers(self, k: int) -> Optional[str]:
        a = self.answers
        if a.out_of_order:
            return (f"firmware answers with the wrong seq at frame {k} ({a.out_of_order} answer(s) "
                    f"to frames not sent)")
        return None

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
            self.record.time("tick_lateness_s", time.monotonic() - tick)
            self._frame_out(k)
            answered = heard = False
            count = 0
            for j in range(sub):
                sub_deadline = tick + (j + 1) * h
                while True:
                    left = sub_deadline - time.monotonic()
                    f = self.link.recv(max(0.0, left))
                    if f is None:
                        break
                    count += 1
                    if count > self.cfg.babble_limit:
                        return k, f"firmware babbling: {count} frames in frame {k}'s period", True
                    took = self._take(f, k)
                    if took in ("answer", "late"):
                        # zero-order hold: the newest answer acts from this sub-step on, a late
                        # one too (it is still the firmware's latest command)
                        self._act = self._answer_to_act(self._answer if took == "answer"
                                                        else self._late)
                        answered |= took == "answer"
                        heard = True
                bad = self._bad_answers(k)
                if bad:
                    return k, bad, True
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
        self._drain(0.02)   # the last frame's telemetry
        return n, "", False

    def _answer_to_act(self, values: dict) -> dict:
        return {n: float(values[n]) for n in ACTUATOR_FIELDS}

    def _apply(self, k: int, answered: bool) -> None:
        if answered and self._answer is not None:
            self._act = self._answer_to_act(self._answer)
        self.side.apply(self._act)
        self._record_actuators(k, answered)

    def _record_actuators(self, k, answered):
        self._add("actuators", k * self.cfg.frame_dt,
                        [self._act[n] for n in ACTUATOR_FIELDS] + [float(answered)])

    def _drain(self, wait: float) -> None:
        """Take the telemetry that follows the last answer."""
        end = time.monotonic() + wait
        while True:
            f = self.link.recv(max(0.0, end - time.monotonic()))
            if f is None:
                return
            self._take(f, self.cfg.n_frames)

    def _events_from_truth(self, t: float, truth: np.ndarray) -> None:
        idx = self.side._idx
        for flag in ("caught", "detached", "collided", "holding_b"):
            if flag in idx:
                v = float(truth[idx[flag]])
                last = self._flags_last.get(flag)
                if last is not None and v != last:
                    self._event(t, f"{flag}_{'on' if v > 0.5 else 'off'}")
                self._flags_last[flag] = v

    def _finish(self) -> None:
        dt = self.cfg.frame_dt
        states = codec.choices("TELEM_STATE", "fsm_state") if _has_choices() else {}
        last = None
        for seq in sorted(self._telemetry):
            row = self._telemetry[seq]
            self.record.add("telemetry", seq * dt, row)
            st = int(row[self.telemetry_names.index("fsm_state")]) if "fsm_state" in self.telemetry_names else None
            if st is not None and st != last:
                self.record.event(seq * dt, "state", state=states.get(st, st))
                last = st
        for k, d, _, _, t, payload in sorted(self._frames, key=lambda x: (x[0], x[1], x[2], x[3])):
            self.record.frame(t, "to_firmware" if d == 0 else "from_firmware", payload)
        self.record.events.sort(key=lambda e: (e["t"], e["kind"]))


def _has_choices() -> bool:
    try:
        codec.choices("TELEM_STATE", "fsm_state")
        return True
    except Exception:
        return False


# The run's counters (RunRecord.scalars) a measurement may name, known before the run.
RUN_SCALARS = ("answers.answered", "answers.late", "answers.missing", "answers.duplicated",
               "answers.out_of_order", "answers.unexpected", "run.bench_s", "run.lost",
               "run.max_tick_lateness_s", "run.p99_tick_lateness_s")


def empty_record(output_names, variables) -> RunRecord:
    """A record with every channel declared (and its unit and named values), no rows yet: what
    the loop fills, and what a scenario's measurements are checked against before a run."""
    units = {f"plant.{n}": (getattr(variables.get(n), "unit", "") or "") for n in output_names}
    for name in codec.KIND_MESSAGES["telemetry"]:
        for sig in codec.MESSAGES[name][4]:
            units[f"telemetry.{sig[0]}"] = sig[1].replace("N.m", "N m")
    choices = {}
    if _has_choices():
        choices["telemetry.fsm_state"] = codec.choices("TELEM_STATE", "fsm_state")
    rec = RunRecord(units, choices)
    rec.declare("plant", output_names)
    rec.declare("sensors", codec.signals("sensors"))
    rec.declare("actuators", (*ACTUATOR_FIELDS, "answered"))
    rec.declare("telemetry", tuple(codec.signals("telemetry")))
    return rec
