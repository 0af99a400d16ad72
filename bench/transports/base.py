"""The transport interface, and the shared part of every transport that carries whole frames."""

from __future__ import annotations

import queue
import threading
import time
from typing import Callable, NamedTuple, Optional

from bench.transports.errors import (TransportError, TransportIOError, TransportOpenError,
                                     TransportOptionError, TransportTimeoutError)
from protocols import frames

__all__ = ["ByteFilter", "CLOSE_WAIT_S", "Frame", "Msg", "PayloadTransport", "ROLES", "Transport",
           "TransportError", "TransportIOError", "TransportOpenError", "TransportOptionError",
           "TransportTimeoutError", "close_within", "other_role"]

Msg = tuple[int, bytes]
ByteFilter = Callable[[bytes], bytes]

ROLES = ("bench", "firmware")


class _KindMsgs(NamedTuple):
    kind: str
    msgs: list


class Frame(_KindMsgs):
    """A received frame: unpacks and compares as ``(kind, msgs)``, as it always has; ``t_recv``
    is when it arrived (``time.monotonic()`` s, stamped as the transport took its last byte off
    the medium, or when a fault wrapper delivered it late)."""

    def __new__(cls, kind: str, msgs: list, t_recv: float) -> "Frame":
        self = super().__new__(cls, kind, msgs)
        self.t_recv = t_recv
        return self

    def __repr__(self) -> str:
        return f"Frame(kind={self.kind!r}, msgs={self.msgs!r}, t_recv={self.t_recv!r})"


def other_role(role: str) -> str:
    return "firmware" if role == "bench" else "bench"


CLOSE_WAIT_S = 1.0  # how long a close may wait on a peer that stopped reading


def close_within(fn: Callable[[], None], seconds: float = CLOSE_WAIT_S) -> None:
    """Run ``fn``, a close that can block in C on a stuck peer (python-can's slcan writes a
    command and flushes; a Zenoh session flushes its queue), for at most ``seconds``. Past that it
    goes on in a daemon thread nobody waits for, so a command still ends on time (SIGTERM)."""
    th = threading.Thread(target=fn, name="transport-close", daemon=True)
    try:
        th.start()
    except RuntimeError:   # at interpreter shutdown no thread starts: close here, as before
        fn()
        return
    th.join(seconds)


class Transport:
    """One end of a link. Subclasses implement ``_send_frame`` / ``_recv_frame`` / ``_close``.

    ``send(kind, msgs)`` takes the protocol's messages (list of (CAN id, payload)); ``recv``
    returns the next whole frame as a ``Frame`` (unpacks as ``(kind, msgs)``, plus ``t_recv``)
    or None on timeout. Frames are always encoded on the wire, whatever the medium, so every rung
    of the ladder runs the codec.
    """

    name = "transport"
    # The far end's frames arrive in the order it sent them (a byte stream; one Zenoh session
    # and subscriber): then everything it sent before an answer has arrived once the answer has
    # (the loop's drain: bench/loop/conversation.py). Not on CAN, nor through faults' delays.
    ordered = True

    def __init__(self, role: str) -> None:
        if role not in ROLES:
            raise TransportOpenError(f"unknown role {role!r}; roles are: {', '.join(ROLES)}")
        self.role = role
        self.closed = False
        self._counts = {"frames_sent": 0, "frames_received": 0, "bytes_sent": 0,
                        "bytes_received": 0, "frames_rejected": 0}
        self._count_lock = threading.Lock()

    # -- the interface ------------------------------------------------------------------------
    def send(self, kind: str, msgs: list[Msg]) -> None:
        if self.closed:
            raise TransportIOError(f"{self.name}: send on a closed transport")
        self._send_frame(kind, msgs)
        self._count("frames_sent")

    def send_payload(self, kind: str, payload: bytes) -> None:
        """Send a frame already packed (``frames.pack`` form): a relay that received it packed
        need not unpack and pack again. Payload transports write it as it is."""
        self.send(kind, frames.unpack(payload))

    def recv(self, timeout: Optional[float] = None) -> Optional[Frame]:
        """The next frame, waiting at most ``timeout`` s (None: wait for ever)."""
        if self.closed:
            raise TransportIOError(f"{self.name}: recv on a closed transport")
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
    """A transport whose frames travel as byte strings (``frames.pack(msgs)``, framed as the
    medium needs: COBS + CRC-16 on serial, bare on zenoh and inproc).

    ``tx_filter`` / ``rx_filter`` (bytes -> bytes) are the official byte-fault hooks: they always
    see the wire bytes, exactly what goes onto or came off the medium (on serial the encoded
    packets, delimiters and CRC included; elsewhere the payload). Subclasses send with
    ``_wire_out`` and pass what they receive through ``_wire_in``.
    """

    def __init__(self, role: str) -> None:
        super().__init__(role)
        self.tx_filter: Optional[ByteFilter] = None
        self.rx_filter: Optional[ByteFilter] = None

    def _wire_out(self, data: bytes) -> bytes:
        """Wire bytes about to be written, after the tx hook; counted as sent."""
        if self.tx_filter:
            data = self.tx_filter(data)
        self._count("bytes_sent", len(data))
        return data

    def _wire_in(self, data: bytes) -> bytes:
        """Wire bytes just read, counted as received, after the rx hook."""
        self._count("bytes_received", len(data))
        return self.rx_filter(data) if self.rx_filter else data

    def _payload(self, msgs: list[Msg]) -> bytes:
        """The wire bytes of one frame for a medium that carries bare payloads."""
        return self._wire_out(frames.pack(msgs))

    def _send_frame(self, kind: str, msgs: list[Msg]) -> None:
        self._send_packed(kind, frames.pack(msgs))

    def send_payload(self, kind: str, payload: bytes) -> None:
        if self.closed:
            raise TransportIOError(f"{self.name}: send on a closed transport")
        self._send_packed(kind, payload)
        self._count("frames_sent")

    def _send_packed(self, kind: str, payload: bytes) -> None:
        """Write one packed frame (subclasses: frame it for the medium, through _wire_out)."""
        raise NotImplementedError

    def _next_from(self, inbox: "queue.SimpleQueue[tuple[float, bytes]]",
                   timeout: Optional[float]) -> Optional[Frame]:
        """The next (arrival time, payload) in ``inbox`` that unpacks, within ``timeout`` s."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            try:
                if deadline is None:
                    t_recv, data = inbox.get()
                else:
                    t_recv, data = inbox.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                return None
            frame = self._unpack(self._wire_in(data), t_recv)
            if frame is not None:
                return frame

    def _unpack(self, payload: bytes, t_recv: float) -> Optional[Frame]:
        """One received payload as a Frame; a damaged one is counted and dropped (None)."""
        try:
            msgs = frames.unpack(payload)
            if not msgs:
                raise ValueError("empty frame")
            frame = Frame(frames.kind_of(msgs[0][0]), msgs, t_recv)
            frame.payload = payload   # the packed frame, for relays and recorders
            return frame
        except Exception:  # FrameError, or anything a damaged payload provokes: never crash
            self._count("frames_rejected")
            return None
