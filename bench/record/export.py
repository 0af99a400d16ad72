"""One channel group of an archive as a table: CSV (bench.files.write_csv) or Parquet (pyarrow).

Columns: t (bench time, s), then the group's signals in their recorded order; Parquet keeps the
units in each field's metadata. The format follows the output's suffix.
"""

from __future__ import annotations

from pathlib import Path

from bench.errors import UserInputError
from bench.files import check_output_file, write_by_name, write_csv
from bench.record.reader import open_archive

SUFFIXES = (".csv", ".parquet")


def export(archive_path, channel_group: str, out_path, *, allow_partial: bool = False) -> Path:
    archive_path, out_path = Path(archive_path), Path(out_path)
    if out_path.suffix.lower() not in SUFFIXES:
        raise UserInputError(f"{out_path}: give a .csv or .parquet file name")
    check_output_file(out_path, flag="output", inputs=[archive_path])
    a = open_archive(archive_path)
    a.require_whole(allow_partial)
    return write_group(a, archive_path, channel_group, out_path)


def write_group(record, source: Path, channel_group: str, out_path: Path) -> Path:
    """One group of a record (an Archive or a bench.loop.record.RunRecord: both give group()
    and unit()) as the table out_path's suffix names; `source` is the file it was read from."""
    if channel_group not in record.groups():
        raise UserInputError(f"{channel_group}: not a channel group of {source} (it has "
                             f"{', '.join(record.groups())})")
    t, cols = record.group(channel_group)
    if out_path.suffix.lower() == ".csv":
        return write_csv(out_path, {"t": t, **cols}, float_format="%.17g")
    return _write_parquet(out_path, t, cols, {n: record.unit(f"{channel_group}.{n}") for n in cols},
                          {"source": str(source), "group": channel_group})


def _write_parquet(path: Path, t, cols, units, meta) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq
    fields = [pa.field("t", pa.float64(), metadata={"unit": "s"})]
    fields += [pa.field(n, pa.float64(), metadata={"unit": units.get(n, "")}) for n in cols]
    table = pa.Table.from_arrays([pa.array(t), *(pa.array(v) for v in cols.values())],
                                 schema=pa.schema(fields, metadata=meta))
    return write_by_name(path, lambda tmp: pq.write_table(table, tmp))
