"""The accepted range of every sensor parameter: the one table, as plant_fmu/variables.py is the
plant's.

Each model checks its own parameters against it when it is built (so SensorSuite, a scenario's
[sensors] table, `--set sensors.*`, `bench sensors check|scales|calibrate` and Python callers
all meet the same rules, before any run), and docs/scenarios.md's sensor table is generated from
it. A value outside its range is a `SensorParamError` naming the parameter's path
(`pot.noise_lsb`) and the reason; the scenario adds the file and line, or the --set flag.

The bounds are physical sense, kept generous: counts per revolution and register widths are whole
numbers ≥ 1, resolutions, references and time constants > 0, noise levels ≥ 0. Every bound is
finite and far inside a double, so that no accepted value can divide by zero, produce a NaN or
drive a count past the register (the counts saturate or wrap in float before they become
integers): a noise σ of 1e6 LSB already spans a 16-bit register fifteen times over.
"""

from __future__ import annotations

import functools
import math
import threading
from contextlib import contextmanager
from dataclasses import dataclass, fields, is_dataclass

import numpy as np

from bench.errors import UserInputError
from bench.sensors.registers import ACCEL_MG_PER_LSB, GYRO_MDPS_PER_LSB, MAG_LSB_PER_GAUSS


class SensorParamError(UserInputError):
    """A sensor parameter out of its range; `path` is its place in SuiteParams, `reason` why,
    `involved` the paths of every parameter a broken rule reads (the path alone for a range)."""

    def __init__(self, path: tuple[str, ...], reason: str, involved: tuple = ()):
        super().__init__(f"{'.'.join(path)}: {reason}")
        self.path, self.reason, self.involved = path, reason, involved or (path,)


@dataclass(frozen=True)
class Range:
    """Accepted values of one parameter (each element of a vector or matrix parameter)."""

    low: float | None = None
    high: float | None = None
    unit: str = ""
    low_open: bool = False  # (low, high] instead of [low, high]
    integer: bool = False
    choices: tuple | None = None
    note: str = ""  # a rule beyond the bounds, for the docs

    def problem(self, value) -> str | None:
        """Why `value` is not accepted, or None."""
        if self.choices is not None:
            if isinstance(value, bool) or value not in self.choices:
                return f"must be one of {', '.join(map(str, self.choices))}, got {value!r}"
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            return f"must be a number, got {value!r}"
        if not math.isfinite(value):
            return f"must be a finite number, got {value!r}"
        if self.integer and not isinstance(value, (int, np.integer)):
            return f"must be a whole number, got {value!r}"
        unit = f" {self.unit}" if self.unit else ""
        if self.low is not None and (value <= self.low if self.low_open else value < self.low):
            return f"must be {'>' if self.low_open else '>='} {_num(self.low)}{unit}, got {value!r}"
        if self.high is not None and value > self.high:
            return f"must be <= {_num(self.high)}{unit}, got {value!r}"
        return None

    def text(self) -> str:
        """The accepted values as docs/scenarios.md shows them."""
        if self.choices is not None:
            text = " \\| ".join(f"`{c}`" for c in self.choices)
        else:
            lo = "−∞" if self.low is None else _num(self.low)
            hi = "∞" if self.high is None else _num(self.high)
            kind = "whole number in " if self.integer else ""
            text = f"{kind}{'(' if self.low_open else '['}{lo}, {hi}{']' if hi != '∞' else ')'}"
        return f"{text}, {self.note}" if self.note else text


def _num(v: float) -> str:
    """1e6, not 1e+06."""
    return f"{v:g}".replace("e+0", "e").replace("e+", "e").replace("e-0", "e-")


def _pos(high, unit="") -> Range:
    return Range(0.0, high, unit, low_open=True)


def _bits(low: int = 1) -> Range:
    """A register width: within an int64 here; SensorSuite holds it to the wire's raw range."""
    return Range(low, 63, "bits", integer=True,
                 note="and within the wire's range (protocols/brachiator.dbc)")


