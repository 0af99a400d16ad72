"""A child process for the recorder's crash tests: runs a lockstep loop against the Python
firmware with an McapRecorder, printing progress; optionally under a file-size limit.

    python -m tests.record_child OUT.mcap DURATION [--fsize BYTES]
Prints "k <frame>" lines as it goes and one JSON line at the end."""

from __future__ import annotations

import json
import signal
import sys


def main(argv) -> int:
    out, duration = argv[0], float(argv[1])
    if "--fsize" in argv:
        import resource
        n = int(argv[argv.index("--fsize") + 1])
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)    # a write past the limit fails with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (n, n))
    from bench.loop.engine import Loop, LoopConfig
    from bench.loop.links import TransportLink
    from bench.loop.plant_side import PlantSide
    from bench.plant import Plant, default_fmu_path
    from bench.record import McapRecorder
    from bench.sensors.suite import SensorSuite
    from bench.transports.inproc import inproc_pair
    from tests.loop_firmware import PyFirmware

    plant = Plant(default_fmu_path(), parameters={"theta1_0": 0.3})
    bench_end, fw_end = inproc_pair()
    fw = PyFirmware(fw_end, duty=0.1)
    fw.start()
    rec = McapRecorder(out, {"test": "record_child"})

    def progress(k, n):
        print(f"k {k}", flush=True)

    with TransportLink("inproc", bench_end) as link:
        r = Loop(PlantSide(plant, SensorSuite(seed=0), 0.01), link,
                 LoopConfig(duration=duration, answer_timeout=2.0, handshake_timeout=2.0),
                 progress=progress, listeners=[rec]).run()
    rec.close()
    fw.stopped.set()
    t, _ = r.record.group("plant")
    print(json.dumps({"reason": r.reason, "lost": r.lost, "frames": r.frames,
                      "plant_rows": len(t)}), flush=True)
    plant.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
