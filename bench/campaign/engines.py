"""Where samples run: `local` (a process pool) or `ray` (a local Ray or a cluster).

Both take tasks (index, values or None) in chunks and give rows; a worker process makes one
SampleRunner (bench.campaign.samples) and runs many samples in-process. A row depends only on
the spec and its task, so the engine and the worker count change no row.

    with open_engine("local", spec, workers=2) as engine:
        for rows in engine.map(tasks):       # lists of rows, in completion order
            ...
"""

from __future__ import annotations

import multiprocessing
import os
from functools import partial

from bench.campaign.sampling import chunks
from bench.campaign.samples import CampaignSpec, SampleRunner
from bench.errors import UserInputError

ENGINES = ("local", "ray")
RAY_HINT = "pip install 'brachiator-bench[ray]' (or `make setup`)"

_RUNNERS: dict[CampaignSpec, SampleRunner] = {}   # per worker process, by spec


def _runner(spec: CampaignSpec) -> SampleRunner:
    runner = _RUNNERS.get(spec)
    if runner is None:
        runner = _RUNNERS[spec] = SampleRunner(spec)
    return runner


def run_tasks(spec: CampaignSpec, tasks: list[tuple[int, dict | None]]) -> list[dict]:
    """One chunk, in a worker: each task's row."""
    runner = _runner(spec)
    return [runner.run(index, values) for index, values in tasks]   # values None: sample index's point


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def ray_available() -> bool:
    import importlib.util
    return importlib.util.find_spec("ray") is not None


def _lifeline(bench_pid: int, scratch: str) -> None:
    """In a pool worker: end this process when the bench ends, however it ends (SIGKILL too),
    instead of running its chunk on for nobody, and remove the scratch folder the bench could
    not. bench.lifeline's pipe cannot reach a forkserver worker (it inherits no descriptor from
    the bench), so the worker opens a pidfd of the bench, which turns readable when it exits."""
    import select
    import shutil
    import threading
    try:
        fd = os.pidfd_open(bench_pid)
    except ProcessLookupError:
        os._exit(1)

    def watch():
        select.select([fd], [], [])
        shutil.rmtree(scratch, ignore_errors=True)
        os._exit(1)
    threading.Thread(target=watch, name="campaign-lifeline", daemon=True).start()


class LocalEngine:
    """A multiprocessing pool of `workers` processes (forkserver: no state of this process is
    copied), each tied to this process by a lifeline."""

    def __init__(self, spec: CampaignSpec, workers: int):
        self.spec, self.workers = spec, workers
        self.pool = multiprocessing.get_context("forkserver").Pool(
            workers, initializer=_lifeline, initargs=(os.getpid(), spec.scratch))

    def map(self, tasks):
        yield from self.pool.imap_unordered(partial(run_tasks, self.spec),
                                            chunks(tasks, self.workers))

    def close(self, finished: bool = True) -> None:
        """After a finished run the workers are idle and leave; after an interrupt or an error
        they are ended at once, not left to finish their chunks."""
        if finished:
            self.pool.close()
        else:
            self.pool.terminate()
        self.pool.join()


class RayEngine:
    """Ray tasks of a chunk each. Local: a private Ray on 127.0.0.1 (no dashboard, `workers`
    CPUs); `address`: join that cluster (bench must be installed on its nodes).

    Local Ray needs two settings before it is imported: `_node_ip_address="127.0.0.1"` alone is
    turned back into the machine's address, and its servers then listen on every interface;
    with RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 the node's address is the loopback one and every
    server listens there only. Usage statistics (sent over the network) are off either way.
    """

    def __init__(self, spec: CampaignSpec, workers: int, address: str | None):
        os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
        if not address:
            os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
        import ray
        self.ray = ray
        self.spec, self.workers = spec, workers
        options = dict(include_dashboard=False, log_to_driver=False, logging_level="warning")
        if address:
            ray.init(address=address, **options)
        else:
            ray.init(num_cpus=workers, _node_ip_address="127.0.0.1",
                     object_store_memory=128 * 1024 * 1024, **options)
        self.remote = ray.remote(num_cpus=1)(run_tasks)

    def map(self, tasks):
        pending = [self.remote.remote(self.spec, chunk) for chunk in chunks(tasks, self.workers)]
        try:
            while pending:
                done, pending = self.ray.wait(pending, num_returns=1)
                yield self.ray.get(done[0])
        finally:
            for ref in pending:
                self.ray.cancel(ref)

    def close(self, finished: bool = True) -> None:
        self.ray.shutdown()


class open_engine:
    """Context manager: the engine, closed (its processes ended) on the way out."""

    def __init__(self, name: str, spec: CampaignSpec, workers: int, address: str | None = None):
        self.name, self.spec, self.workers, self.address = name, spec, workers, address

    def __enter__(self):
        if self.name == "ray":
            if not ray_available():
                raise UserInputError(f"--engine ray: ray is not installed ({RAY_HINT})")
            self.engine = RayEngine(self.spec, self.workers, self.address)
        else:
            self.engine = LocalEngine(self.spec, self.workers)
        return self.engine

    def __exit__(self, exc_type, exc, tb):
        self.engine.close(finished=exc_type is None)
        return False
