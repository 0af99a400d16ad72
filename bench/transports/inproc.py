"""In-process transport: a pair of queues, for the firmware core called from the bench's process.

Frames are still packed to bytes and unpacked on the other side, so the in-process rung runs the
same codec as the wire. The two ends meet by channel name::

    bench = open_transport("inproc", role="bench", channel="run42")
    fw = open_transport("inproc", role="firmware", channel="run42")
"""

from __future__ import annotations

import queue
import threading
import time
from typing import Optional

from bench.transports.base import Frame, Msg, PayloadTransport, TransportOpenError, other_role
from bench.transports.options import InprocOptions, resolve

_channels: dict[str, dict[str, "queue.SimpleQueue[tuple[float, bytes]]"]] = {}
_ends: dict[str, set[str]] = {}
_lock = threading.Lock()


class InprocTransport(PayloadTransport):
    name = "inproc"

    def __init__(self, role: str, options: Optional[InprocOptions] = None, **keywords) -> None:
        super().__init__(role)
        self.options = options = resolve(InprocOptions, options, keywords)
        channel = options.channel
        with _lock:
            ends = _ends.setdefault(channel, set())
            if role in ends:
                raise TransportOpenError(f"inproc: channel {channel!r} already has a {role} end")
            ends.add(role)
            # one queue per receiving role, shared by both ends of the channel
            self._queues = _channels.setdefault(
                channel, {r: queue.SimpleQueue() for r in ("bench", "firmware")})
        self.channel = channel
        self._inbox = self._queues[role]
        self._outbox = self._queues[other_role(role)]

    def _send_packed(self, kind: str, payload: bytes) -> None:
        data = self._wire_out(payload)
        self._outbox.put((time.monotonic(), data))  # it arrives as it is put

    def _recv_frame(self, timeout: Optional[float]) -> Optional[Frame]:
        return self._next_from(self._inbox, timeout)

    def _close(self) -> None:
        with _lock:
            ends = _ends.get(self.channel, set())
            ends.discard(self.role)
            if not ends:
                _ends.pop(self.channel, None)
                _channels.pop(self.channel, None)

    def _extra_stats(self) -> dict:
        return {"channel": self.channel}


def inproc_pair(channel: Optional[str] = None) -> tuple[InprocTransport, InprocTransport]:
    """A (bench, firmware) pair on a fresh channel."""
    channel = channel or f"pair-{id(object())}-{time.monotonic_ns()}"
    return InprocTransport("bench", channel=channel), InprocTransport("firmware", channel=channel)