NOISE_LSB = Range(0.0, 1e6, "LSB")
FREQUENCY = Range(0.0, 1e6, "Hz")
SIGN = Range(choices=(1, -1))


# Params dataclass name -> {field: Range}; by name, since the models import this module.
RANGES: dict[str, dict[str, Range]] = {
    "GyroParams": {
        "full_scale_dps": Range(choices=tuple(GYRO_MDPS_PER_LSB)),
        "noise_density_dps": Range(0.0, 1e3, "dps/√Hz"),
        "bandwidth_hz": FREQUENCY,
        "bias_0c_dps": Range(-1e4, 1e4, "dps"),
        "bias_slope_dps_per_c": Range(-1e3, 1e3, "dps/°C"),
    },
    "AccelParams": {
        "full_scale_g": Range(choices=tuple(ACCEL_MG_PER_LSB)),
        "noise_density_ug": Range(0.0, 1e7, "µg/√Hz"),
        "bandwidth_hz": FREQUENCY,
        "matrix": Range(-1e3, 1e3),
        "bias": Range(-1e4, 1e4, "m/s²"),
    },
    "MagParams": {
        "full_scale_gauss": Range(choices=tuple(MAG_LSB_PER_GAUSS)),
        "field_ut": Range(0.0, 1e4, "µT"),
        "inclination_deg": Range(-90.0, 90.0, "deg"),
        "line_azimuth_deg": Range(-360.0, 360.0, "deg"),
        "hard_iron_ut": Range(-1e4, 1e4, "µT"),
        "soft_iron": Range(-1e3, 1e3),
        "noise_ut": Range(0.0, 1e4, "µT"),
    },
    "TempParams": {
        # above absolute zero; the top takes the plant's T_ambient range, (0, 1e4] K
        "ambient_c": Range(-273.15, 1e4, "°C", low_open=True),
        "warmup_c": Range(-1e3, 1e3, "°C"),
        "warmup_tau_s": _pos(1e9, "s"),  # divides the time
        "offset_c": Range(-1e3, 1e3, "°C"),
        "noise_c": Range(0.0, 1e3, "°C"),
    },
    "ImuParams": {
        "link": Range(choices=(1, 2)),
        "mount_rpy_deg": Range(-360.0, 360.0, "deg"),
        "mount_damping": Range(0.0, 100.0),
    },
    "ServoVibrationParams": {
        "omega_rad_s": Range(0.0, 1e6, "rad/s"),
        "level": Range(0.0, 1e6, "m/s²"),
        "axis_link": Range(-1e3, 1e3, note="not all zero"),
        "phase_rad": Range(-1e3, 1e3, "rad"),
        "hold_threshold": Range(0.0, 1.0),  # a gripper_pos
    },
    "EncoderParams": {
        "lines_per_rev": Range(1, 10**7, integer=True),
        "decoding": Range(choices=(1, 2, 4)),
        "gear_ratio": Range(0.0, 1e4, low_open=True,
                            note="lines_per_rev × decoding × gear_ratio ≥ 1 count per revolution"),
        "sign": SIGN,
        "zero_angle": Range(-1e3, 1e3, "rad"),
        "bits": _bits(2),  # signed
    },
    "PotParams": {
        "bits": _bits(),
        "deg_per_bit": _pos(360.0, "deg"),
        "zero_counts": Range(0, None, integer=True, note="within the register: < 2^bits"),
        "sign": SIGN,
        "noise_lsb": NOISE_LSB,
        "hum_lsb": NOISE_LSB,
        "hum_hz": FREQUENCY,
    },
    "IrParams": {
        "beam_height": Range(-10.0, 10.0, "m"),
        "beam_width": _pos(10.0, "m"),  # divides the overlap
        "conductor_diameter": _pos(10.0, "m"),
        "v_clear": Range(-1e3, 1e3, "V"),
        "v_blocked": Range(-1e3, 1e3, "V"),
        "align_full_below": Range(0.0, 1.0, note="below align_lost_at"),  # gripper_pos values
        "align_lost_at": Range(0.0, 1.0),
        "noise_v": Range(0.0, 1e3, "V"),
        "flicker_v": Range(0.0, 1e3, "V"),
        "flicker_hz": FREQUENCY,
        "adc_vref": _pos(1e3, "V"),
        "adc_bits": _bits(),
        "obstacle_x": Range(-1e3, 1e3, "m"),  # the plant's obstacle_* ranges
        "obstacle_length": Range(0.0, 1e3, "m"),
        "obstacle_height": Range(0.0, 1e3, "m"),
    },
    "CurrentMonitorParams": {
        "amps_full_scale": _pos(1e4, "A"),
        "volts_full_scale": _pos(1e3, "V"),
        "adc_mid_v": Range(0.0, 1e3, "V", note="at most adc_vref"),
        "adc_gain": _pos(1e3),
        "adc_vref": _pos(1e3, "V"),
        "adc_bits": _bits(),
        "noise_lsb": NOISE_LSB,
    },
}


