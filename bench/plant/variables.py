"""The plant's variable table, read from the built FMU's model description: the one place the
bench reads parameter names, defaults, types and units from (plant_fmu/variables.py generates
that description; it is not needed, nor packaged, at run time).

    plant_variables(fmi=3, path=None) -> {name: Variable}     (cached per file and mtime)
    parameter_defaults(...) -> {name: float | bool};  parameter_names(...) -> frozenset
    lookup(variables, name, causality=None) -> Variable        (UnknownVariableError + close names)
    describe(fmu) -> Description     (what a Plant needs of the model description: version, guid,
                                      model identifier, variables)

Reading modelDescription.xml through fmpy costs ~30 ms a process (lxml and the parse), paid by
every `bench run` before any work. So what is read is kept on disk beside a .fmu file
(`.NAME.fmu.variables.json`, written on first use where the folder is writable, atomically) under
the file's version key (file_version: path, mtime, size): a rebuilt FMU has another key, and its
description is read again. A cache that is missing, unreadable or of another key is ignored.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from types import MappingProxyType, SimpleNamespace
from typing import Mapping, NamedTuple

import numpy as np

from bench.plant.errors import BadValueError, UnknownVariableError
from bench.plant.locate import default_fmu_path
from bench.values import ValueTextError, parse_number

_KIND_OF_TYPE = {
    "Float64": "real", "Real": "real",
    "Boolean": "bool",
    "Int32": "int", "Integer": "int", "Enumeration": "int",
}
_TRUE, _FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


@dataclass(frozen=True)
class Variable:
    """One FMU variable as the model description declares it."""

    name: str
    vr: int
    type: str  # as declared: Float64/Real, Boolean, Int32/Integer, ...
    kind: str  # "real" | "bool" | "int" | "other"
    causality: str
    variability: str
    unit: str | None
    start: str | None
    description: str | None
    min: str | None
    max: str | None

    def convert(self, value) -> float | bool | int:
        """``value`` as this variable's Python type; BadValueError for an unusable value.
        Text is parsed strictly (bench.values): no `1_0`, no full-width digits."""
        what = f"{self.causality} {self.name!r} ({self.type})"
        if self.kind == "real":  # NaN/Inf pass: refusing them is the FMU's job (and tested)
            if isinstance(value, str):
                return self._number(value, what)
            try:
                return float(value)
            except (TypeError, ValueError):
                raise BadValueError(f"{what}: {value!r} is not a number") from None
        if self.kind == "bool":
            if isinstance(value, str):
                low = value.strip().lower()
                if low in _TRUE or low in _FALSE:
                    return low in _TRUE
                raise BadValueError(f"{what}: {value!r} is not a Boolean (use true/false or 1/0)")
            if isinstance(value, (bool, np.bool_)):
                return bool(value)
            try:
                f = float(value)
            except (TypeError, ValueError):
                raise BadValueError(f"{what}: {value!r} is not a Boolean") from None
            if f not in (0.0, 1.0):
                raise BadValueError(f"{what}: {value!r} is not a Boolean (use 0 or 1)")
            return f == 1.0
        if self.kind == "int":
            f = self._number(value, what) if isinstance(value, str) else value
            try:
                f = float(f)
            except (TypeError, ValueError):
                raise BadValueError(f"{what}: {value!r} is not an integer") from None
            if not math.isfinite(f) or f != int(f):
                raise BadValueError(f"{what}: {value!r} is not an integer")
            return int(f)
        raise BadValueError(f"{what}: variables of type {self.type} are not supported")

    @staticmethod
    def _number(text: str, what: str) -> float:
        try:
            return parse_number(text, what, allow_nonfinite=True)
        except ValueTextError as exc:
            raise BadValueError(str(exc)) from None

    def default(self) -> float | bool | int | None:
        """The start value as a Python value, or None if there is none."""
        if self.start is None or self.kind == "other":
            return None
        return self.convert(self.start)


def variables_of(model_description) -> dict[str, Variable]:
    """The variables of an fmpy model description, by name, in declaration order."""
    out = {}
    for v in model_description.modelVariables:
        unit = v.unit
        if unit is None and v.declaredType is not None:
            unit = getattr(v.declaredType, "unit", None)
        out[v.name] = Variable(
            name=v.name, vr=int(v.valueReference), type=v.type,
            kind=_KIND_OF_TYPE.get(v.type, "other"), causality=v.causality,
            variability=v.variability, unit=unit, start=v.start, description=v.description,
            min=v.min, max=v.max,
        )
    return out


class Description(NamedTuple):
    """What the bench uses of an FMU's model description. `coSimulation` (None for an FMU
    without co-simulation) and `guid` are named as fmpy names them; an instance takes no more
    than the guid and the model identifier (bench.plant.backends)."""

    fmiVersion: str
    guid: str
    coSimulation: SimpleNamespace | None     # .modelIdentifier
    variables: Mapping[str, Variable]


def describe(fmu: str | Path) -> Description:
    """The description of an FMU file or extracted directory, without instantiating it."""
    return _described(*file_version(fmu))


def described(path: str, mtime: int, size: int) -> Description:
    """describe() of an FMU version whose file_version() the caller has (no second stat)."""
    return _described(path, mtime, size)


def read_description(fmu: str | Path) -> Description:
    """The description read from the FMU itself (its modelDescription.xml, through fmpy)."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    co = md.coSimulation
    return Description(md.fmiVersion, md.guid,
                       None if co is None else SimpleNamespace(modelIdentifier=co.modelIdentifier),
                       MappingProxyType(variables_of(md)))


