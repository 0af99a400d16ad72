"""The telemetry service's Zenoh key space, under the bench's root (docs/serve.md):

    brachiator/<bench_id>/service/telemetry        one JSON sample per frame of the running loop
    brachiator/<bench_id>/service/events           the loop's events (state changes, catches, ...)
    brachiator/<bench_id>/service/state            the run's status, on every change
    brachiator/<bench_id>/service/ctl/<request>    queryables: start, stop, status, set

Publications and requests are apart (`service/ctl/**`), so a router's access control can let
anyone on the lab network subscribe to the streams and only operators query the controls.
The service's keys have four chunks and none ends in `bench` or `firmware`, so they never meet
the bench <-> firmware frames (`brachiator/<bench_id>/<kind>/<sender>`, docs/transports.md).
"""

from __future__ import annotations

from bench.transports.endpoints import ZENOH_KEY_ROOT

SERVICE = "service"
TELEMETRY, EVENTS, STATE = "telemetry", "events", "state"
STREAMS = (TELEMETRY, EVENTS, STATE)
REQUESTS = ("start", "stop", "status", "set")


def stream_key(bench_id: str, stream: str) -> str:
    return f"{ZENOH_KEY_ROOT}/{bench_id}/{SERVICE}/{stream}"


def request_key(bench_id: str, request: str) -> str:
    return f"{ZENOH_KEY_ROOT}/{bench_id}/{SERVICE}/ctl/{request}"