# Rules between one dataclass's fields: class name -> [(fields it reads, the first blamed; test;
# reason)]. A reason names its fields, since a scenario blames the one of them the user gave.
RULES = {
    "EncoderParams": [(("gear_ratio", "lines_per_rev", "decoding"),
                       lambda p: p.counts_per_rev >= 1,
                       lambda p: f"lines_per_rev × decoding × gear_ratio = "
                                 f"{p.counts_per_rev:g} counts per revolution; must be >= 1")],
    "PotParams": [(("zero_counts", "bits"), lambda p: p.zero_counts < 1 << p.bits,
                   lambda p: f"zero_counts = {p.zero_counts!r} is outside the register of "
                             f"bits = {p.bits!r}, [0, {(1 << p.bits) - 1}]")],
    "IrParams": [(("align_full_below", "align_lost_at"),
                  lambda p: p.align_full_below < p.align_lost_at,
                  lambda p: f"align_full_below = {p.align_full_below!r} must be below "
                            f"align_lost_at = {p.align_lost_at!r}")],
    "CurrentMonitorParams": [(("adc_mid_v", "adc_vref"), lambda p: p.adc_mid_v <= p.adc_vref,
                              lambda p: f"adc_mid_v = {p.adc_mid_v!r} V must be at most "
                                        f"adc_vref = {p.adc_vref!r} V")],
    "ServoVibrationParams": [(("axis_link",), lambda p: np.any(np.asarray(p.axis_link) != 0),
                              lambda p: "axis_link must not be the zero vector")],
}


_scope = threading.local()   # ids of params checked by an enclosing checked_within()


@contextmanager
def checked_within(params, checked: bool = False):
    """check(params) (unless the caller `checked` these values already), then check() of it or
    of any part of it is a no-op until the block ends: a suite's models are built from the
    parts the suite has just checked whole."""
    if not checked:
        check(params)
    ids, todo = set(), [params]
    while todo:
        obj = todo.pop()
        ids.add(id(obj))
        todo += [v for name, *_ in _plan(type(obj)) if _is_params(v := getattr(obj, name))]
    outer = getattr(_scope, "ids", None)
    _scope.ids = ids | outer if outer else ids
    try:
        yield
    finally:
        _scope.ids = outer


