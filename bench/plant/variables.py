"""The plant's variable table, read from the built FMU's model description: the one place the
bench reads parameter names, defaults, types and units from (plant_fmu/variables.py generates
that description; it is not needed, nor packaged, at run time).

    plant_variables(fmi=3, path=None) -> {name: Variable}     (cached per file and mtime)
    parameter_defaults(...) -> {name: float | bool};  parameter_names(...) -> frozenset
    lookup(variables, name, causality=None) -> Variable        (UnknownVariableError + close names)
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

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


def read_variables(fmu: str | Path) -> dict[str, Variable]:
    """The variables of an FMU file or extracted directory, without instantiating it."""
    return dict(_cached(*file_version(fmu)))


@lru_cache(maxsize=8)
def _cached(path: str, _mtime: int, _size: int) -> Mapping[str, Variable]:
    from fmpy import read_model_description

    return variables_of(read_model_description(path))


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
    return MappingProxyType({n: v.default() for n, v in _cached(path, mtime, size).items()
                             if v.causality in ("parameter", "structuralParameter")})


def lookup(variables: Mapping[str, Variable], name: str, causality: str | None = None) -> Variable:
    """The variable ``name`` (of ``causality`` if given); UnknownVariableError naming close ones."""
    var = variables.get(name)
    if var is None or (causality is not None and var.causality != causality):
        pool = (list(variables) if causality is None else
                [n for n, v in variables.items() if v.causality == causality])
        close = difflib.get_close_matches(str(name), pool, n=5, cutoff=0.6)
        kind = causality or "variable"
        if var is not None:
            msg = f"{name!r} is a {var.causality}, not a {kind}"
        else:
            msg = f"the plant FMU has no {kind} {name!r}"
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise UnknownVariableError(f"{msg}{hint} (see `bench plant info`)")
    return var
