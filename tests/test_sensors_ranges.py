"""Sensor parameter ranges (issue 13): one table (bench/sensors/ranges.py), checked before any run.

A value out of physical sense (`lines_per_rev = 0`, `noise_lsb = nan`, `deg_per_bit = 0`, a
negative or 1e300 noise) is exit 2 with one line naming the key and its source, never a traceback
or an encoding error mid-run; and no accepted value breaks a frame's encoding.
"""

from __future__ import annotations

import copy
import math
import subprocess
import sys
from dataclasses import fields, is_dataclass
from pathlib import Path

import numpy as np
import pytest

from bench.cli import main
from bench.errors import UserInputError
from bench.sensors.suite import SensorSuite, SuiteParams

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "free-release.toml"
PLANT = {"theta1": 0.3, "theta2": -0.2, "imu1_fx": 0.5, "imu1_fy": 9.7, "imu1_wz": 0.4,
         "imu2_fx": -0.3, "imu2_fy": 9.6, "imu2_wz": -0.2, "motor_current": 1.2,
         "line_dist": 0.03, "gripper_pos": 0.97, "line_along": 0.9, "holding_b": 1.0}


RUN_MISTAKES = [
    ("sensors.encoder.lines_per_rev=0", "--set sensors.encoder.lines_per_rev: must be >= 1, got 0"),
    ("sensors.pot.noise_lsb=nan", "--set sensors.pot.noise_lsb: must be a finite number, got nan"),
    ("sensors.pot.deg_per_bit=0", "--set sensors.pot.deg_per_bit: must be > 0 deg, got 0"),
    ("sensors.pot.noise_lsb=-1", "--set sensors.pot.noise_lsb: must be >= 0 LSB, got -1"),
    ("sensors.pot.noise_lsb=1e300", "--set sensors.pot.noise_lsb: must be <= 1e6 LSB, got 1e+300"),
]


@pytest.mark.parametrize("item, message", RUN_MISTAKES, ids=[i for i, _ in RUN_MISTAKES])
def test_bench_run_refuses_a_sensor_value_out_of_range_before_the_run(tmp_path, item, message):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "bench", "run", str(SCENARIO), "--out", str(out),
                           "--set", item], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert proc.stderr.strip() == f"bench: error: {message}"
    assert not out.exists()  # refused before the run folder is made


