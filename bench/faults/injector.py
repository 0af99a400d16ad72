"""The transport fault wrapper: message loss, byte corruption and loss, latency and jitter, seeded.

``FaultyTransport`` wraps any transport and applies, separately to what it sends and what it
receives, the parameters of ``bench.faults.link`` (a ``LinkFaults``, a plain dict of them, or a
callable ``t -> dict`` so scenario windows open and close on time)::

    t = FaultyTransport(open_transport("serial", port=p),
                        send={"drop_messages": 0.05}, recv={"corrupt_bytes": 1e-3}, seed=1)
    t = FaultyTransport.from_scenario(inner, faults, clock=bench_time)

Parameters (SI units), 0 = off:
    drop_messages  probability that a whole frame is lost
    corrupt_bytes  probability per wire byte of a random non-zero XOR
    drop_bytes     probability per wire byte that it is removed
    latency        added delay, s
    jitter         standard deviation of a further Gaussian delay, s (total delay clipped at 0,
                   so frames can overtake one another, as they would on a real jittery link)

Byte faults go through the payload transport's official byte hooks (``tx_filter`` /
``rx_filter``), which see the wire bytes: the encoded packets on serial (delimiters and CRC hit
too, so the decoder has to resynchronise), the frame payloads on zenoh and inproc. CAN takes no
byte faults: a CAN controller's CRC drops a damaged frame itself, so use drop_messages there.
"""

from __future__ import annotations

import heapq
import itertools
import math
import random
import threading
import time
from typing import Any, Callable, Mapping, Optional, Union

from bench.faults.link import LinkFaults, always_on, check_byte_faults, link_faults, \
    transport_faults
from bench.faults.schema import ROLE_DIRECTIONS, FaultSpecError
from bench.transports.base import Frame, Msg, PayloadTransport, Transport
from bench.transports.errors import TransportIOError, TransportOpenError

Spec = Union[LinkFaults, Mapping[str, Any], Callable[[float], Mapping[str, Any]], None]


class _ByteMangler:
    """Corrupts / drops bytes with a per-byte probability (geometric gaps: cost per fault, not
    per byte)."""

    def __init__(self, rng: random.Random, params: Callable[[], LinkFaults], counts: dict) -> None:
        self.rng, self.params, self.counts = rng, params, counts
        self._gap = {"corrupt_bytes": None, "drop_bytes": None}

    def _hits(self, kind: str, p: float, n: int) -> list[int]:
        if p <= 0.0:
            self._gap[kind] = None
            return []
        hits, pos = [], self._gap[kind]
        if pos is None:
            pos = self._next_gap(p)
        while pos < n:
            hits.append(pos)
            pos += 1 + self._next_gap(p)
        self._gap[kind] = pos - n
        return hits

    def _next_gap(self, p: float) -> int:
        if p >= 1.0:
            return 0
        u = 1.0 - self.rng.random()  # (0, 1]
        return int(math.log(u) / math.log1p(-p))

    def __call__(self, data: bytes) -> bytes:
        params = self.params()
        if not params.bytes:
            return data
        buf = bytearray(data)
        hits = self._hits("corrupt_bytes", params.corrupt_bytes, len(buf))
        for i in hits:
            was = buf[i]
            buf[i] ^= self.rng.randrange(1, 256)
            # 0x00 is the serial framing's delimiter: a hit that makes or destroys one splits a
            # packet in two or merges two, which is what the decoder's error count then shows
            if was == 0:
                self.counts["zero_bytes_hit"] += 1
            elif buf[i] == 0:
                self.counts["zero_bytes_made"] += 1
        self.counts["corrupted_bytes"] += len(hits)
        hits = self._hits("drop_bytes", params.drop_bytes, len(buf))
        for i in reversed(hits):
            del buf[i]
        self.counts["dropped_bytes"] += len(hits)
        return bytes(buf)


