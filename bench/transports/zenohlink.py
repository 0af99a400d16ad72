"""Zenoh transport (eclipse-zenoh): one frame = one sample whose payload is ``frames.pack(msgs)``.

Key space (``brachiator/<bench_id>/<kind>/<sender>``)::

    brachiator/<bench_id>/sensors/bench         sensor frames, bench -> firmware
    brachiator/<bench_id>/actuators/firmware    actuator frames, firmware -> bench
    brachiator/<bench_id>/telemetry/firmware    firmware telemetry
    brachiator/<bench_id>/control/<sender>      lifecycle (hello, start, stop, reset, heartbeat)

The sender is part of the key so each end subscribes only to the other end
(``brachiator/<bench_id>/*/<other role>``) and never hears itself; a dashboard or logger can
subscribe to ``brachiator/<bench_id>/**`` or ``brachiator/*/telemetry/*``.

Networking: peer mode, one end listens on ``endpoint`` and the other connects to it (by default
the bench listens on tcp/127.0.0.1:7447 and the firmware connects). Multicast scouting and gossip
are off, the connecting end listens nowhere, and it keeps retrying, so either end may go away and
come back: traffic resumes once the session is re-established (frames put meanwhile are lost).
"""

from __future__ import annotations

import atexit
import json
import threading
import time
from typing import TYPE_CHECKING, Callable, Optional

import zenoh

from bench.transports.base import (Frame, PayloadTransport, TransportIOError,
                                   TransportOpenError, close_within, other_role)
from bench.transports.endpoints import DEFAULT_ENDPOINT, ZENOH_KEY_ROOT as KEY_ROOT, \
    key_chunk_error, loopback_endpoint_error

if TYPE_CHECKING:
    from bench.transports.options import ZenohOptions

KINDS = ("sensors", "actuators", "telemetry", "control")
WAKE = "wake"             # the key segment of a session's own wake-up samples (never sent out)
INBOX_SAMPLES = 1 << 16   # zenoh's FIFO of received samples (full: zenoh waits, nothing lost)


class _Waker:
    """Ends a blocking channel recv() at its deadline: a thread puts an empty sample, local to
    the session, on a key its subscriber hears. arm() costs a lock and, only when the new
    deadline comes before the one the thread sleeps towards, a wake-up; a recv that returns
    first leaves nothing to undo but a stale empty sample, which the reader skips."""

    IDLE_S = 0.05   # how often the thread looks when no recv waits

    def __init__(self, publisher) -> None:
        self._pub = publisher
        self._cond = threading.Condition()
        self._deadline: Optional[float] = None   # the waiting recv's, None when none waits
        self._target = 0.0                        # when the thread will look next
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="zenoh-waker", daemon=True)
        self._thread.start()

    def arm(self, deadline: Optional[float]) -> None:
        with self._cond:
            self._deadline = deadline
            if deadline is not None and deadline < self._target:
                self._cond.notify()

    def disarm(self) -> None:
        self._deadline = None

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify()
        self._thread.join(1.0)

    def _run(self) -> None:
        while True:
            with self._cond:
                if self._closed:
                    return
                now = time.monotonic()
                d = self._deadline
                if d is None or now < d:
                    self._target = now + self.IDLE_S if d is None else min(d, now + self.IDLE_S)
                    self._cond.wait(self._target - now)
                    continue
                self._deadline = None
            try:            # (outside the lock: arm() never waits on a put)
                self._pub.put(b"")
            except zenoh.ZError:   # the session is closing
                return


def key_for(bench_id: str, kind: str, sender: str) -> str:
    return f"{KEY_ROOT}/{bench_id}/{kind}/{sender}"


def open_session(listen: list[str], connect: list[str], lowlatency: bool = False
                 ) -> "zenoh.Session":
    """A Zenoh session on make_config: explicit loopback endpoints, multicast scouting and
    gossip off. Every session the bench, its tools and benchmarks open goes through here."""
    return zenoh.open(make_config(listen, connect, lowlatency))


def make_config(listen: list[str], connect: list[str], lowlatency: bool = False
                ) -> "zenoh.Config":
    """A peer-mode config with explicit endpoints, scouting off and quick reconnection.
    `lowlatency`: zenoh's low-latency unicast transport, each message written to its link as it
    is put (no batching queue, no QoS priorities), for a pair of sessions that are both ours
    (the `zenoh` rung); a peer without it still connects."""
    for ep in listen + connect:
        if msg := loopback_endpoint_error(ep):
            raise TransportOpenError(f"zenoh: endpoint {ep!r}: {msg}")
    conf = zenoh.Config()
    settings = {
        "mode": "peer",
        "listen/endpoints": listen,
        "connect/endpoints": connect,
        "scouting/multicast/enabled": False,
        "scouting/gossip/enabled": False,
        # keep retrying a connect endpoint that is (or goes) away, instead of failing at open()
        "connect/timeout_ms": -1,
        "connect/exit_on_failure": False,
        # (the first retry soon: the zenoh rung's host may start before the bench listens)
        "connect/retry": {"period_init_ms": 20, "period_max_ms": 500,
                          "period_increase_factor": 1.5},
        "listen/exit_on_failure": True,
    }
    if lowlatency:   # (zenoh's low-latency transport needs QoS off)
        settings["transport/unicast/lowlatency"] = True
        settings["transport/unicast/qos/enabled"] = False
    for key, value in settings.items():
        conf.insert_json5(key, json.dumps(value))
    return conf


