"""Transport faults as data: message loss, byte corruption and loss, latency and jitter, seeded.

``FaultyTransport`` wraps any transport and applies, separately to what it sends and what it
receives, the parameters of ``bench.faults.transport_faults()`` (docs/faults.md), as a plain dict
or a ``LinkFaults``, or a callable ``t -> dict`` so scenario windows open and close on time::

    t = FaultyTransport(open_transport("serial", port=p),
                        send={"drop_messages": 0.05}, recv={"corrupt_bytes": 1e-3}, seed=1)
    t = FaultyTransport.from_scenario(inner, faults, transport="serial", clock=bench_time)

Parameters (SI units), 0 = off:
    drop_messages  probability that a whole frame is lost
    corrupt_bytes  probability per byte of a random non-zero XOR
    drop_bytes     probability per byte that it is removed
    latency        added delay, s
    jitter         standard deviation of a further Gaussian delay, s (total delay clipped at 0,
                   so frames can overtake one another, as they would on a real jittery link)

Byte faults act on the byte stream on serial (framing bytes and CRC are hit too, so the decoder
has to resynchronise) and on each frame's payload on zenoh and inproc. CAN takes no byte faults:
a CAN controller's CRC drops a damaged frame itself, so use drop_messages there.
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools
import math
import random
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Optional, Union

from bench.transports.base import (Frame, Msg, PayloadTransport, Transport, TransportError,
                                   TransportOpenError)


@dataclass(frozen=True)
class LinkFaults:
    drop_messages: float = 0.0
    corrupt_bytes: float = 0.0
    drop_bytes: float = 0.0
    latency: float = 0.0
    jitter: float = 0.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v):
                raise ValueError(f"fault {f.name}: must be a number, got {v!r}")
            if f.name in PROBABILITIES and not 0.0 <= v <= 1.0:
                raise ValueError(f"fault {f.name}: a probability must be in [0, 1], got {v}")
            if f.name in DELAYS and not 0.0 <= v < 3600.0:
                raise ValueError(f"fault {f.name}: seconds must be in [0, 3600), got {v}")

    @classmethod
    def of(cls, spec: Union["LinkFaults", Mapping[str, Any], None]) -> "LinkFaults":
        if spec is None:
            return cls()
        if isinstance(spec, LinkFaults):
            return spec
        unknown = set(spec) - set(KINDS)
        if unknown:
            raise ValueError(f"unknown transport fault(s) {', '.join(sorted(unknown))}; "
                             f"kinds: {', '.join(KINDS)}")
        return cls(**{k: float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                      for k, v in spec.items()})

    @property
    def bytes(self) -> bool:
        return self.corrupt_bytes > 0 or self.drop_bytes > 0

    def __bool__(self) -> bool:
        return any(getattr(self, k) > 0 for k in KINDS)


KINDS = tuple(f.name for f in dataclasses.fields(LinkFaults))
PROBABILITIES = ("drop_messages", "corrupt_bytes", "drop_bytes")
DELAYS = ("latency", "jitter")
DIRECTIONS = ("both", "sensors", "actuators")

Spec = Union[LinkFaults, Mapping[str, Any], Callable[[float], Mapping[str, Any]], None]


def parse_fault_option(text: str) -> tuple[str, float, str]:
    """``KIND=VALUE[@DIRECTION]`` (command line) -> (kind, value, direction).

    DIRECTION as in a scenario: both (default), sensors (bench -> firmware) or actuators.
    """
    kind, sep, rest = text.partition("=")
    kind = kind.strip()
    if not sep or kind not in KINDS:
        raise ValueError(f"--fault {text!r}: expected KIND=VALUE[@DIRECTION] with KIND one of "
                         f"{', '.join(KINDS)}")
    value, _, direction = rest.partition("@")
    direction = direction or "both"
    if direction not in DIRECTIONS:
        raise ValueError(f"--fault {text!r}: direction must be one of {', '.join(DIRECTIONS)}")
    try:
        number = float(value)
    except ValueError:
        raise ValueError(f"--fault {text!r}: {value!r} is not a number") from None
    LinkFaults.of({kind: number})  # range check, with the kind named
    return kind, number, direction


def split_by_direction(options: list[tuple[str, float, str]], role: str = "bench"
                       ) -> tuple[LinkFaults, LinkFaults]:
    """(send, recv) faults for an end playing ``role`` from parsed --fault options."""
    out = {"sensors": {}, "actuators": {}}
    for kind, value, direction in options:
        for d in (("sensors", "actuators") if direction == "both" else (direction,)):
            out[d][kind] = value
    sends = "sensors" if role == "bench" else "actuators"
    recvs = "actuators" if role == "bench" else "sensors"
    return LinkFaults.of(out[sends]), LinkFaults.of(out[recvs])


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
        """Apply a scenario's parsed faults (bench.faults.parse_faults) on their windows."""
        from bench.faults import transport_faults

        transport = transport or inner.name
        if not isinstance(inner, PayloadTransport):
            byte_faults = [f for f in faults if f.kind in ("corrupt_bytes", "drop_bytes")
                           and f.target in (transport, "link")]
            if byte_faults:
                raise TransportOpenError(
                    f"{inner.name}: the scenario's {byte_faults[0].kind} fault (faults"
                    f"[{byte_faults[0].index}]) needs a byte transport (serial, zenoh, inproc); "
                    "use drop_messages on CAN")
        sends = "sensors" if inner.role == "bench" else "actuators"
        recvs = "actuators" if inner.role == "bench" else "sensors"
        return cls(inner,
                   send=lambda t: transport_faults(faults, transport, t=t, direction=sends),
                   recv=lambda t: transport_faults(faults, transport, t=t, direction=recvs),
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
            raise TransportError(f"{self.name}: delayed send failed: {self._tx_error}")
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
                return heapq.heappop(self._rx_heap)[2]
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
