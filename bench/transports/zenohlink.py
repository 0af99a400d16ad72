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
from typing import Optional

import zenoh

from bench.transports.base import Frame, Msg, PayloadTransport, TransportError, other_role

KEY_ROOT = "brachiator"
KINDS = ("sensors", "actuators", "telemetry", "control")
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
_ALL_INTERFACES = ("0.0.0.0", "[::]", "::")


def key_for(bench_id: str, kind: str, sender: str) -> str:
    return f"{KEY_ROOT}/{bench_id}/{kind}/{sender}"


def make_config(listen: list[str], connect: list[str]) -> "zenoh.Config":
    """A peer-mode config with explicit endpoints, scouting off and quick reconnection."""
    for ep in listen + connect:
        if any(f"/{host}:" in ep for host in _ALL_INTERFACES):
            raise TransportError(f"zenoh: refusing endpoint {ep!r} on all interfaces; "
                                 "give an explicit address such as tcp/127.0.0.1:7447")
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
        "connect/retry": {"period_init_ms": 100, "period_max_ms": 500,
                          "period_increase_factor": 1.5},
        "listen/exit_on_failure": True,
    }
    for key, value in settings.items():
        conf.insert_json5(key, json.dumps(value))
    return conf


class ZenohTransport(PayloadTransport):
    name = "zenoh"

    def __init__(self, role: str, endpoint: str = DEFAULT_ENDPOINT, mode: Optional[str] = None,
                 bench_id: str = "default", congestion: str = "block", **unknown) -> None:
        super().__init__(role)
        if unknown:
            raise TransportError(f"zenoh: unknown option(s) {', '.join(sorted(unknown))}; "
                                 "options are: endpoint, mode, bench_id, congestion")
        mode = mode or ("listen" if role == "bench" else "connect")
        if mode not in ("listen", "connect"):
            raise TransportError(f"zenoh: mode must be 'listen' or 'connect', got {mode!r}")
        if congestion not in ("block", "drop"):
            raise TransportError(f"zenoh: congestion must be 'block' or 'drop', got {congestion!r}")
        if not bench_id or "/" in bench_id or any(c in bench_id for c in "*$#?"):
            raise TransportError(f"zenoh: bench_id must be one key chunk (no / * $ # ?), "
                                 f"got {bench_id!r}")
        self.endpoint, self.mode, self.bench_id = endpoint, mode, bench_id
        listen, connect = ([endpoint], []) if mode == "listen" else ([], [endpoint])
        try:
            self._session = zenoh.open(make_config(listen, connect))
        except zenoh.ZError as exc:
            raise TransportError(f"zenoh: cannot open a session ({mode} {endpoint}): {exc}") \
                from None
        cc = zenoh.CongestionControl.BLOCK if congestion == "block" \
            else zenoh.CongestionControl.DROP
        self._publishers = {
            kind: self._session.declare_publisher(key_for(bench_id, kind, role),
                                                  congestion_control=cc, express=True)
            for kind in KINDS}
        self._inbox: "queue.SimpleQueue[bytes]" = queue.SimpleQueue()
        # a callback, not a bounded channel: the receiver never drops what zenoh delivered
        self._subscriber = self._session.declare_subscriber(
            f"{KEY_ROOT}/{bench_id}/*/{other_role(role)}",
            lambda sample: self._inbox.put(sample.payload.to_bytes()))
        atexit.register(self.close)  # an unclosed session can hang the interpreter's exit

    def _send_frame(self, kind: str, msgs: list[Msg]) -> None:
        try:
            pub = self._publishers[kind]
        except KeyError:
            raise TransportError(f"zenoh: unknown frame kind {kind!r}; kinds: {', '.join(KINDS)}") \
                from None
        self._put(pub, msgs)

    def _recv_frame(self, timeout: Optional[float]) -> Optional[Frame]:
        return self._next_from(self._inbox, timeout)

    def peers(self) -> int:
        """How many zenoh peers this session is connected to now."""
        return len(list(self._session.info.peers_zid()))

    def _close(self) -> None:
        atexit.unregister(self.close)
        try:
            self._subscriber.undeclare()
            for pub in self._publishers.values():
                pub.undeclare()
            self._session.close()
        except zenoh.ZError:
            pass

    def _extra_stats(self) -> dict:
        return {"endpoint": self.endpoint, "mode": self.mode, "bench_id": self.bench_id}
