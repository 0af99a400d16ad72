"""One channel group of an archive as a table any reader takes with its defaults: CSV or Parquet.

Columns: t (bench time, s), then the group's signals in their recorded order, each typed by what
it is (`column_kind`): a count or `seq` an integer, a flag a boolean, a state a name (fsm_state
"TRACK"), everything else a float. CSV floats are Python's shortest round-trip text (repr: 0.05,
not 0.049999999999999989; 0.0, not 0), booleans `true`/`false`, a missing value an empty cell.
Units, spelled one way (bench.units.spell), go into each Parquet field's metadata and, for CSV,
into a sidecar FILE.csv-metadata.json (the W3C CSV on the Web form). The format follows the
output's suffix.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

import numpy as np

from bench.errors import UserInputError
from bench.files import (check_output_file, csv_metadata_path, write_by_name, write_csv_metadata,
                         write_text)
from bench.record.reader import open_archive
from bench.units import spell

SUFFIXES = (".csv", ".parquet")
FLOAT, INT, BOOL, NAME = "float", "int", "bool", "name"
# CSVW datatypes of the kinds
DATATYPES = {FLOAT: "double", INT: "integer", BOOL: "boolean", NAME: "string"}
# The loop's own flags (the DBC and the FMU declare the others)
BENCH_FLAGS = frozenset({("actuators", "answered")})


def export(archive_path, channel_group: str, out_path, *, allow_partial: bool = False) -> Path:
    archive_path, out_path = Path(archive_path), Path(out_path)
    if out_path.suffix.lower() not in SUFFIXES:
        raise UserInputError(f"{out_path}: give a .csv or .parquet file name")
    check_outputs(out_path, "output", [archive_path])
    a = open_archive(archive_path)
    a.require_whole(allow_partial)
    return write_group(a, archive_path, channel_group, out_path)


def check_outputs(out_path: Path, flag: str, inputs) -> None:
    """The export and (CSV) its sidecar: writable, and none of the inputs."""
    check_output_file(out_path, flag=flag, inputs=inputs)
    if out_path.suffix.lower() == ".csv":
        check_output_file(csv_metadata_path(out_path), flag=f"{flag} (its metadata)", inputs=inputs)


@lru_cache(maxsize=None)
def _plant_flags() -> frozenset:
    from plant_fmu.variables import VARIABLES      # the FMU's one variable table
    return frozenset(row[0] for row in VARIABLES if row[1] == "Boolean")


def _dbc_signal(group: str, name: str):
    from protocols import codec
    for message in codec.KIND_MESSAGES.get(group, ()):
        for sig in codec.MESSAGES[message][4]:
            if sig[0] == name:
                return sig
    return None


def column_kind(group: str, name: str) -> tuple[str, dict[int, str]]:
    """(kind, {value: name}) of a signal: declared by the FMU (Boolean outputs), the DBC (an
    unscaled signal is an integer; 0..1 a flag; with a value table beyond 0..1 a name) or the
    loop (BENCH_FLAGS); anything else is a float (the SI groups, robot logs)."""
    if (group, name) in BENCH_FLAGS:
        return BOOL, {}
    if group == "plant":
        return (BOOL if name in _plant_flags() else FLOAT), {}
    sig = _dbc_signal(group, name)
    if sig is None:
        return FLOAT, {}
    _, _, scale, offset, lo, hi, *_, choices = sig
    if scale != 1 or offset != 0:
        return FLOAT, {}
    if (lo, hi) == (0, 1):
        return BOOL, {}
    return (NAME, dict(choices)) if choices else (INT, {})


def typed_columns(record, group: str) -> list[dict]:
    """[{name, kind, unit, names, values (float64), missing (bool mask)}] for t and the group."""
    t, cols = record.group(group)
    out = [dict(name="t", kind=FLOAT, unit="s", names={}, values=np.asarray(t, dtype=float))]
    for n, v in cols.items():
        kind, names = column_kind(group, n)
        out.append(dict(name=n, kind=kind, unit=spell(record.unit(f"{group}.{n}")), names=names,
                        values=np.asarray(v, dtype=float)))
    for c in out:
        c["missing"] = ~np.isfinite(c["values"]) if c["kind"] != FLOAT else np.zeros(len(t), bool)
    return out


def _schema(cols: list[dict]) -> list[dict]:
    """The columns' metadata, the same for CSV (sidecar) and Parquet."""
    out = []
    for c in cols:
        d = {"name": c["name"], "datatype": DATATYPES[c["kind"]], "schema:unitText": c["unit"]}
        if c["names"]:
            d["schema:valueReference"] = {str(k): v for k, v in sorted(c["names"].items())}
        out.append(d)
    return out


def write_group(record, source: Path, channel_group: str, out_path: Path) -> Path:
    """One group of a record (an Archive or a bench.loop.record.RunRecord: both give group()
    and unit()) as the table out_path's suffix names; `source` is the file it was read from."""
    if channel_group not in record.groups():
        raise UserInputError(f"{channel_group}: not a channel group of {source} (it has "
                             f"{', '.join(record.groups())})")
    cols = typed_columns(record, channel_group)
    meta = {"source": str(source), "group": channel_group}
    if out_path.suffix.lower() == ".csv":
        _write_csv(out_path, cols)
        write_csv_metadata(out_path, _schema(cols), **{"dc:source": meta["source"],
                                                       "dc:title": f"channel group {channel_group}"})
        return out_path
    return _write_parquet(out_path, cols, meta)


def _cells(c: dict) -> list[str]:
    v, missing = c["values"], c["missing"]
    if c["kind"] == FLOAT:
        cells = [repr(x) for x in v.tolist()]        # shortest text that reads back the same
    elif c["kind"] == BOOL:
        cells = ["true" if x else "false" for x in (v != 0).tolist()]
    elif c["kind"] == INT:
        cells = [str(int(x)) if ok else "" for x, ok in zip(v.tolist(), (~missing).tolist())]
    else:
        cells = [c["names"].get(int(x), str(int(x))) if ok else ""
                 for x, ok in zip(v.tolist(), (~missing).tolist())]
    return [("" if m else s) for s, m in zip(cells, missing.tolist())]


def _write_csv(path: Path, cols: list[dict]) -> Path:
    columns = [_cells(c) for c in cols]
    lines = [",".join(c["name"] for c in cols)]
    lines += [",".join(row) for row in zip(*columns)]
    return write_text(path, "\n".join(lines) + "\n")


def _arrow(c: dict):
    import pyarrow as pa
    v, mask = c["values"], c["missing"]
    if c["kind"] == FLOAT:
        return pa.array(v, pa.float64())
    if c["kind"] == BOOL:
        return pa.array(v != 0, pa.bool_(), mask=mask)
    ints = np.where(mask, 0, v).astype(np.int64)
    if c["kind"] == INT:
        return pa.array(ints, pa.int64(), mask=mask)
    return pa.array([c["names"].get(int(x), str(int(x))) for x in ints], pa.string(), mask=mask)


def _write_parquet(path: Path, cols: list[dict], meta: dict) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq
    arrays = [_arrow(c) for c in cols]
    fields = []
    for c, col_meta, a in zip(cols, _schema(cols), arrays):
        fmeta = {"unit": c["unit"]}
        if c["names"]:
            fmeta["names"] = json.dumps(col_meta["schema:valueReference"])
        fields.append(pa.field(c["name"], a.type, metadata=fmeta))
    table = pa.Table.from_arrays(arrays, schema=pa.schema(fields, metadata=meta))
    return write_by_name(path, lambda tmp: pq.write_table(table, tmp))
