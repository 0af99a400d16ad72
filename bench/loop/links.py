"""A firmware as the loop sees it: frames out, frames back, and whether it is still alive.

`FirmwareLink` is the one interface the loop drives; each rung makes one (bench/loop/rungs.py):
an in-process core (`sil`), or a transport to a program the bench started (`process`, `zenoh`)
or to a board it did not (`serial:PORT`, `can:IFACE`). The loop never asks which.
"""

from __future__ import annotations

import signal
import subprocess
import time
from collections import deque
from typing import Optional

from protocols import frames
from protocols.errors import ProtocolError

from bench.errors import RunFailure
from bench.transports import Frame, Transport


class FirmwareLost(RunFailure):
    """The firmware stopped answering, died, or said something the bench cannot accept."""


class FirmwareLink:
    rung = "?"
    owns_process = False
    knows_liveness = False   # dead() tells a dead firmware from a slow one (then no timeouts)
    synchronous = False      # every answer is in by the time send() returns (the in-process core)
    drain_wait = 0.05        # s to wait for stray frames after the last frame's telemetry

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
        self.stderr_path = stderr_path
        self._frozen = False

    def send_payload(self, kind, payload):
        self.transport.send_payload(kind, payload)

    def recv(self, timeout):
        return self.transport.recv(timeout)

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
        except subprocess.TimeoutExpired:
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
                    except subprocess.TimeoutExpired:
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
            try:
                out_msgs = frames.unpack(out)
            except ProtocolError:
                self._errors["unpack"] += 1
                continue
            f = Frame(out_kind, out_msgs, t)
            f.payload = out   # the wire payload, so the loop need not pack it again
            self._inbox.append(f)

    def recv(self, timeout):
        return self._inbox.popleft() if self._inbox else None

    def errors(self):
        return {k: v for k, v in self._errors.items() if v}

    def close(self):
        close = getattr(self.core, "close", None)
        if close:
            close()
