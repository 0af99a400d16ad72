"""The sample table: one row per sample, as Parquet (typed, units in the field metadata) and CSV.

Columns: `sample`, `draw` (the sample's draws put back before it: start poses the plant
refuses, bench.campaign.feasible), one per box key (`plant.m1`, `start.theta1`, SI), for each measurement its
value (`NAME`) and margin (`NAME.margin`), then `passed`, `reason`, `rerun`.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

from bench.campaign.samples import DRAW, MARGIN_SUFFIX, PASSED, REASON, RERUN, SAMPLE
from bench.files import write_by_name, write_text


def columns(box_keys, measurements) -> list[str]:
    out = [SAMPLE, DRAW, *box_keys]
    for m in measurements:
        out += [m.name, m.name + MARGIN_SUFFIX]
    return out + [PASSED, REASON, RERUN]


def _types(box_keys, measurements, units: dict[str, str]):
    """Column name -> (arrow type, unit) from the declarations, not from the values seen."""
    import pyarrow as pa
    out = {SAMPLE: (pa.int64(), ""), DRAW: (pa.int64(), "")}
    out.update({k: (pa.float64(), units.get(k, "")) for k in box_keys})
    for m in measurements:
        kind = pa.bool_() if isinstance(m.equals, bool) else \
            pa.string() if isinstance(m.equals, str) else pa.float64()
        out[m.name] = (kind, m.unit)
        out[m.name + MARGIN_SUFFIX] = (pa.float64(), "" if isinstance(m.equals, (bool, str)) else m.unit)
    out.update({PASSED: (pa.bool_(), ""), REASON: (pa.string(), ""), RERUN: (pa.string(), "")})
    return out


def write_parquet(path: Path, rows: list[dict], box_keys, measurements, units, meta) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq
    types = _types(box_keys, measurements, units)
    names = columns(box_keys, measurements)
    fields = [pa.field(n, types[n][0], metadata={"unit": types[n][1]}) for n in names]
    arrays = [pa.array([r[n] for r in rows], type=types[n][0]) for n in names]
    table = pa.Table.from_arrays(arrays, schema=pa.schema(fields, metadata=meta))
    return write_by_name(path, lambda tmp: pq.write_table(table, tmp))


def _text(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)           # exact: the CSV and the Parquet hold the same numbers
    return str(value)


def write_csv(path: Path, rows: list[dict], box_keys, measurements) -> Path:
    names = columns(box_keys, measurements)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(names)
    for r in rows:
        w.writerow([_text(r[n]) for n in names])
    return write_text(path, buf.getvalue())


def read_csv_rows(path: Path) -> list[dict[str, str]]:
    """The CSV's rows as text (for tests and tools that read it back)."""
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))