class ZenohTransport(PayloadTransport):
    name = "zenoh"

    def __init__(self, role: str, options: Optional["ZenohOptions"] = None, *,
                 lowlatency: bool = False, **keywords) -> None:
        """`lowlatency` (not a user option: both ends must be ours): make_config's."""
        from bench.transports.options import ZenohOptions, resolve
        super().__init__(role)
        self.options = opts = resolve(ZenohOptions, options, keywords)
        if lowlatency and opts.congestion != "block":
            raise TransportOpenError("zenoh: the low-latency transport writes each message to "
                                     "its link as it is put; congestion 'drop' cannot act there")
        self._open(opts.endpoint or DEFAULT_ENDPOINT,
                   opts.mode or ("listen" if role == "bench" else "connect"), opts.bench_id,
                   opts.congestion, lowlatency)

    @classmethod
    def between_ours(cls, role: str, endpoint: str, mode: str,
                     bench_id: str = "default") -> "ZenohTransport":
        """The `zenoh` rung's ends (the bench and its firmware host): zenoh's low-latency
        transport on a loopback endpoint the bench chose, congestion "block". No option table
        is read (its import is a fifth of the host's start); make_config still refuses an
        endpoint that is not loopback."""
        if msg := key_chunk_error(bench_id):
            raise TransportOpenError(f"zenoh: bench id {bench_id!r}: {msg}")
        self = cls.__new__(cls)
        PayloadTransport.__init__(self, role)
        self.options = None
        self._open(endpoint, mode, bench_id, "block", True)
        return self

    def _open(self, endpoint: str, mode: str, bench_id: str, congestion: str,
              lowlatency: bool) -> None:
        role = self.role
        self.endpoint, self.mode, self.bench_id = endpoint, mode, bench_id
        self.lowlatency = lowlatency
        listen, connect = ([endpoint], []) if mode == "listen" else ([], [endpoint])
        try:
            self._session = open_session(listen, connect, lowlatency)
        except zenoh.ZError as exc:
            raise TransportOpenError(f"zenoh: cannot open a session ({mode} {endpoint}): "
                                     f"{exc}") from None
        cc = zenoh.CongestionControl.BLOCK if congestion == "block" \
            else zenoh.CongestionControl.DROP
        self._publishers = {
            kind: self._session.declare_publisher(key_for(bench_id, kind, role),
                                                  congestion_control=cc, express=True)
            for kind in KINDS}
        # zenoh's own FIFO, read from the receiving thread: no Python callback on zenoh's
        # thread per sample (it costs a frame's round trip about 0.1 ms a message, the GIL
        # taken by a thread Python does not know); big enough never to hold zenoh up
        sub_key = f"{KEY_ROOT}/{bench_id}/*/{other_role(role)}"
        self._subscriber = self._session.declare_subscriber(
            sub_key, zenoh.handlers.FifoChannel(INBOX_SAMPLES))
        self._waker = _Waker(self._session.declare_publisher(
            f"{KEY_ROOT}/{bench_id}/{WAKE}/{other_role(role)}",
            allowed_destination=zenoh.Locality.SESSION_LOCAL))
        atexit.register(self.close)  # an unclosed session can hang the interpreter's exit

    def _send_packed(self, kind: str, payload: bytes) -> None:
        try:
            pub = self._publishers[kind]
        except KeyError:
            raise TransportIOError(f"zenoh: unknown frame kind {kind!r}; kinds: "
                                   f"{', '.join(KINDS)}") from None
        data = self._wire_out(payload)
        try:
            pub.put(data)
        except zenoh.ZError as exc:
            raise TransportIOError(f"zenoh: put on {self.endpoint} failed: {exc}") from None

    def _recv_frame(self, timeout: Optional[float]) -> Optional[Frame]:
        """The next sample that unpacks within `timeout` s, stamped as it is taken (as serial's
        are): zenoh's channel has no timed recv, so a blocking recv() is ended at the deadline
        by the waker's empty sample (local to this session)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        sub, waker = self._subscriber, self._waker
        while True:
            sample = sub.try_recv()
            if sample is None:
                if deadline is not None and time.monotonic() >= deadline:
                    return None
                waker.arm(deadline)
                try:
                    sample = sub.recv()   # (the GIL released while it waits)
                except zenoh.ZError:      # the session closed under it
                    return None
                finally:
                    waker.disarm()
            data = sample.payload.to_bytes()
            if not data:   # a waker's (or a stale one's): look at the clock again
                continue
            frame = self._unpack(self._wire_in(data), time.monotonic())
            if frame is not None:
                return frame

    def wait_heard(self, kind: str, seconds: float, alive: Callable[[], bool]) -> bool:
        """Wait until a subscriber of the other end hears this end's `kind` frames (a put
        before that is lost), at most `seconds` while alive() holds; whether one does."""
        pub = self._publishers[kind]
        deadline = time.monotonic() + seconds
        while not pub.matching_status.matching:
            if time.monotonic() >= deadline or not alive():
                return False
            time.sleep(0.001)
        return True

    def peers(self) -> int:
        """How many zenoh peers this session is connected to now."""
        return len(list(self._session.info.peers_zid()))

    def _close(self) -> None:
        atexit.unregister(self.close)

        def close() -> None:
            # a publisher busy in a put that blocks on a frozen peer cannot be undeclared
            # ("Already borrowed"); closing the session ends it all the same
            self._waker.close()
            for entity in (self._subscriber, *self._publishers.values(), self._session):
                try:
                    entity.close() if entity is self._session else entity.undeclare()
                except (zenoh.ZError, RuntimeError):
                    pass
        close_within(close)   # a session whose peer stopped reading waits for its queue

    def _extra_stats(self) -> dict:
        return {"endpoint": self.endpoint, "mode": self.mode, "bench_id": self.bench_id,
                "lowlatency": self.lowlatency}