def test_a_file_value_out_of_range_names_file_line_and_key(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text("[scenario]\nduration = 1\n\n[sensors.pot]\nhum_lsb = 1\nnoise_lsb = -1\n")
    assert main(["sensors", "check", str(path)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"bench: error: {path}:6: sensors.pot.noise_lsb: must be >= 0 LSB, got -1")
    # a rule between two values blames the one the scenario gave (pot.bits), not a default
    path.write_text("[sensors.pot]\nbits = 8\n")
    assert main(["sensors", "check", str(path)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"bench: error: {path}:2: sensors.pot.bits: zero_counts = 2048 is outside the register "
        "of bits = 8, [0, 255]")
    # ... and of two given, the --set one: the file's zero_counts was fine until bits changed
    path.write_text("[sensors.pot]\nnoise_lsb = 2\nzero_counts = 100\n")
    assert main(["sensors", "check", str(path), "--set", "sensors.pot.bits=6"]) == 2
    assert capsys.readouterr().err.strip() == (
        "bench: error: --set sensors.pot.bits: zero_counts = 100 is outside the register of "
        "bits = 6, [0, 63]")
    # a register wider than the wire's signal would fail its encoding mid-run
    assert main(["sensors", "check", str(SCENARIO), "--set", "sensors.ir.adc_bits=16"]) == 2
    assert capsys.readouterr().err.strip() == (
        "bench: error: --set sensors.ir.adc_bits: ir_adc register [0, 65535] exceeds the wire's "
        "[0, 4095]")


def _leaves(params, path=()):
    """(path, value) of every non-dataclass field of SuiteParams."""
    for f in fields(params):
        value = getattr(params, f.name)
        if is_dataclass(value):
            yield from _leaves(value, (*path, f.name))
        else:
            yield (*path, f.name), value


def _with(path, value) -> SuiteParams:
    params = SuiteParams()
    obj = params
    for part in path[:-1]:
        obj = getattr(obj, part)
    setattr(obj, path[-1], value)
    return params


def _rng(path):
    from bench.sensors.ranges import RANGES

    obj = SuiteParams()
    for part in path[:-1]:
        obj = getattr(obj, part)
    return RANGES[type(obj).__name__].get(path[-1])


LEAVES = [p for p, v in _leaves(SuiteParams()) if not isinstance(v, bool)]


def test_every_sensor_parameter_has_a_range_and_the_defaults_pass():
    missing = [".".join(p) for p in LEAVES if _rng(p) is None]
    assert not missing, f"no range in bench/sensors/ranges.py for {missing}"
    SensorSuite(SuiteParams())  # the defaults are accepted


def _outside(rng, like):
    """Values just outside the range (and the non-finite ones), as the field's type."""
    out = [math.nan, math.inf, -math.inf]
    if rng.choices is not None:
        out += [max(rng.choices) + 1, min(rng.choices) - 1]
    if rng.low is not None:
        out.append(rng.low if rng.low_open else
                   rng.low - (1 if rng.integer else max(abs(rng.low) * 1e-9, 1e-12)))
    if rng.high is not None:
        out.append(rng.high + (1 if rng.integer else max(abs(rng.high) * 1e-9, 1e-12)))
    if rng.integer:
        out.append((rng.low or 0) + 1.5)
    if isinstance(like, tuple):  # one element of a vector or matrix
        return [_set_first(like, v) for v in out]
    return out


def _set_first(like, v):
    arr = np.array(like, dtype=float)
    arr.flat[0] = v
    return tuple(map(tuple, arr)) if arr.ndim == 2 else tuple(arr)


@pytest.mark.parametrize("path", LEAVES, ids=[".".join(p) for p in LEAVES])
def test_a_value_outside_its_range_is_refused_naming_its_path(path):
    from bench.sensors.ranges import SensorParamError

    like = dict(_leaves(SuiteParams()))[path]
    for value in _outside(_rng(path), like):
        with pytest.raises(SensorParamError) as info:
            SensorSuite(_with(path, value))
        assert info.value.path == path, (value, str(info.value))
        assert isinstance(info.value, UserInputError)


def _bounds(rng, like):
    vals = list(rng.choices or ())
    vals += [v for v in (rng.low, rng.high) if v is not None and not (v == rng.low and rng.low_open)]
    if rng.integer:
        vals = [int(v) for v in vals]
    return [_set_first(like, v) for v in vals] if isinstance(like, tuple) else vals


REFUSED: list = []


@pytest.mark.parametrize("path", LEAVES, ids=[".".join(p) for p in LEAVES])
def test_no_accepted_value_breaks_the_encoding(path):
    """Each parameter at its bounds (the others at their defaults): the suite either refuses it
    by a rule between values, or gives frames that encode on the wire, faults active or not."""
    from protocols import codec

    from bench.faults import parse_faults
    from bench.sensors.ranges import SensorParamError

    like = dict(_leaves(SuiteParams()))[path]
    faults = parse_faults([{"kind": "noise_scale", "target": "imu1", "factor": 1e6, "start": 0.5},
                           {"kind": "spike", "target": "pot", "magnitude": 1e9, "start": 0.5}])
    rng = _rng(path)
    for value in _bounds(rng, like):
        for v in np.ravel(value) if isinstance(like, tuple) else [value]:
            assert rng.problem(v) is None, (v, rng.problem(v))  # a bound is in the range
        try:
            suite = SensorSuite(_with(path, copy.deepcopy(value)), seed=3, faults=faults)
        except SensorParamError as exc:  # a rule between values, or the wire's width
            REFUSED.append((path, value, exc.reason))
            continue
        for t in (0.0, 0.6):
            frame = suite.sample(PLANT, t)
            codec.encode("sensors", {**frame, "bench_time_us": int(t * 1e6), "seq": 1})



@pytest.mark.parametrize("path, ok, bad", [
    (("pot", "zero_counts"), 4095, 4096),                  # the 12-bit register's top
    (("current", "adc_mid_v"), 3.3, 3.31),                 # at most adc_vref
    (("ir", "align_full_below"), 0.599, 0.6),              # strictly below align_lost_at
    (("encoder", "gear_ratio"), 1 / 2000, 0.99 / 2000),    # 2000 counts/rev × gear >= 1
    (("vibration", "axis_link"), (0.0, 0.0, 1e-3), (0.0, 0.0, 0.0)),
])
def test_rules_between_values_hold_at_their_boundaries(path, ok, bad):
    from bench.sensors.ranges import SensorParamError

    SensorSuite(_with(path, ok))
    with pytest.raises(SensorParamError) as info:
        SensorSuite(_with(path, bad))
    assert info.value.path == path and path in info.value.involved


@pytest.mark.parametrize("rng, bad", [
    ({"low": 0.0, "low_open": True}, 0.0), ({"low": 0.0}, -1e-12), ({"high": 1.0}, 1.0 + 1e-12),
    ({"low": -1.0, "high": 1.0}, math.nan), ({"low": -1.0, "high": 1.0}, math.inf)])
def test_every_element_of_a_vector_is_checked_as_one_number_would_be(rng, bad):
    """A vector parameter (checked whole when every element is in range) is refused at its first
    element outside the range, as that element alone would be (Range.problem's reason)."""
    from bench.sensors.ranges import Range, SensorParamError, _check_array

    r = Range(**rng)
    inside = 0.5 if r.high is not None or r.low is None else r.low + 0.5
    _check_array((inside, inside, inside), (0.0, 0.0, 0.0), r, ("v",))    # all in range: quiet
    for at in range(3):
        value = [inside] * 3
        value[at] = bad
        with pytest.raises(SensorParamError) as info:
            _check_array(tuple(value), (0.0, 0.0, 0.0), r, ("v",))
        assert str(info.value) == f"v: each element {r.problem(bad)}"
