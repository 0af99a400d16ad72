"""Faults: one package, one schema (docs/faults.md).

    schema    every kind, field, target, direction and rule; parse_faults / parse_fault_option
    link      transport faults as the link wrapper's parameters (LinkFaults, transport_faults)
    injector  FaultyTransport, the wrapper that applies them (imported on first use)

Sensor-level faults are applied by bench.sensors.SensorSuite.
"""

from __future__ import annotations

from bench.faults.schema import (BYTE_KINDS, DIRECTIONS, FIRMWARE_KINDS, KINDS, LINK, ROLE_DIRECTIONS,
                                 SENSOR_KINDS, TRANSPORT_KINDS, Fault, FaultSpecError,
                                 load_faults, parse_fault, parse_fault_option, parse_faults,
                                 read_scenario, sensor_faults)
from bench.lazy import lazy_names

__all__ = ["BYTE_KINDS", "DIRECTIONS", "FIRMWARE_KINDS", "Fault", "FaultSpecError", "FaultyTransport", "KINDS",
           "LINK", "LinkFaults", "ROLE_DIRECTIONS", "SENSOR_KINDS", "TRANSPORT_KINDS",
           "check_byte_faults", "link_faults", "load_faults", "parse_fault", "parse_fault_option",
           "parse_faults", "read_scenario", "sensor_faults", "transport_faults"]


# loaded when first asked for: the link's parameters and its wrapper (which pulls in the
# transports) serve transport faults only, which a run at `sil` cannot have
_LAZY = {"FaultyTransport": "injector", "LinkFaults": "link", "check_byte_faults": "link",
         "link_faults": "link", "transport_faults": "link"}


__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())
