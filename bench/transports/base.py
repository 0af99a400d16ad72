"""The transport interface, and the shared part of every transport that carries whole frames."""

from __future__ import annotations

import queue
import threading
import time
from typing import Callable, Optional

from protocols import frames

Msg = tuple[int, bytes]
Frame = tuple[str, list[Msg]]
ByteFilter = Callable[[bytes], bytes]

ROLES = ("bench", "firmware")


class TransportError(Exception):
    """The transport could not be opened or used (bad option, missing port, closed link)."""


def other_role(role: str) -> str:
    return "firmware" if role == "bench" else "bench"


class Transport:
    """One end of a link. Subclasses implement ``_send_frame`` / ``_recv_frame`` / ``_close``.

    ``send(kind, msgs)`` takes the protocol's messages (list of (CAN id, payload)); ``recv``
    returns the next whole frame as ``(kind, msgs)`` or None on timeout. Frames are always
    encoded on the wire, whatever the medium, so every rung of the ladder runs the codec.
    """

    name = "transport"

    def __init__(self, role: str) -> None:
        if role not in ROLES:
            raise TransportError(f"unknown role {role!r}; roles are: {', '.join(ROLES)}")
        self.role = role
        self.closed = False
        self._counts = {"frames_sent": 0, "frames_received": 0, "bytes_sent": 0,
                        "bytes_received": 0, "frames_rejected": 0}
        self._count_lock = threading.Lock()

    # -- the interface ------------------------------------------------------------------------
    def send(self, kind: str, msgs: list[Msg]) -> None:
        if self.closed:
            raise TransportError(f"{self.name}: send on a closed transport")
        self._send_frame(kind, msgs)
        self._count("frames_sent")

    def recv(self, timeout: Optional[float] = None) -> Optional[Frame]:
        """The next frame, waiting at most ``timeout`` s (None: wait for ever)."""
        if self.closed:
            raise TransportError(f"{self.name}: recv on a closed transport")
        frame = self._recv_frame(timeout)
        if frame is not None:
            self._count("frames_received")
        return frame

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._close()

    @property
    def stats(self) -> dict:
        with self._count_lock:
            out = dict(self._counts)
        out["transport"] = self.name
        out["role"] = self.role
        out.update(self._extra_stats())
        return out

    def __enter__(self) -> "Transport":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- for subclasses -----------------------------------------------------------------------
    def _send_frame(self, kind: str, msgs: list[Msg]) -> None:
        raise NotImplementedError

    def _recv_frame(self, timeout: Optional[float]) -> Optional[Frame]:
        raise NotImplementedError

    def _close(self) -> None:
        pass

    def _extra_stats(self) -> dict:
        return {}

    def _count(self, key: str, n: int = 1) -> None:
        with self._count_lock:
            self._counts[key] = self._counts.get(key, 0) + n


class PayloadTransport(Transport):
    """A transport whose frames travel as ``frames.pack(msgs)`` byte strings.

    ``tx_filter`` / ``rx_filter`` (bytes -> bytes) sit between the codec and the medium; the
    fault injector uses them to corrupt or drop bytes (bench.transports.faults).
    """

    def __init__(self, role: str) -> None:
        super().__init__(role)
        self.tx_filter: Optional[ByteFilter] = None
        self.rx_filter: Optional[ByteFilter] = None

    def encode(self, msgs: list[Msg]) -> bytes:
        data = frames.pack(msgs)
        return self.tx_filter(data) if self.tx_filter else data

    def decode(self, payload: bytes) -> Optional[Frame]:
        """Unpack one received payload; a damaged one is counted and dropped (returns None)."""
        if self.rx_filter:
            payload = self.rx_filter(payload)
        return self._unpack(payload)

    def _put(self, outbox, msgs: list[Msg]) -> None:
        """Encode ``msgs`` and hand them to ``outbox`` (anything with ``put(bytes)``)."""
        data = self.encode(msgs)
        outbox.put(data)
        self._count("bytes_sent", len(data))

    def _next_from(self, inbox: "queue.SimpleQueue[bytes]",
                   timeout: Optional[float]) -> Optional[Frame]:
        """The next payload in ``inbox`` that decodes, within ``timeout`` s (None: for ever)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            try:
                if deadline is None:
                    data = inbox.get()
                else:
                    data = inbox.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                return None
            self._count("bytes_received", len(data))
            frame = self.decode(data)
            if frame is not None:
                return frame

    def _unpack(self, payload: bytes) -> Optional[Frame]:
        try:
            msgs = frames.unpack(payload)
            if not msgs:
                raise ValueError("empty frame")
            return frames.kind_of(msgs[0][0]), msgs
        except Exception:  # FrameError, or anything a damaged payload provokes: never crash
            self._count("frames_rejected")
            return None
