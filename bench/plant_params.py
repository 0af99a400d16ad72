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
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

from functools import cache


class ParameterFileError(ValueError):
    """A parameter file that cannot be used, worded for the user (what and where)."""


@cache
def known_parameters() -> frozenset[str]:
    """The parameter names the plant accepts, read from the built FMU (their one source of truth).

    A file naming anything else is an error, so a typo does not silently leave the plant at its
    default. Raises bench.plant.FmuNotFoundError (saying how to build) when no FMU is built.
    """
    from fmpy import read_model_description

    from bench.plant import default_fmu_path
    md = read_model_description(str(default_fmu_path(fmi=3)))
    return frozenset(v.name for v in md.modelVariables
                     if v.causality in ("parameter", "structuralParameter"))


def save(path: str | Path, parameters: dict[str, float], *, uncertainty: dict[str, float] | None = None,
         meta: dict[str, object] | None = None) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _check_names(parameters, str(path))
    tables = {"parameters": {k: float(v) for k, v in parameters.items()}}
    if uncertainty:
        tables["uncertainty"] = {k: float(v) for k, v in uncertainty.items() if k in parameters}
    if meta:
        tables["meta"] = dict(meta)
    if path.suffix.lower() == ".json":
        path.write_text(json.dumps(tables, indent=2) + "\n")
    elif path.suffix.lower() == ".toml":
        path.write_text(_to_toml(tables))
    else:
        raise ParameterFileError(f"{path}: parameter files are .toml or .json")
    return path


def load(path: str | Path) -> dict[str, float]:
    """The [parameters] table of a parameter file, checked against the plant's parameter names."""
    return load_full(path)["parameters"]


def load_full(path: str | Path) -> dict[str, dict]:
    path = Path(path)
    if not path.is_file():
        raise ParameterFileError(f"{path}: no such parameter file")
    try:
        if path.suffix.lower() == ".json":
            data = json.loads(path.read_text())
        elif path.suffix.lower() == ".toml":
            data = tomllib.loads(path.read_text())
        else:
            raise ParameterFileError(f"{path}: parameter files are .toml or .json")
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ParameterFileError(f"{path}: not a valid parameter file: {exc}")
    except UnicodeDecodeError:
        raise ParameterFileError(f"{path}: not a valid parameter file: not UTF-8 text") from None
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
            raise ParameterFileError(f"{path}: parameter {k!r} = {v!r} is not a finite number")
        out[k] = float(v)
    _check_names(out, str(path))
    for table in ("uncertainty", "meta"):
        if not isinstance(data.get(table, {}), dict):
            raise ParameterFileError(f"{path}: [{table}] must be a table of name = value")
    return {"parameters": out, "uncertainty": dict(data.get("uncertainty", {})),
            "meta": dict(data.get("meta", {}))}


def _check_names(params: dict[str, float], where: str) -> None:
    unknown = sorted(set(params) - known_parameters())
    if unknown:
        raise ParameterFileError(f"{where}: unknown plant parameter(s) {', '.join(unknown)} "
                         f"(the FMU's names are listed in docs/CONTRACTS.md)")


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