def check(params, path: tuple[str, ...] = ()) -> None:
    """Raise SensorParamError for the first parameter of `params` (a params dataclass, nested
    ones included) outside its range, or breaking a rule between its fields."""
    ids = getattr(_scope, "ids", None)
    if ids and id(params) in ids:
        return
    for name, like, rng in _plan(type(params)):
        value = getattr(params, name)
        if _is_params(value):
            check(value, (*path, name))
            continue
        if isinstance(like, bool):
            if not isinstance(value, (bool, np.bool_)):
                raise SensorParamError((*path, name), f"must be true or false, got {value!r}")
            continue
        if rng is None:
            raise SensorParamError((*path, name), "has no declared range (bench/sensors/ranges.py)")
        if isinstance(like, tuple):
            _check_array(value, like, rng, (*path, name))
        elif (reason := rng.problem(value)):
            raise SensorParamError((*path, name), reason)
    for names, ok, reason in RULES.get(type(params).__name__, ()):
        if not ok(params):
            raise SensorParamError((*path, names[0]), reason(params),
                                   tuple((*path, n) for n in names))


@functools.cache
def _plan(cls) -> tuple:
    """(field name, its default, its Range or None) of a params class, in field order: what
    check() reads of every instance (the default tells a flag and an array from a number)."""
    ranges, default = RANGES.get(cls.__name__, {}), cls()
    return tuple((f.name, getattr(default, f.name), ranges.get(f.name)) for f in fields(cls))


def _is_params(value) -> bool:
    return hasattr(type(value), "__dataclass_fields__")     # (dataclasses.is_dataclass of an instance)


def _check_array(value, like: tuple, rng: Range, where: tuple[str, ...]) -> None:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != np.shape(like):
        shape = "×".join(map(str, np.shape(like)))
        raise SensorParamError(where, f"must be {shape} numbers, got {value!r}")
    if rng.choices is None and not rng.integer and _all_within(arr.ravel(), rng):
        return      # (every element in range: the loop below only finds the first that is not)
    for v in arr.ravel():
        if (reason := rng.problem(float(v))):
            raise SensorParamError(where, f"each element {reason}")


def _all_within(a: np.ndarray, rng: Range) -> bool:
    """Every element of `a` finite and within rng's bounds (Range.problem of each is None)."""
    ok = np.isfinite(a)
    if rng.low is not None:
        ok &= a > rng.low if rng.low_open else a >= rng.low
    if rng.high is not None:
        ok &= a <= rng.high
    return bool(ok.all())


def doc_rows(suite) -> list[tuple[str, str, str, str]]:
    """(parameter path, default, unit, accepted) for every field of `suite` (a SuiteParams), for
    the docs; parts of the same kind (imu1, imu2) share rows: `imu{1,2}.gyro.noise_density_dps`."""
    groups: dict[type, list[str]] = {}
    for f in fields(suite):
        groups.setdefault(type(getattr(suite, f.name)), []).append(f.name)
    rows = []
    for names in groups.values():
        head = names[0]
        if len(names) > 1:  # imu1, imu2 -> imu{1,2}
            head = f"{head[:-1]}{{{','.join(n[-1] for n in names)}}}"
        rows.extend(_rows([getattr(suite, n) for n in names], (head,)))
    return rows


def _rows(values: list, path: tuple[str, ...]) -> list[tuple[str, str, str, str]]:
    first = values[0]
    out = []
    for f in fields(first):
        here = [getattr(v, f.name) for v in values]
        where = (*path, f.name)
        if is_dataclass(here[0]):
            out.extend(_rows(here, where))
            continue
        rng = RANGES.get(type(first).__name__, {}).get(f.name)
        shown = list(dict.fromkeys(_show(v) for v in here))  # imu1's link 1, imu2's link 2
        accepted = ("true \\| false" if isinstance(here[0], bool)
                    else "each " + rng.text() if isinstance(here[0], tuple) else rng.text())
        out.append((f"`{'.'.join(where)}`", ", ".join(shown), rng.unit if rng else "", accepted))
    return out


def _show(value) -> str:
    if isinstance(value, bool):
        return "`true`" if value else "`false`"
    if isinstance(value, tuple):
        return "`" + str(np.asarray(value).tolist()).replace(" ", "") + "`"
    return f"`{value:g}`" if isinstance(value, float) else f"`{value}`"
