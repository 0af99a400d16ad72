"""The telemetry service: hosts the plant and the loop, publishes each run's telemetry on Zenoh
and takes control requests through queryables (docs/serve.md).

    svc = Service(endpoint="tcp/127.0.0.1:7447", bench_id="default", runs_dir=Path("runs/service"))
    svc.wait()            # until close() (bench serve: until SIGINT/SIGTERM)
    svc.close()

One run at a time, in a worker thread (bench.run.run_scenario with the publisher as a
listener). Every request is answered: a good one with a JSON reply, a bad one (malformed JSON,
unknown scenario, a second start while running, a bad override) with an error reply naming the
problem. Nothing a request carries can take the service down.
"""

from __future__ import annotations

import json
import threading
import time
import traceback
from pathlib import Path
from typing import Callable, Optional

import zenoh

from bench.errors import UserInputError
from bench.files import make_dir
import bench.serve.keys as K
from bench.serve.publisher import Counter, TelemetryPublisher
from bench.serve.requests import RequestError, parse_payload, parse_set, parse_start
from bench.transports.endpoints import DEFAULT_ENDPOINT, endpoint_host, is_all_interfaces
from bench.transports.zenohlink import make_config

class _StopSwitch:
    """The stop request of the running run: the loop checks `requested` at every frame and ends
    the run there, keeping the record so far (bench.loop.engine.Loop's `stop`)."""

    def __init__(self) -> None:
        self.requested = threading.Event()


def service_config(endpoint: str, config_file: Optional[Path] = None) -> "zenoh.Config":
    """The session's config: by default peer mode listening on `endpoint` (loopback) with
    scouting and gossip off (bench.transports.zenohlink.make_config); with a Zenoh config file
    (a lab network: router, TLS), that file, with multicast scouting still forced off."""
    if config_file is None:
        return make_config([endpoint], [])
    try:
        conf = zenoh.Config.from_file(str(config_file))
    except zenoh.ZError as exc:
        raise UserInputError(f"--zenoh-config {config_file}: {exc}") from None
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    if "listen" not in Path(config_file).read_text(errors="replace"):
        # no listen section: Zenoh's own default listens on every interface; here, nowhere
        conf.insert_json5("listen/endpoints", "[]")
    listen = json.loads(conf.get_json("listen/endpoints") or "null") or []
    eps = listen if isinstance(listen, list) else [e for v in listen.values() for e in v]
    for ep in eps:
        host = endpoint_host(str(ep))
        if host is not None and is_all_interfaces(host):
            raise UserInputError(f"--zenoh-config {config_file}: listen endpoint {ep} is on all "
                                 f"interfaces; give the lab interface's address")
    return conf


def _last_run_number(runs_dir: Path) -> int:
    """The highest rNNNN of the run folders already there (a restarted service goes on)."""
    import re
    best = 0
    if runs_dir.is_dir():
        for p in runs_dir.iterdir():
            m = re.match(r"r(\d+)-", p.name)
            if m:
                best = max(best, int(m.group(1)))
    return best


