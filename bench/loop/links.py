"""A firmware as the loop sees it: frames out, frames back, and whether it is still alive.

`FirmwareLink` is the one interface the loop drives; each rung makes one (bench/loop/rungs.py):
an in-process core (`sil`), or a transport to a program the bench started (`process`, `zenoh`)
or to a board it did not (`serial:PORT`, `can:IFACE`). The loop never asks which.
"""

from __future__ import annotations

import signal
import time
from collections import deque
from typing import Optional

from protocols import codec, frames
from protocols.errors import ProtocolError

from bench.errors import RunFailure
from bench.firmware.core import FirmwareError, split_replies
from bench.transports import Frame, Transport


class FirmwareLost(RunFailure):
    """The firmware stopped answering, died, or said something the bench cannot accept."""


def _only_telemetry(waiting, seq: int) -> bool:
    """The frames waiting are none, or just the telemetry of frame `seq` (the native lane may
    then take the next frames: bench/loop/lane.py)."""
    if not waiting:
        return True
    if len(waiting) > 1 or waiting[0].kind != "telemetry":
        return False
    try:
        return codec.decode(waiting[0].msgs)[1].get("seq") == seq
    except ProtocolError:
        return False


def _timeout():
    """subprocess.TimeoutExpired, imported where a process is waited for (a sil run has none)."""
    import subprocess
    return subprocess.TimeoutExpired


class FirmwareLink:
    rung = "?"
    owns_process = False
    knows_liveness = False   # dead() tells a dead firmware from a slow one (then no timeouts)
    synchronous = False      # every answer is in by the time send() returns (the in-process core)
    drain_wait = 0.05        # s to wait for stray frames after the last frame's telemetry
    ordered = False          # frames arrive as the firmware sent them (bench.transports.Transport)

    def send(self, kind: str, msgs: list) -> bytes:
        """Send one frame; returns its wire payload (frames.pack form) for the record."""
        payload = frames.pack(msgs)
        self.send_payload(kind, payload)   # packed once: sent and recorded as is
        return payload

    def send_payload(self, kind: str, payload: bytes) -> None:
        """Send one frame already packed (frames.pack form)."""
        raise NotImplementedError

    def recv(self, timeout: float) -> Optional[Frame]:
        raise NotImplementedError

    def dead(self) -> Optional[str]:
        """None while the firmware may be alive; else why it is not (exit code, signal)."""
        return None

    def errors(self) -> dict[str, int]:
        """Malformed input seen from the firmware so far, by kind (decoder, framing, version)."""
        return {}

    def kill(self) -> None:
        raise FirmwareLost(f"{self.rung}: the bench does not own this firmware's process")

    def freeze(self) -> None:
        raise FirmwareLost(f"{self.rung}: the bench does not own this firmware's process")

    def thaw(self) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class TransportLink(FirmwareLink):
    """A firmware behind a transport; `process` is the Popen when the bench started it; `group`:
    it leads its own process group (bench.lifeline.spawn_watched), which the signals go to;
    `end_signal`: what close() sends it (SIGTERM: a program may report on its way out)."""

    def __init__(self, rung: str, transport: Transport, process: subprocess.Popen | None = None,
                 stderr_path=None, group: bool = False, end_signal: int = signal.SIGTERM):
        self.rung = rung
        self.transport = transport
        self.process = process
        self.group = group
        self.end_signal = end_signal
        self.owns_process = self.knows_liveness = process is not None
        self.ordered = transport.ordered
        self.stderr_path = stderr_path
        self._frozen = False
        self._held: deque = deque()   # frames the native lane read and handed back

    def send_payload(self, kind, payload):
        self.transport.send_payload(kind, payload)

    # -- the native lane's hand-overs (bench/loop/lane.py) ----------------------------------------
    def recv(self, timeout):
        if self._held:   # frames the lane read and handed back come first
            return self._held.popleft()
        return self.transport.recv(timeout)

    def lane_mode(self):
        """("fd", descriptor) where the lane may write and read the serial packets itself (a
        transport on a pty to a program the bench owns, no byte faults); ("call", -1) where it
        calls back for each frame's exchange (another transport to a program the bench owns);
        None where the bench cannot tell a dead firmware from a slow one."""
        if not self.knows_liveness:
            return None
        t = self.transport
        fd = getattr(t, "_fd", None)
        if (type(t).__name__ == "SerialTransport" and fd is not None and t.tx_filter is None
                and t.rx_filter is None):
            return "fd", fd
        return "call", -1

    def _waiting(self) -> list:
        """The frames received and not yet handed on that this side can see."""
        pend = getattr(self.transport, "_pending", None)
        return [*self._held, *(pend if pend is not None else ())]

    def holds_only_telemetry(self, seq: int) -> bool:
        dec = getattr(self.transport, "_decoder", None)
        if dec is not None and dec._discarding:
            return False
        return _only_telemetry(self._waiting(), seq)

    def pending(self) -> bool:
        return bool(self._waiting())

    def hold(self, frames_: list) -> None:
        self._held.extend(frames_)

    def take_waiting(self):
        """The one frame waiting (holds_only_telemetry said which), taken off."""
        if self._held:
            return self._held.popleft()
        return self.transport._pending.popleft()

    def put_back(self, kind: str, payload: bytes) -> None:
        frame = self._frame_of(payload)
        if frame is not None:
            self._held.append(frame)

    def take_replies(self, rc: int, raw: bytes) -> None:
        """The payloads the lane read on a pty in a frame it handed back, in their order."""
        for _kind, payload in split_replies(raw):
            frame = self._frame_of(payload)
            if frame is not None:
                self._held.append(frame)
                self.transport._count("frames_received")

    def _frame_of(self, payload: bytes):
        unpack = getattr(self.transport, "_unpack", None)
        return unpack(payload, time.monotonic()) if unpack else None

    def take_carry(self) -> bytes:
        """The part of a packet the transport's decoder holds (the lane reads on from it)."""
        dec = self.transport._decoder
        held = bytes(dec._buf)
        dec.reset()
        return held

    def give_carry(self, carry: bytes, bytes_out: int, bytes_in: int, packets: int,
                   sent: int) -> None:
        """After the lane on a pty: the bytes it read and did not take go through the decoder as
        if just read; the transport's counts get what the lane wrote and read."""
        t = self.transport
        t._count("bytes_sent", bytes_out)
        t._count("bytes_received", bytes_in)
        t._count("frames_sent", sent)
        t._count("frames_received", packets)
        t._decoder.packets += packets
        if carry:
            now = time.monotonic()
            for payload in t._decoder.feed(carry):
                frame = t._unpack(payload, now)
                if frame is not None:
                    t._pending.append(frame)

    def dead(self):
        if self.process is None:
            return None
        rc = self.process.poll()
        if rc is None:
            return None
        if rc < 0:
            try:
                name = signal.Signals(-rc).name
            except ValueError:
                name = f"signal {-rc}"
            return f"the firmware process died ({name})"
        return f"the firmware process exited with code {rc}" + self._stderr_tail()

    def _stderr_tail(self) -> str:
        if not self.stderr_path:
            return ""
        try:
            lines = [ln for ln in open(self.stderr_path, errors="replace").read().splitlines() if ln.strip()]
        except OSError:
            return ""
        return f": {lines[-1][:200]}" if lines else ""

    def errors(self):
        st = self.transport.stats
        out = {}
        for k, v in (st.get("decoder_errors") or {}).items():
            if v:
                out[k] = v
        if st.get("frames_rejected"):
            out["rejected"] = st["frames_rejected"]
        for k, v in (st.get("assembler_errors") or {}).items():
            if v:
                out[k] = v
        return out

    def _signal(self, sig: int) -> None:
        if self.group:
            from bench.lifeline import signal_group
            signal_group(self.process, sig)
        else:
            self.process.send_signal(sig)

    def kill(self):
        if self.process is None:
            return super().kill()
        self._signal(signal.SIGKILL)
        try:   # dead before the next frame leaves: what it answers does not depend on timing
            self.process.wait(10)
        except _timeout():
            pass

    def freeze(self):
        if self.process is None:
            return super().freeze()
        self._signal(signal.SIGSTOP)
        self._frozen = True

    def thaw(self):
        if self.process is not None and self._frozen:
            self._signal(signal.SIGCONT)
            self._frozen = False

    def close(self):
        try:
            self.transport.close()
        finally:
            if self.process is not None:
                self.thaw()
                if self.process.poll() is None:
                    self._signal(self.end_signal)
                    try:
                        self.process.wait(2.0)
                    except _timeout():
                        self._signal(signal.SIGKILL)
                        self.process.wait(2.0)
                if self.group:      # what the program started goes with it
                    self._signal(signal.SIGKILL)


