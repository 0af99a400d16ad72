"""A lockstep loop against the Python test firmware over inproc, timed per frame: the baseline
the recorder and dashboard benchmarks compare their listeners with (listener off vs on)."""

from __future__ import annotations

import time


def timed_loop(rate: float, duration: float, make_listener=None):
    """(wall s per frame, s to close the listener, the listener) of one run at `rate` Hz.

    `make_listener(suite)` builds the listener from the run's sensor suite (its scales), or
    None for the baseline; it is closed after the run, timed apart (a once-per-run cost)."""
    from bench.loop.engine import Loop, LoopConfig
    from bench.loop.links import TransportLink
    from bench.loop.plant_side import PlantSide
    from bench.plant import Plant, default_fmu_path
    from bench.sensors.suite import SensorSuite
    from bench.transports.inproc import inproc_pair
    from tests.loop_firmware import PyFirmware

    plant = Plant(default_fmu_path(), step=min(1e-3, 1.0 / rate), parameters={"theta1_0": 0.3})
    b, f = inproc_pair()
    fw = PyFirmware(f, duty=0.1)
    fw.start()
    suite = SensorSuite(seed=0)
    lst = make_listener(suite) if make_listener else None
    try:
        with TransportLink("inproc", b) as link:
            r = Loop(PlantSide(plant, suite, 1.0 / rate), link,
                     LoopConfig(frame_rate=rate, duration=duration),
                     listeners=[lst] if lst else []).run()
    finally:
        fw.stopped.set()
        fw.join(2)
        plant.close()
    assert not r.lost, r.reason
    close_s = 0.0
    if lst:
        t0 = time.perf_counter()
        lst.close()
        close_s = time.perf_counter() - t0
    return r.wall_s / r.frames, close_s, lst
