"""The uncertainty box: which plant parameters and start angles a campaign varies, how far, how.

    unc = load_uncertainty("table-7.1")          # built in, or a TOML file (docs/campaign.md)
    box = resolve_box(unc, scenario)             # each key's nominal (the scenario's value) and limits
    box.values(u)                                # a point from uniforms u in [0, 1), one per key

Keys are the `--set` keys the point is applied with (`plant.m1`, `start.theta1`), so a table row,
its override and its rerun command line name a value the same way.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from bench.errors import UserInputError

BUILTIN = "table-7.1"

# The groups Table 7.1 names, as the scenario keys they cover (plant_fmu/variables.py names).
GROUPS: dict[str, tuple[str, ...]] = {
    "masses": ("plant.m1", "plant.m2"),
    "centres_of_mass": ("plant.lc1", "plant.lc2"),
    "inertias": ("plant.I1", "plant.I2"),
    "friction": ("plant.Fc1", "plant.Fc2", "plant.fv1", "plant.fv2", "plant.Fs1", "plant.Fs2"),
    "start_angles": ("start.theta1", "start.theta2"),
}
START_KEYS = ("theta1", "theta2", "omega1", "omega2")
ANGLE_KEYS = ("start.theta1", "start.theta2")
DISTRIBUTIONS = ("uniform", "normal", "triangular")
TABLE_KEYS = ("relative", "absolute", "absolute_deg", "distribution", "sigma")

# ROBOT.md §8 / dissertation §7.3, Table 7.1 and eq 7.20/7.21: parameter x (1 +- uncertainty),
# uniform between the limits; the start angle +-5 deg about the pose at release ([start]).
TABLE_7_1 = """\
description = "dissertation Table 7.1: mass 2 %, COM position 15 %, inertia 15 %, friction 30 %, start angle 5 deg"

[masses]
relative = 0.02

[centres_of_mass]
relative = 0.15

[inertias]
relative = 0.15

[friction]
relative = 0.30

[start_angles]
absolute_deg = 5.0
"""


class UncertaintyError(UserInputError):
    """An uncertainty file (or box) that cannot be used; names the file and the table."""


@dataclass(frozen=True)
class Spread:
    """One key's spread as declared: relative (a fraction of the nominal) or absolute (SI)."""

    key: str
    kind: str                 # "relative" | "absolute"
    amount: float             # the half-width: a fraction, or SI units
    distribution: str = "uniform"
    sigma: float | None = None   # normal only, in the amount's unit; truncated at the limits
    table: str = ""           # the table that declared it (a group or the key's own)


@dataclass(frozen=True)
class Uncertainty:
    name: str                 # "table-7.1" or the file's path
    description: str
    spreads: tuple[Spread, ...]

    def keys(self) -> list[str]:
        return [s.key for s in self.spreads]


def _err(where: str, msg: str) -> UncertaintyError:
    return UncertaintyError(f"{where}: {msg}")