class Service:
    def __init__(self, endpoint: str = DEFAULT_ENDPOINT, bench_id: str = "default",
                 runs_dir: Path = Path("runs/service"), *, config_file: Optional[Path] = None,
                 log: Callable[[str], None] | None = None):
        self.bench_id, self.endpoint = bench_id, endpoint
        self.runs_dir = Path(runs_dir)
        self.log = log or (lambda line: None)
        self.counter = Counter()
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self._worker: Optional[threading.Thread] = None
        self._stop: Optional[_StopSwitch] = None
        self._publisher: Optional[TelemetryPublisher] = None
        self._runs = 0
        self.settings: list[str] = []
        self.last_scenario: Optional[str] = None
        self.status = {"state": "idle", "run_id": None, "scenario": None, "rung": None,
                       "realtime": None, "out_dir": None, "frames": 0, "samples": 0,
                       "first_sample": None, "passed": None, "reason": None, "error": None}
        try:
            self.session = zenoh.open(service_config(endpoint, config_file))
        except zenoh.ZError as exc:
            raise UserInputError(f"serve: cannot open a Zenoh session on "
                                 f"{config_file or endpoint}: {exc}") from None
        self._pubs = {s: self.session.declare_publisher(
                          K.stream_key(bench_id, s), congestion_control=zenoh.CongestionControl.BLOCK)
                      for s in K.STREAMS}
        handlers = {"start": self._start, "stop": self._stop_run, "status": self._status,
                    "set": self._set}
        self._queryables = [self.session.declare_queryable(K.request_key(bench_id, name),
                                                           self._handler(name, fn))
                            for name, fn in handlers.items()]

    # -- publishing --------------------------------------------------------------------------------
    def put(self, stream: str, doc: dict) -> None:
        self._pubs[stream].put(json.dumps(doc, allow_nan=False))

    def _set_status(self, **changes) -> None:
        with self._lock:
            self.status.update(changes)
            snap = dict(self.status)
        self.put(K.STATE, snap)

    # -- requests ----------------------------------------------------------------------------------
    def _handler(self, name: str, fn):
        key = K.request_key(self.bench_id, name)

        def handle(query: "zenoh.Query") -> None:
            try:
                payload = query.payload.to_bytes() if query.payload is not None else b""
                answer = fn(parse_payload(payload))
                query.reply(key, json.dumps(answer, allow_nan=False))
                self.log(f"{name}: ok")
            except RequestError as exc:
                self._reply_err(query, name, str(exc))
            except Exception as exc:  # noqa: BLE001 - a request never takes the service down
                self._reply_err(query, name, f"internal error: {type(exc).__name__}: {exc}")
                self.log(traceback.format_exc())
        return handle

    def _reply_err(self, query, name: str, message: str) -> None:
        self.log(f"{name}: refused: {message}")
        try:
            query.reply_err(json.dumps({"error": message, "request": name}))
        except Exception:  # noqa: BLE001 - the querier may have gone
            pass

    def _running(self) -> bool:
        return self._worker is not None and self._worker.is_alive()

    def _start(self, doc: dict) -> dict:
        with self._lock:
            if self._running():
                raise RequestError(f"start: run {self.status['run_id']} is running; stop it first")
            req = parse_start(doc, self.settings)
            self._runs = max(self._runs, _last_run_number(self.runs_dir)) + 1
            run_id = f"r{self._runs:04d}-{req.scenario.name}"   # never an earlier run's folder
            out = make_dir(self.runs_dir) / run_id
            self._stop = _StopSwitch()
            self._publisher = TelemetryPublisher(self.put, run_id, req.scenario.frame_rate,
                                                 self.counter)
            self.last_scenario = doc["scenario"]
            frames = int(req.scenario.duration * req.scenario.frame_rate + 1e-9)
            self._worker = threading.Thread(target=self._run, args=(req, out), daemon=True,
                                            name=f"bench-serve-{run_id}")
            self.status.update(state="running", run_id=run_id, scenario=req.scenario.name,
                               rung=req.rung, realtime=bool(req.scenario.realtime if req.realtime is None
                                                            else req.realtime),
                               out_dir=str(out), frames=frames, samples=0, first_sample=None,
                               passed=None, reason=None, error=None)
            snap = dict(self.status)
            self._worker.start()
        self.put(K.STATE, snap)
        return {"run_id": run_id, "out_dir": str(out), "frames": frames, "rung": req.rung}

    def _run(self, req, out: Path) -> None:
        from bench.run import run_scenario
        pub, stop = self._publisher, self._stop
        try:
            verdict = run_scenario(req.scenario, req.rung, out, realtime=req.realtime,
                                   listeners=[pub], stop=stop.requested)
            stopped = stop.requested.is_set()
            self._set_status(state="stopped" if stopped else "done", passed=verdict.passed,
                             reason=verdict.full_reason(), samples=pub.published,
                             first_sample=pub.first_sample)
        except Exception as exc:  # noqa: BLE001 - a failed run is reported, never fatal
            self.log(traceback.format_exc())
            self._set_status(state="failed", error=f"{type(exc).__name__}: {exc}",
                             samples=pub.published, first_sample=pub.first_sample)

    def _stop_run(self, doc: dict) -> dict:
        if doc:
            raise RequestError(f"stop: takes no fields (got {', '.join(map(repr, doc))})")
        with self._lock:
            if not self._running():
                raise RequestError("stop: no run is running")
            self._stop.requested.set()
            run_id = self.status["run_id"]
        self._set_status(state="stopping")
        return {"run_id": run_id, "state": "stopping"}

    def _status(self, doc: dict) -> dict:
        if doc:
            raise RequestError(f"status: takes no fields (got {', '.join(map(repr, doc))})")
        with self._lock:
            snap = dict(self.status)
            pub = self._publisher
        if snap["state"] in ("running", "stopping") and pub is not None:
            snap.update(samples=pub.published, first_sample=pub.first_sample)
        return {**snap, "bench_id": self.bench_id, "settings": list(self.settings),
                "next_sample": self.counter.next}

    def _set(self, doc: dict) -> dict:
        with self._lock:
            self.settings = parse_set(doc, self.settings, self.last_scenario)
            return {"settings": list(self.settings)}

    # -- life --------------------------------------------------------------------------------------
    def wait(self, timeout: float | None = None) -> bool:
        return self._closed.wait(timeout)

    def close(self, wait_run: float = 10.0) -> None:
        if self._closed.is_set():
            return
        worker = self._worker
        if worker is not None and worker.is_alive():
            self._stop.requested.set()
            worker.join(wait_run)
        for q in self._queryables:
            q.undeclare()
        for p in self._pubs.values():
            p.undeclare()
        self.session.close()
        self._closed.set()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def run_forever(service: Service, poll: float = 0.5) -> None:
    """Block until the service is closed (a signal handler calls close())."""
    while not service.wait(poll):
        time.sleep(0)
