"""Parameter files: FMU parameter name -> value, the way identified parameters flow back to the plant.

`bench sysid ...` writes them; `bench plant swing --params FILE` (and every later runner) loads them.

Format (TOML or JSON, chosen by suffix; see docs/CONTRACTS.md "Parameter files")::

    # bench sysid pendulum-release, 2026-12-12
    [parameters]          # FMU parameter names (SI units) -> values
    Fc1 = 0.105
    fv1 = 0.05
    [uncertainty]         # optional: one standard error per parameter
    Fc1 = 0.002
    [meta]                # optional, free-form strings / numbers
    source = "bench sysid pendulum-release --log release.csv"

JSON holds the same tables as objects. A flat table of name = value is read as [parameters].
Files are read through bench.textfiles (size bounded, UTF-8, no absurd nesting or integers), so
a bad file is one line naming it (exit 2), never a traceback.
"""

from __future__ import annotations

import json
import math
import re
from functools import cache
from pathlib import Path

from bench.errors import UserInputError
from bench.files import dumps_json, write_text
from bench.textfiles import key_line, parse_json, parse_toml, read_text

SUFFIXES = (".toml", ".json")


class ParameterFileError(UserInputError):
    """A parameter file that cannot be used, worded for the user (what and where)."""


def known_parameters(fmu: str | Path | None = None) -> frozenset[str]:
    """The parameter names the plant accepts: the variable table of the built FMU (``fmu``, or
    the default one). A file naming anything else is an error, so a typo does not silently leave
    the plant at its default. Raises bench.plant.FmuNotFoundError when no FMU is built."""
    from bench.plant.variables import parameter_names

    return parameter_names(3, fmu)


@cache
def _plant_table() -> dict[str, dict]:
    """Type and accepted bounds of each plant parameter (plant_fmu/variables.py, their one source)."""
    try:
        from plant_fmu.variables import rows
    except ImportError:  # an installed bench without the FMU sources: the FMU still checks
        return {}
    return {r["name"]: r for r in rows() if r["causality"] == "parameter"}


def is_boolean(name: str) -> bool:
    row = _plant_table().get(name)
    return row is not None and row["type"] == "Boolean"


def plant_value_error(name: str, value) -> str | None:
    """Why `value` is not a value the plant accepts for parameter `name`, or None."""
    row = _plant_table().get(name)
    if row is not None and row["type"] == "Boolean":
        return None if isinstance(value, bool) else f"must be true or false, got {value!r}"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return f"must be a number, got {value!r}"
    if not math.isfinite(value):
        return f"must be a finite number, got {value!r}"
    bounds = row and row["bounds"]
    if bounds:
        lo, hi, flags = bounds
        unit = f" {row['unit']}" if row.get("unit") not in (None, "1") else ""
        if value < lo or ("l" in flags and value == lo):
            return f"must be {'>' if 'l' in flags else '>='} {lo:g}{unit}, got {value!r}"
        if value > hi or ("h" in flags and value == hi):
            return f"must be {'<' if 'h' in flags else '<='} {hi:g}{unit}, got {value!r}"
    return None


def _kind(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ParameterFileError(f"{path}: parameter files are .toml or .json")
    return suffix


def save(path: str | Path, parameters: dict[str, float], *, uncertainty: dict[str, float] | None = None,
         meta: dict[str, object] | None = None, fmu: str | Path | None = None) -> Path:
    path = Path(path)
    kind = _kind(path)
    _check_names(parameters, str(path), fmu)
    tables = {"parameters": {k: float(v) for k, v in parameters.items()}}
    if uncertainty:
        tables["uncertainty"] = {k: float(v) for k, v in uncertainty.items() if k in parameters}
    if meta:
        tables["meta"] = dict(meta)
    return write_text(path, dumps_json(tables) if kind == ".json" else _to_toml(tables))


def load(path: str | Path, fmu: str | Path | None = None) -> dict[str, float]:
    """The [parameters] table of a parameter file, checked against the plant's parameter names."""
    return load_full(path, fmu)["parameters"]


def load_full(path: str | Path, fmu: str | Path | None = None) -> dict[str, dict]:
    path = Path(path)
    kind = _kind(path)
    text = read_text(path, "parameter file")  # once, bounded: a FIFO or a device is refused
    data = parse_json(path, text) if kind == ".json" else parse_toml(path, text)
    if not isinstance(data, dict):
        raise ParameterFileError(f"{path}: expected a table of parameters")
    if "parameters" not in data:
        data = {"parameters": data}
    params = data["parameters"]
    if not isinstance(params, dict):
        raise ParameterFileError(f"{path}: [parameters] must be a table of name = value")
    out: dict[str, float] = {}
    for k, v in params.items():
        if isinstance(v, bool):
            v = float(v)
        if not isinstance(v, (int, float)) or not math.isfinite(float(v)):
            raise ParameterFileError(f"{_where(path, text, k)}: parameter {k!r} = {_short(v)} is "
                                     "not a finite number")
        out[k] = float(v)
    _check_names(out, str(path), fmu)
    for k, v in out.items():  # the plant's accepted range, before any run uses the file
        value = bool(v) if is_boolean(k) and v in (0.0, 1.0) else v
        if (reason := plant_value_error(k, value)):
            raise ParameterFileError(f"{_where(path, text, k)}: {k} {reason}")
    for table in ("uncertainty", "meta"):
        if not isinstance(data.get(table, {}), dict):
            raise ParameterFileError(f"{path}: [{table}] must be a table of name = value")
    return {"parameters": out, "uncertainty": dict(data.get("uncertainty", {})),
            "meta": dict(data.get("meta", {}))}


def _where(path: Path, text: str, name: str) -> str:
    """`FILE:LINE` of parameter `name` in the file's text (FILE alone when it cannot tell)."""
    if path.suffix.lower() == ".json":
        m = re.search(rf'"{re.escape(name)}"\s*:', text)
        line = text.count("\n", 0, m.start()) + 1 if m else None
    else:
        line = key_line(text, f"parameters.{name}") or key_line(text, name)
    return f"{path}:{line}" if line else str(path)


def _short(v) -> str:
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def _check_names(params: dict[str, float], where: str, fmu=None) -> None:
    unknown = sorted(set(params) - known_parameters(fmu))
    if unknown:
        raise ParameterFileError(f"{where}: unknown plant parameter(s) {', '.join(unknown)} "
                                 f"(see `bench plant info`)")


def _to_toml(tables: dict[str, dict]) -> str:
    lines = []
    for name, table in tables.items():
        lines.append(f"[{name}]")
        for k, v in table.items():
            if isinstance(v, bool):
                lines.append(f"{k} = {'true' if v else 'false'}")
            elif isinstance(v, (int, float)):
                lines.append(f"{k} = {float(v)!r}")
            else:
                lines.append(f"{k} = {json.dumps(str(v))}")
        lines.append("")
    return "\n".join(lines)
