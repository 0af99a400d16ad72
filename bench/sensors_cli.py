"""`bench sensors ...`: the sensor scales (counts <-> SI) and a scenario's sensor/fault check."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from bench.console import add_verbosity
from bench.errors import UserError
from bench.scenario.args import add_override_arguments, scenario_from_args


def register(subparsers) -> None:
    from bench.files import output_arg
    p = subparsers.add_parser(
        "sensors", help="sensor models: scales and scenario checks",
        description="The bench's sensor models (docs/sensors.md) and fault tables (docs/faults.md).")
    sub = p.add_subparsers(dest="sensors_command", metavar="ACTION")
    sub.required = True

    scales = sub.add_parser(
        "scales", help="list every sensor signal's raw-count scale",
        description="List each sensor-frame signal: SI unit, SI per count, the count at the SI "
                    "zero, the register range and the SI range it covers (after the scenario's "
                    "[sensors] overrides, if given).")
    _add_scenario_option(scales)
    scales.add_argument("--json", action="store_true", help="print JSON instead of a table")
    add_verbosity(scales)
    scales.set_defaults(func=cmd_scales)

    cal = sub.add_parser(
        "calibrate", help="run the thesis's IMU calibrations on the simulated IMUs",
        description="Six-pose accelerometer calibration (12 parameters) and the gyro "
                    "bias-vs-temperature fit (thesis §5.1.1), run on the bench's IMU models "
                    "through their raw counts; writes the parameters the firmware applies "
                    "(SI: accel M, bias, correction M^-1; gyro bias at 0 °C and slope per °C) "
                    "and, for checking, the models' true values.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    _add_scenario_option(cal)
    cal.add_argument("--seed", type=int, default=0, help="noise seed")
    cal.add_argument("--accel-seconds", type=float, default=60.0, metavar="S",
                     help="logging time per static pose")
    cal.add_argument("--gyro-seconds", type=float, default=600.0, metavar="S",
                     help="logging time of the heating run")
    cal.add_argument("--out", type=output_arg("--out"), metavar="JSON", help="write here (default: stdout)")
    add_verbosity(cal)
    cal.set_defaults(func=cmd_calibrate)

    check = sub.add_parser(
        "check", help="validate a scenario and list its [sensors] overrides and [[faults]]",
        description="Read and check a whole scenario (docs/scenarios.md): its [sensors] "
                    "overrides and [[faults]] and every other section; print the sensor "
                    "overrides and faults it declares. Exit 2 with file, line, key and reason "
                    "on any mistake (a misspelt table such as [[faluts]] included).")
    check.add_argument("scenario", type=Path, metavar="TOML", help="the scenario file")
    add_override_arguments(check)
    check.add_argument("--json", action="store_true", help="print the parsed faults as JSON")
    add_verbosity(check)
    check.set_defaults(func=cmd_check)


def _add_scenario_option(parser) -> None:
    """The --scenario option of the actions that apply a scenario's [sensors] table."""
    parser.add_argument("--scenario", type=Path, metavar="TOML",
                        help="apply this scenario's [sensors] table first (the whole scenario "
                             "is checked)")


def _scenario(path: Path | None, args=None):
    """The checked Scenario (bench.scenario: errors name file, line and key), or None."""
    if path is None:
        return None
    return scenario_from_args(path, args)


def _params(scn):
    from bench.sensors.suite import SuiteParams, override

    params = SuiteParams()
    if scn is not None:
        override(params, scn.sensors)  # already checked by the Scenario
    return params


def _suite(params):
    from bench.sensors.suite import SensorSuite

    return SensorSuite(params=params)


def cmd_scales(args) -> int:
    suite = _suite(_params(_scenario(args.scenario)))
    rows = []
    for name, sc in suite.scales.items():
        lo, hi = sc.si_range
        rows.append({"signal": name, "unit": sc.unit, "lsb": sc.lsb, "zero_counts": sc.zero,
                     "si_at_zero": sc.si_zero, "counts_min": sc.lo, "counts_max": sc.hi,
                     "si_min": lo, "si_max": hi, "wraps": sc.wrap})
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"{'signal':<18} {'unit':<6} {'SI per count':>13} {'zero':>6} {'counts':>24} "
          f"{'SI range':>26}")
    for r in rows:
        print(f"{r['signal']:<18} {r['unit']:<6} {r['lsb']:>13.6g} {r['zero_counts']:>6} "
              f"{'[' + str(r['counts_min']) + ', ' + str(r['counts_max']) + ']':>24} "
              f"{'[%.5g, %.5g]' % (r['si_min'], r['si_max']):>26}{' wraps' if r['wraps'] else ''}")
    return 0


def cmd_check(args) -> int:
    scn = _scenario(args.scenario, args)
    faults = scn.faults
    if args.json:
        print(json.dumps([{"index": f.index, "kind": f.kind, "target": f.target,
                           "start": f.start, "duration": None if math.isinf(f.duration)
                           else f.duration, **f.params} for f in faults], indent=2))
        return 0
    print(f"{args.scenario}: [sensors] overrides {len(scn.sensors)} group(s); "
          f"{len(faults)} fault(s)")
    for f in faults:
        end = "end" if math.isinf(f.end) else f"{f.end:g} s"
        extra = ", ".join(f"{k}={v}" for k, v in f.params.items())
        print(f"  [{f.index}] {f.layer:<9} {f.kind:<17} {f.target:<12} "
              f"{f.start:g} s .. {end}  {extra}")
    return 0


def cmd_calibrate(args) -> int:
    import numpy as np

    from bench.sensors.calibration import simulate_calibration

    if not (args.accel_seconds > 0 and args.gyro_seconds > 0):
        raise UserError("--accel-seconds and --gyro-seconds must be > 0")
    if args.out is not None:  # before the work, and never over the scenario it read
        from bench.files import check_output_file

        check_output_file(args.out, flag="--out", inputs=[args.scenario])
    from bench.sensors.imu import Imu

    params = _params(_scenario(args.scenario))
    out = {"units": {"accel": "m/s^2", "gyro_bias_0c": "rad/s", "gyro_slope": "rad/s/degC"},
           "seed": args.seed}
    for k, name in enumerate(("imu1", "imu2")):
        print(f"calibrating {name} ...", file=sys.stderr)
        imu = Imu(name, getattr(params, name), params.vibration,
                  seed=np.random.SeedSequence([args.seed, k]))
        cal = simulate_calibration(imu, args.accel_seconds, args.gyro_seconds)
        cal["truth"] = {"accel_matrix": np.asarray(imu.p.accel.matrix).tolist(),
                        "accel_bias": list(imu.p.accel.bias),
                        "gyro_bias_0c": np.radians(imu.p.gyro.bias_0c_dps).tolist(),
                        "gyro_slope": np.radians(imu.p.gyro.bias_slope_dps_per_c).tolist()}
        out[imu.name] = cal
    text = json.dumps(out, indent=2)
    if args.out is None:
        print(text)
    else:
        from bench.files import write_text

        try:
            write_text(args.out, text + "\n")
        except OSError as exc:
            raise UserError(f"{args.out}: cannot write: {exc.strerror}") from None
        print(f"wrote {args.out}", file=sys.stderr)
    return 0