def read_variables(fmu: str | Path) -> dict[str, Variable]:
    """The variables of an FMU file or extracted directory, without instantiating it."""
    return dict(describe(fmu).variables)


_CACHE_FORMAT = 1
_FIELDS = ("name", "vr", "type", "causality", "variability", "unit", "start", "description",
           "min", "max")


def cache_path(fmu: str | Path) -> Path:
    """Where the description of the FMU file `fmu` is kept (beside it, hidden)."""
    fmu = Path(fmu)
    return fmu.with_name(f".{fmu.name}.variables.json")


@lru_cache(maxsize=8)
def _described(path: str, mtime: int, size: int) -> Description:
    """Once per FMU version and process; from the disk cache when it holds this version."""
    key = [path, mtime, size]
    cache = cache_path(path) if os.path.isfile(path) else None
    if cache is not None and (kept := _read_cache(cache, key)) is not None:
        return kept
    found = read_description(path)
    if cache is not None:
        _write_cache(cache, key, found)
    return found


def _read_cache(cache: Path, key: list) -> Description | None:
    """The cached description if `cache` holds one of version `key`, else None (never raises:
    a cache only saves work)."""
    try:
        data = json.loads(cache.read_text(encoding="utf-8"))
        if data.get("format") != _CACHE_FORMAT or data.get("key") != key:
            return None
        variables = {}
        for row in data["variables"]:
            v = dict(zip(_FIELDS, row, strict=True))
            variables[v["name"]] = Variable(kind=_KIND_OF_TYPE.get(v["type"], "other"), **v)
        co = data["modelIdentifier"]
        return Description(data["fmiVersion"], data["guid"],
                           None if co is None else SimpleNamespace(modelIdentifier=co),
                           MappingProxyType(variables))
    except (OSError, ValueError, TypeError, KeyError, AttributeError):
        return None


def _write_cache(cache: Path, key: list, found: Description) -> None:
    """Keep `found` beside the FMU, replaced atomically (readers see a whole file or none); a
    folder that is not writable just keeps no cache."""
    data = {"format": _CACHE_FORMAT, "key": key, "fmiVersion": found.fmiVersion,
            "guid": found.guid,
            "modelIdentifier": found.coSimulation and found.coSimulation.modelIdentifier,
            "variables": [[getattr(v, f) for f in _FIELDS] for v in found.variables.values()]}
    tmp = cache.with_name(f"{cache.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(json.dumps(data), encoding="utf-8")
        os.replace(tmp, cache)
    except OSError:
        try:
            tmp.unlink()
        except OSError:
            pass


def plant_variables(fmi: int = 3, path: str | Path | None = None) -> dict[str, Variable]:
    """The plant's variables (from `default_fmu_path(fmi, path)`; FmuNotFoundError if unbuilt)."""
    return read_variables(default_fmu_path(fmi, path))


def parameter_defaults(fmi: int = 3, path: str | Path | None = None) -> dict[str, float | bool]:
    """Every parameter's default (its start value), floats and bools (a new dict each call)."""
    return dict(_parameter_defaults(*file_version(default_fmu_path(fmi, path))))


def parameter_names(fmi: int = 3, path: str | Path | None = None) -> frozenset[str]:
    return frozenset(_parameter_defaults(*file_version(default_fmu_path(fmi, path))))


def file_version(fmu: str | Path) -> tuple[str, int, int]:
    """(resolved path, mtime ns, size) of an FMU file or folder: the key of what is cached about
    one version of it (variables, defaults, its model description and extraction)."""
    st = Path(fmu).stat()
    return str(Path(fmu).resolve()), st.st_mtime_ns, st.st_size


@lru_cache(maxsize=8)
def _parameter_defaults(path: str, mtime: int, size: int) -> Mapping[str, float | bool]:
    """Converted once per FMU version: a scenario's resolution asks for them a dozen times."""
    variables = _described(path, mtime, size).variables
    return MappingProxyType({n: v.default() for n, v in variables.items()
                             if v.causality in ("parameter", "structuralParameter")})


def lookup(variables: Mapping[str, Variable], name: str, causality: str | None = None) -> Variable:
    """The variable ``name`` (of ``causality`` if given); UnknownVariableError naming close ones."""
    var = variables.get(name)
    if var is None or (causality is not None and var.causality != causality):
        pool = (list(variables) if causality is None else
                [n for n, v in variables.items() if v.causality == causality])
        import difflib   # only for a suggestion in an error: not at every import
        close = difflib.get_close_matches(str(name), pool, n=5, cutoff=0.6)
        kind = causality or "variable"
        if var is not None:
            msg = f"{name!r} is a {var.causality}, not a {kind}"
        else:
            msg = f"the plant FMU has no {kind} {name!r}"
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise UnknownVariableError(f"{msg}{hint} (see `bench plant info`)")
    return var
