"""The C reference firmware seen from Python: build/locate it, and run its core in-process.

    from bench.firmware import FirmwareCore, firmware_paths
    core = FirmwareCore(mode=1, pos_theta2_ref=0.35)     # keyword names = bra_config_t fields
    replies = core.step(sensor_payload)                  # [("actuators", payload), ("telemetry", payload)]
    core.control(frames.pack(codec.encode("control", {"message": "START", "start_mode": 0})))

docs/firmware.md lists the configuration fields (SI units) and the core's API.
"""

from bench.firmware.build import firmware_paths, shared_library_path
from bench.firmware.core import FAULTS, STATES, FirmwareCore, FirmwareError, config_fields

__all__ = ["FirmwareCore", "FirmwareError", "config_fields", "firmware_paths",
           "shared_library_path", "STATES", "FAULTS"]
