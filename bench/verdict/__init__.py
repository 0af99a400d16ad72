"""Measurements with limits, and the verdict they decide (the way OpenHTF declares them).

A scenario's `[[measurements]]` tables become `Measurement`s; each names what it is computed from
(`max(plant.F_orthogonal)`, `first_time(plant.caught)`, `rise_time(plant.theta2)`, ...), a unit and
limits. `evaluate(measurements, record)` gives `MeasuredValue`s, each with its margin (signed
distance to its nearest limit); `Verdict` holds them with the run's reason, and writes
`verdict.json` and `junit.xml`.
"""

from bench.verdict.measurements import Measurement, MeasuredValue, MeasurementError, evaluate, parse_measurement
from bench.verdict.metrics import METRICS, ChannelSource
from bench.verdict.report import Verdict, write_junit, summary_lines

__all__ = ["Measurement", "MeasuredValue", "MeasurementError", "evaluate", "parse_measurement",
           "METRICS", "ChannelSource", "Verdict", "write_junit", "summary_lines"]