class FaultyTransport(Transport):
    """Wraps a transport; same interface, with faults applied to what it sends and receives."""

    ordered = False   # latency and jitter reorder frames

    def __init__(self, inner: Transport, send: Spec = None, recv: Spec = None, seed: int = 0,
                 clock: Optional[Callable[[], float]] = None) -> None:
        super().__init__(inner.role)
        self.inner = inner
        self.name = inner.name
        t0 = time.monotonic()
        self.now = clock or (lambda: time.monotonic() - t0)
        # a fixed spec is checked once here, not again for every frame
        self._spec = {d: s if callable(s) else LinkFaults.of(s)
                      for d, s in (("tx", send), ("rx", recv))}
        self.fault_counts = {"dropped_messages": 0, "corrupted_bytes": 0, "dropped_bytes": 0,
                             "delayed_frames": 0, "zero_bytes_hit": 0, "zero_bytes_made": 0}
        # one random stream per use, so adding a fault never shifts another's draws
        seeds = random.Random(seed)
        self._rng = {use: random.Random(seeds.getrandbits(64)) for use in
                     ("drop_tx", "drop_rx", "bytes_tx", "bytes_rx", "delay_tx", "delay_rx")}
        for d in ("tx", "rx"):
            if not self._maybe_bytes(d):
                continue
            if not isinstance(inner, PayloadTransport):
                if callable(self._spec[d]):
                    continue  # from_scenario checked that none of its faults is a byte fault
                raise TransportOpenError(
                    f"{inner.name}: byte faults (corrupt_bytes, drop_bytes) need a byte transport "
                    "(serial, zenoh, inproc); a CAN controller drops damaged frames itself, "
                    "so use drop_messages on CAN")
            setattr(inner, f"{d}_filter", _ByteMangler(self._rng[f"bytes_{d}"],
                                                       lambda d=d: self.params(d),
                                                       self.fault_counts))
        self._rx_heap: list = []
        self._tx_heap: list = []
        self._order = itertools.count()
        self._tx_cond = threading.Condition()
        self._tx_thread: Optional[threading.Thread] = None
        self._tx_error: Optional[BaseException] = None

    @classmethod
    def from_scenario(cls, inner: Transport, faults, transport: Optional[str] = None,
                      seed: int = 0, clock: Optional[Callable[[], float]] = None
                      ) -> "FaultyTransport":
        """Apply parsed faults (bench.faults.parse_faults) aimed at ``transport`` (default: the
        inner one's name) on their windows; for the wrapped end's role, its send direction and
        its receive direction (bench.faults.schema.ROLE_DIRECTIONS)."""
        transport = transport or inner.name
        try:
            check_byte_faults(faults, transport)
        except FaultSpecError as exc:
            raise TransportOpenError(str(exc)) from None
        if always_on(faults):  # fixed parameters, checked once
            send, recv = link_faults(faults, transport, inner.role)
            return cls(inner, send=send, recv=recv, seed=seed, clock=clock)
        sends, receives = ROLE_DIRECTIONS[inner.role]
        return cls(inner,
                   send=lambda t: transport_faults(faults, transport, t=t, direction=sends),
                   recv=lambda t: transport_faults(faults, transport, t=t, direction=receives),
                   seed=seed, clock=clock)

    def params(self, direction: str) -> LinkFaults:
        spec = self._spec[direction]
        return LinkFaults.of(spec(self.now())) if callable(spec) else spec

    def _maybe_bytes(self, direction: str) -> bool:
        spec = self._spec[direction]
        return callable(spec) or spec.bytes

    def _delay(self, direction: str, p: LinkFaults) -> float:
        delay = p.latency
        if p.jitter > 0:
            delay += self._rng[f"delay_{direction}"].gauss(0.0, p.jitter)
        return max(0.0, delay)

    def _dropped(self, direction: str, p: LinkFaults) -> bool:
        if p.drop_messages > 0 and self._rng[f"drop_{direction}"].random() < p.drop_messages:
            self.fault_counts["dropped_messages"] += 1
            return True
        return False

    # -- interface -------------------------------------------------------------------------------
    def send(self, kind: str, msgs: list[Msg]) -> None:
        if self._tx_error is not None:
            raise TransportIOError(f"{self.name}: delayed send failed: {self._tx_error}")
        p = self.params("tx")
        if self._dropped("tx", p):
            return
        delay = self._delay("tx", p)
        with self._tx_cond:
            if delay <= 0.0 and not self._tx_heap:
                direct = True
            else:
                direct = False
                if delay > 0.0:
                    self.fault_counts["delayed_frames"] += 1
                heapq.heappush(self._tx_heap,
                               (time.monotonic() + delay, next(self._order), kind, msgs))
                if self._tx_thread is None:
                    self._tx_thread = threading.Thread(target=self._tx_loop, daemon=True,
                                                       name="fault-tx-delay")
                    self._tx_thread.start()
                self._tx_cond.notify()
        if direct:
            self.inner.send(kind, msgs)

    def _tx_loop(self) -> None:
        while True:
            with self._tx_cond:
                while not self.closed and (not self._tx_heap or
                                           self._tx_heap[0][0] > time.monotonic()):
                    wait = self._tx_heap[0][0] - time.monotonic() if self._tx_heap else None
                    self._tx_cond.wait(wait)
                if self.closed:
                    return
                _, _, kind, msgs = heapq.heappop(self._tx_heap)
                try:  # under the lock, so a direct send cannot overtake a due one
                    self.inner.send(kind, msgs)
                except Exception as exc:  # surfaced on the next send()
                    self._tx_error = exc
                    return

    def recv(self, timeout: Optional[float] = None) -> Optional[Frame]:
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            now = time.monotonic()
            if self._rx_heap and self._rx_heap[0][0] <= now:
                due, _, frame = heapq.heappop(self._rx_heap)
                return Frame(frame.kind, frame.msgs, due)  # it arrives when it is due
            if deadline is not None and now >= deadline:
                return None
            wait = None if deadline is None else deadline - now
            if self._rx_heap:
                due = self._rx_heap[0][0] - now
                wait = due if wait is None else min(wait, due)
            frame = self.inner.recv(wait)
            if frame is None:
                continue
            p = self.params("rx")
            if self._dropped("rx", p):
                continue
            delay = self._delay("rx", p)
            if delay <= 0.0 and not self._rx_heap:
                return frame
            if delay > 0.0:
                self.fault_counts["delayed_frames"] += 1
            heapq.heappush(self._rx_heap, (time.monotonic() + delay, next(self._order), frame))

    def close(self) -> None:
        if self.closed:
            return
        with self._tx_cond:
            self.closed = True
            self._tx_cond.notify()
        if self._tx_thread is not None:
            self._tx_thread.join(timeout=2)
        self.inner.close()

    @property
    def stats(self) -> dict:
        out = self.inner.stats
        out["faults"] = dict(self.fault_counts)
        return out
