"""A client of the telemetry service: control requests and stream subscriptions over Zenoh.

    with ServiceClient("tcp/127.0.0.1:7447") as c:
        c.subscribe("telemetry", lambda doc: print(doc["sample"], doc["t"]))
        run = c.request("start", {"scenario": "position-step-10", "rung": "sil"})
        c.request("status")

An error reply raises ServiceError with the service's message; no reply within the timeout
raises ServiceTimeout. The session connects to the service's endpoint (peer mode, scouting and
gossip off, bench.transports.zenohlink.open_session).
"""

from __future__ import annotations

import json
import time
from typing import Callable

import zenoh

from bench.errors import RunFailure
import bench.serve.keys as K
from bench.transports.endpoints import DEFAULT_ENDPOINT
from bench.transports.zenohlink import open_session


class ServiceError(RunFailure):
    """The service answered a request with an error reply."""


class ServiceTimeout(RunFailure):
    """No reply from the service in time (not running, not reachable)."""


class ServiceClient:
    def __init__(self, endpoint: str = DEFAULT_ENDPOINT, bench_id: str = "default",
                 connect_timeout: float = 5.0):
        self.bench_id = bench_id
        self.session = open_session([], [endpoint])
        self._subs: list = []
        deadline = time.monotonic() + connect_timeout
        while not list(self.session.info.peers_zid()):
            if time.monotonic() > deadline:
                self.session.close()
                raise ServiceTimeout(f"serve: no Zenoh peer at {endpoint} within {connect_timeout:g} s")
            time.sleep(0.02)

    def request(self, name: str, doc: dict | None = None, *, payload: bytes | None = None,
                timeout: float = 10.0) -> dict:
        """Query service/ctl/<name> with a JSON payload (or raw `payload` bytes)."""
        data = payload if payload is not None else json.dumps(doc or {}).encode()
        for reply in self.session.get(K.request_key(self.bench_id, name), payload=data,
                                      timeout=timeout):
            if reply.ok is not None:
                return json.loads(reply.ok.payload.to_bytes())
            raise ServiceError(json.loads(reply.err.payload.to_bytes())["error"])
        raise ServiceTimeout(f"serve: no reply to {name!r} within {timeout:g} s")

    def subscribe(self, stream: str, callback: Callable[[dict], None]):
        """Call `callback(doc)` for every sample of a stream (telemetry, events, state)."""
        sub = self.session.declare_subscriber(
            K.stream_key(self.bench_id, stream),
            lambda sample: callback(json.loads(sample.payload.to_bytes())))
        self._subs.append(sub)
        return sub

    def close(self) -> None:
        for s in self._subs:
            try:
                s.undeclare()
            except zenoh.ZError:
                pass
        self.session.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
