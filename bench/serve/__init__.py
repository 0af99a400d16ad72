"""The telemetry service (`bench serve`): the plant and the loop behind Zenoh — telemetry
published per frame, runs controlled through queryables (docs/serve.md).

    Service(endpoint, bench_id, runs_dir)         # serve; close() to end
    ServiceClient(endpoint, bench_id)             # request(name, doc), subscribe(stream, fn)
    TelemetryPublisher(put, run_id, frame_rate)   # the loop listener behind the telemetry stream
"""

from bench.serve.client import ServiceClient, ServiceError, ServiceTimeout
from bench.serve.keys import REQUESTS, STREAMS, request_key, stream_key
from bench.serve.publisher import Counter, TelemetryPublisher
from bench.serve.requests import RequestError
from bench.serve.service import Service

__all__ = ["Counter", "REQUESTS", "RequestError", "STREAMS", "Service", "ServiceClient",
           "ServiceError", "ServiceTimeout", "TelemetryPublisher", "request_key", "stream_key"]