def _number(value, where: str, *, positive_ok_zero: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _err(where, f"must be a finite number, got {value!r}")
    if value < 0 or (value == 0 and not positive_ok_zero):
        raise _err(where, f"must be {'>= 0' if positive_ok_zero else '> 0'}, got {value!r}")
    return float(value)


def _target_keys(name: str, where: str) -> tuple[str, ...]:
    """The scenario keys a table's name stands for: a group, a plant parameter, a start key."""
    from bench.plant_params import known_parameters
    from bench.scenario.errors import suggest
    from bench.scenario.sections import POSE_PARAMETERS
    if name in GROUPS:
        return GROUPS[name]
    if name in START_KEYS:
        return (f"start.{name}",)
    if name in POSE_PARAMETERS:
        raise _err(where, f"the start pose is varied as {POSE_PARAMETERS[name]} (the scenario's "
                          f"[start]), not {name}")
    known = known_parameters()
    if name in known:
        return (f"plant.{name}",)
    raise _err(where, "unknown parameter or group" + suggest(name, [*GROUPS, *START_KEYS, *known])
               + f" (groups: {', '.join(GROUPS)}; a plant parameter by its FMU name, "
                 f"docs/plant_fmu.md; a start key: {', '.join(START_KEYS)})")


def _spreads_of(name: str, table, where: str) -> list[Spread]:
    if not isinstance(table, dict):
        raise _err(where, "must be a table ([NAME] with relative or absolute, and a distribution)")
    from bench.scenario.errors import suggest
    unknown = [k for k in table if k not in TABLE_KEYS]
    if unknown:
        raise _err(f"{where}.{unknown[0]}", "unknown key" + suggest(unknown[0], TABLE_KEYS)
                   + f"; keys are {', '.join(TABLE_KEYS)}")
    keys = _target_keys(name, where)
    given = [k for k in ("relative", "absolute", "absolute_deg") if k in table]
    if len(given) != 1:
        raise _err(where, "give one of relative (a fraction of the nominal value), absolute "
                          "(SI units) or absolute_deg (start angles)"
                   + (f", not {' and '.join(given)}" if given else ""))
    kind = given[0]
    amount = _number(table[kind], f"{where}.{kind}")
    if kind == "absolute_deg":
        if any(k not in ANGLE_KEYS for k in keys):
            raise _err(f"{where}.absolute_deg", "only for start angles (theta1, theta2, "
                                                "start_angles); use absolute in SI units")
        kind, amount = "absolute", math.radians(amount)
    dist = table.get("distribution", "uniform")
    if dist not in DISTRIBUTIONS:
        raise _err(f"{where}.distribution", f"{dist!r} is not one of {', '.join(DISTRIBUTIONS)}")
    sigma = None
    if dist == "normal":
        if "sigma" not in table:
            raise _err(f"{where}.sigma", "a normal distribution needs sigma (in the spread's "
                                         "unit: a fraction for relative, SI for absolute)")
        sigma = _number(table["sigma"], f"{where}.sigma", positive_ok_zero=False)
        if given[0] == "absolute_deg":
            sigma = math.radians(sigma)
    elif "sigma" in table:
        raise _err(f"{where}.sigma", f"only for distribution = \"normal\", not {dist!r}")
    return [Spread(k, kind, amount, dist, sigma, name) for k in keys]


def parse_uncertainty(tables: dict, name: str, description_default: str = "") -> Uncertainty:
    """Tables -> Uncertainty. A key's own table wins over its group's, wherever it is written."""
    by_key: dict[str, Spread] = {}
    own: set[str] = set()       # keys set by their own table (TOML allows no table twice)
    description = description_default
    for tname, table in tables.items():
        where = f"{name}: [{tname}]"
        if tname == "description":
            if not isinstance(table, str):
                raise _err(f"{name}: description", "must be text")
            description = table
            continue
        for spread in _spreads_of(tname, table, where):
            if spread.key in own:
                continue          # its own table already set it
            by_key[spread.key] = spread
            if tname not in GROUPS:
                own.add(spread.key)
    if not by_key:
        raise _err(name, "declares no spread: add a table such as [masses] relative = 0.02")
    return Uncertainty(name, description, tuple(by_key.values()))


def load_uncertainty(text: str) -> Uncertainty:
    """`table-7.1` (built in) or the path of an uncertainty TOML file."""
    from bench.textfiles import read_toml
    if text == BUILTIN:
        return parse_uncertainty(tomllib.loads(TABLE_7_1), BUILTIN)
    path = Path(text)
    if not path.is_file():
        raise UncertaintyError(f"--uncertainty {text}: neither {BUILTIN} nor an existing file")
    return parse_uncertainty(read_toml(path, "uncertainty file"), str(path))


@dataclass(frozen=True)
class Dimension:
    """One key of the box: its nominal value, limits and distribution (SI)."""

    key: str
    nominal: float
    low: float
    high: float
    distribution: str
    sigma: float | None       # SI, normal only

    @property
    def half(self) -> float:
        return 0.5 * (self.high - self.low)

    def value(self, u: float) -> float:
        """The value at quantile u in [0, 1) of this key's distribution (inverse CDF)."""
        if self.half == 0.0:
            return self.nominal
        if self.distribution == "uniform":
            return self.low + u * (self.high - self.low)
        if self.distribution == "triangular":   # symmetric, peak at the nominal value
            x = math.sqrt(2.0 * u) - 1.0 if u < 0.5 else 1.0 - math.sqrt(2.0 * (1.0 - u))
            return self.nominal + x * self.half
        from scipy.special import ndtr, ndtri      # normal, truncated at the limits
        a, b = ndtr((self.low - self.nominal) / self.sigma), ndtr((self.high - self.nominal) / self.sigma)
        return min(self.high, max(self.low, self.nominal + self.sigma * float(ndtri(a + u * (b - a)))))

    def at(self, x: float) -> float:
        """The value x spreads from the nominal (x in [-1, 1] is inside the box)."""
        return self.nominal + x * self.half

    def spreads_from_nominal(self, value: float) -> float:
        return 0.0 if self.half == 0.0 else (value - self.nominal) / self.half

    def to_json(self) -> dict:
        return {"key": self.key, "nominal": self.nominal, "low": self.low, "high": self.high,
                "distribution": self.distribution, "sigma": self.sigma}


@dataclass(frozen=True)
class Box:
    name: str
    dimensions: tuple[Dimension, ...]

    def keys(self) -> list[str]:
        return [d.key for d in self.dimensions]

    def varied(self) -> list[Dimension]:
        """The dimensions with a non-zero width (a relative spread of a zero value has none)."""
        return [d for d in self.dimensions if d.half > 0.0]

    def values(self, u) -> dict[str, float]:
        return {d.key: d.value(float(ui)) for d, ui in zip(self.dimensions, u)}

    def contains(self, values: dict[str, float]) -> bool:
        return all(d.low <= values[d.key] <= d.high for d in self.dimensions)


def nominal_values(scn) -> dict[str, float]:
    """Every key's value in the scenario: [plant] over the FMU defaults, and [start]."""
    from bench.plant import parameter_defaults
    plant = {**parameter_defaults(), **scn.plant_parameters}
    out = {f"plant.{k}": v for k, v in plant.items()}
    out.update({f"start.{k}": v for k, v in scn.start.items()})
    return out


def resolve_box(unc: Uncertainty, scn) -> Box:
    """The box about the scenario's values; a limit the plant would refuse is an error now."""
    from bench.scenario.sections import plant_value_error
    nominal = nominal_values(scn)
    dims = []
    for s in unc.spreads:
        value = nominal[s.key]
        if isinstance(value, bool):
            raise _err(f"{unc.name}: [{s.table}]", f"{s.key} is a switch (true/false); it has "
                                                   f"no spread")
        value = float(value)
        half = s.amount * abs(value) if s.kind == "relative" else s.amount
        dim = Dimension(s.key, value, value - half, value + half, s.distribution,
                        None if s.sigma is None else
                        (s.sigma * abs(value) if s.kind == "relative" else s.sigma))
        section, name = s.key.split(".", 1)
        fmu_name = name if section == "plant" else f"{name}_0"
        for which, limit in (("lower", dim.low), ("upper", dim.high)):
            if (why := plant_value_error(fmu_name, limit)):
                raise _err(f"{unc.name}: [{s.table}]", f"{s.key}: the box's {which} limit "
                                                       f"{limit:.6g} {why.split(',')[0]}")
        dims.append(dim)
    return Box(unc.name, tuple(dims))