class CoreLink(FirmwareLink):
    """The firmware core in this process (`sil`): each frame is packed, handed to the core, and
    its answers unpacked — the same codec as every wire, with no transport in between."""

    rung = "sil"
    knows_liveness = synchronous = True
    drain_wait = 0.0   # the core answers within send(): nothing is still on its way

    def __init__(self, core):
        self.core = core
        self._inbox: deque[Frame] = deque()
        self._errors = {"unpack": 0}
        self.firmware_time = 0.0   # wall s spent inside the core (the loop's profile splits it out)

    def send_payload(self, kind, payload):
        t0 = time.perf_counter()
        replies = self.core.control(payload) if kind == "control" else self.core.step(payload)
        self.firmware_time += time.perf_counter() - t0
        t = time.monotonic()
        for out_kind, out in replies:
            self._take(out_kind, out, t)

    def _take(self, kind: str, payload: bytes, t: float) -> None:
        try:
            msgs = frames.unpack(payload)
        except ProtocolError:
            self._errors["unpack"] += 1
            return
        f = Frame(kind, msgs, t)
        f.payload = payload   # the wire payload, so the loop need not pack it again
        self._inbox.append(f)

    # -- the native lane's hand-overs (bench/loop/lane.py) ------------------------------------------
    def holds_only_telemetry(self, seq: int) -> bool:
        """Nothing waits in the inbox but, perhaps, the telemetry of frame `seq`."""
        return _only_telemetry(self._inbox, seq)

    def pending(self) -> bool:
        return bool(self._inbox)

    def lane_mode(self):
        return "core", -1   # the lane calls the core itself

    def take_waiting(self):
        return self._inbox.popleft()

    def hold(self, frames_: list) -> None:
        self._inbox.extendleft(reversed(frames_))

    def take_carry(self) -> bytes:
        return b""

    def give_carry(self, carry: bytes, bytes_out: int, bytes_in: int, packets: int,
                   sent: int) -> None:
        pass

    def put_back(self, kind: str, payload: bytes) -> None:
        """A reply the lane took from the core and did not hand on (the last frame's telemetry)."""
        self._take(kind, payload, time.monotonic())

    def take_replies(self, rc: int, raw: bytes) -> None:
        """The core's output buffer of a frame the lane sent (or its refusal, as core.step's)."""
        if rc < 0:
            raise FirmwareError(f"the firmware refused the sensor frame (BRP error {rc})")
        t = time.monotonic()
        for kind, payload in split_replies(raw):
            self._take(kind, payload, t)

    def recv(self, timeout):
        return self._inbox.popleft() if self._inbox else None

    def errors(self):
        return {k: v for k, v in self._errors.items() if v}

    def close(self):
        close = getattr(self.core, "close", None)
        if close:
            close()
