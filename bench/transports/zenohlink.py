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
import queue
import time
from typing import Callable, Optional

import zenoh

from bench.transports.base import (Frame, PayloadTransport, TransportIOError,
                                   TransportOpenError, close_within, other_role)
from bench.transports.options import DEFAULT_ENDPOINT, ZENOH_KEY_ROOT as KEY_ROOT, \
    ZenohOptions, _loopback_endpoint, resolve
KINDS = ("sensors", "actuators", "telemetry", "control")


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
        if msg := _loopback_endpoint(ep):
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

    def __init__(self, role: str, options: Optional[ZenohOptions] = None, *,
                 lowlatency: bool = False, **keywords) -> None:
        """`lowlatency` (not a user option: both ends must be ours): make_config's."""
        super().__init__(role)
        self.options = opts = resolve(ZenohOptions, options, keywords)
        endpoint = opts.endpoint or DEFAULT_ENDPOINT
        mode = opts.mode or ("listen" if role == "bench" else "connect")
        bench_id, congestion = opts.bench_id, opts.congestion
        if lowlatency and congestion != "block":
            raise TransportOpenError("zenoh: the low-latency transport writes each message to "
                                     "its link as it is put; congestion 'drop' cannot act there")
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
        self._inbox: "queue.SimpleQueue[tuple[float, bytes]]" = queue.SimpleQueue()
        # a callback, not a bounded channel: the receiver never drops what zenoh delivered;
        # stamped as zenoh hands the sample over
        self._subscriber = self._session.declare_subscriber(
            f"{KEY_ROOT}/{bench_id}/*/{other_role(role)}",
            lambda sample: self._inbox.put((time.monotonic(), sample.payload.to_bytes())))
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
        return self._next_from(self._inbox, timeout)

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
            for entity in (self._subscriber, *self._publishers.values(), self._session):
                try:
                    entity.close() if entity is self._session else entity.undeclare()
                except (zenoh.ZError, RuntimeError):
                    pass
        close_within(close)   # a session whose peer stopped reading waits for its queue

    def _extra_stats(self) -> dict:
        return {"endpoint": self.endpoint, "mode": self.mode, "bench_id": self.bench_id,
                "lowlatency": self.lowlatency}
