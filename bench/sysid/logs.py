"""Reading and validating experiment logs.

A log is a time column ``t`` (seconds, strictly increasing, evenly sampled) plus channels in SI
units. Readers are chosen by file suffix (``register_reader``): CSV today; the recorder's MCAP
reader plugs in here when it lands, and every experiment reads through ``read_log``.

Each experiment names the channels it needs as ``Channel`` specs; a channel can come from several
column names (SI, degrees, or raw counts), converted to SI on reading. Only the columns a channel
uses (and ``t``) are parsed; other columns are ignored and listed in ``Log.columns_ignored``.
Cells are parsed strictly (bench.values.parse_number: plain ASCII decimals, no ``1_0``, no
full-width digits, no 5000-digit numbers); raw counts must be whole numbers within their sensor's
register.
"""

from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from bench import files
from bench.sysid import sensing
from bench.sysid.errors import SysidError
from bench.textfiles import InputFileError, check_regular, read_bytes
from bench.values import MAX_NUMBER_CHARS, ValueTextError, parse_number

# A log may be long (the recorder writes every sample), but not without limit: past this the
# reader refuses up front rather than filling the memory.
MAX_LOG_BYTES = 512 * 1024 * 1024
MAX_FIELD_CHARS = 4096          # a CSV cell longer than this is not a number of a log


@dataclass(frozen=True)
class Column:
    """One accepted column name for a channel and how to turn its values into SI.

    ``register`` (lo, hi) marks a raw-counts column: its values must be whole numbers the
    sensor's register can hold.
    """

    name: str
    unit: str
    to_si: Callable[[np.ndarray], np.ndarray] = staticmethod(lambda v: v)
    register: tuple[int, int] | None = None


@dataclass(frozen=True)
class Channel:
    """A channel an experiment needs (``name`` is its SI name) and the columns it may come from."""

    name: str
    unit: str
    columns: tuple[Column, ...]
    is_angle: bool = False
    required: bool = True
    max_abs_rad: float = 2 * math.pi     # beyond this a radian column must be degrees


def angle_channel(name: str, counts_column: str | None = None,
                  counts_to_rad: Callable[[np.ndarray], np.ndarray] | None = None,
                  required: bool = True, max_abs_rad: float = 2 * math.pi) -> Channel:
    cols = [Column(name, "rad"), Column(f"{name}_deg", "deg", np.deg2rad)]
    if counts_column:
        cols.append(Column(counts_column, "counts", counts_to_rad,
                           sensing.register_range(counts_column)))
    return Channel(name, "rad", tuple(cols), is_angle=True, required=required,
                   max_abs_rad=max_abs_rad)


def si_channel(name: str, unit: str, *aliases: str, required: bool = True) -> Channel:
    return Channel(name, unit, tuple(Column(n, unit) for n in (name, *aliases)), required=required)


# The channels the experiments read, in one place so docs/sysid.md can list them.
# θ1 comes from the pot, which cannot read beyond its electrical range (±133°); θ2 is a relative
# encoder angle that may wind past a turn (a motor step can swing link 2 over the top), so 2 turns.
THETA1 = angle_channel("theta1", sensing.POT_COLUMN, sensing.pot_counts_to_rad,
                       max_abs_rad=sensing.POT_RANGE_RAD + 1e-3)
THETA2 = angle_channel("theta2", sensing.ENC_COLUMN, sensing.enc_counts_to_rad,
                       max_abs_rad=4 * math.pi)
CURRENT = Channel("motor_current", "A", (Column("motor_current", "A"), Column("current", "A"),
                                         Column(sensing.CURRENT_COLUMN, "counts",
                                                sensing.current_counts_to_amps,
                                                sensing.register_range(sensing.CURRENT_COLUMN))))
FORCE = si_channel("force", "N", "F_orthogonal")


@dataclass
class Log:
    t: np.ndarray
    channels: dict[str, np.ndarray]
    source: str
    columns_used: dict[str, str] = field(default_factory=dict)
    current_log: "Log | None" = None      # a separate current log merged in (motor-step)
    columns_ignored: list[str] = field(default_factory=list)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.channels[name]

    def __len__(self) -> int:
        return len(self.t)

    @property
    def dt(self) -> float:
        return float(np.median(np.diff(self.t)))

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def window(self, t0: float | None = None, t1: float | None = None) -> "Log":
        lo = -math.inf if t0 is None else t0
        hi = math.inf if t1 is None else t1
        keep = (self.t >= lo - 1e-9) & (self.t <= hi + 1e-9)
        return Log(self.t[keep], {k: v[keep] for k, v in self.channels.items()},
                   f"{self.source}[{t0}:{t1}]", dict(self.columns_used),
                   columns_ignored=list(self.columns_ignored))


# header, rows of cells (text, or numbers from a binary format), file line numbers
RawTable = tuple[list[str], Sequence[Sequence], list[int]]
_READERS: dict[str, Callable[[Path], RawTable]] = {}


def register_reader(suffix: str, reader: Callable[[Path], RawTable]) -> None:
    """Add a log format (e.g. the recorder's ``.mcap``): ``reader(path) -> (header, rows, lines)``;
    cells may be text (parsed strictly here) or numbers."""
    _READERS[suffix.lower()] = reader


def _read_csv(path: Path) -> RawTable:
    try:
        data = read_bytes(path, "log file", max_bytes=MAX_LOG_BYTES)
    except InputFileError as exc:  # a FIFO, a device, a folder, too large: one line
        raise SysidError(str(exc)) from None
    try:
        text = data.decode("utf-8-sig")      # a spreadsheet's BOM is fine
    except UnicodeDecodeError as exc:
        raise SysidError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    if "\x00" in text:
        raise SysidError(f"{path}: line {text.count(chr(10), 0, text.index(chr(0))) + 1}: "
                         "holds a NUL byte: not a text CSV file")
    header: list[str] | None = None
    rows: list[list[str]] = []
    lines: list[int] = []
    reader = csv.reader(io.StringIO(text, newline=""))
    old = csv.field_size_limit(MAX_FIELD_CHARS)
    try:
        for row in reader:
            lineno = reader.line_num
            if not row or all(not c.strip() for c in row) or row[0].lstrip().startswith("#"):
                continue
            if header is None:
                header = [c.strip() for c in row]
                continue
            if len(row) != len(header):
                raise SysidError(f"{path}: line {lineno} has {len(row)} fields, the header has "
                                 f"{len(header)} ({','.join(header)[:200]})")
            rows.append(row)
            lines.append(lineno)
    except csv.Error as exc:
        raise SysidError(f"{path}: line {reader.line_num}: not CSV: {exc}") from None
    finally:
        csv.field_size_limit(old)
    if header is None:
        raise SysidError(f"{path}: the file is empty (expected a header line such as 't,theta1')")
    return header, rows, lines


def _read_mcap(path: Path) -> RawTable:
    """A run archive (a simulated run, or an imported robot log): its sensor counts."""
    from bench.record.reader import sysid_table
    return sysid_table(path)


register_reader(".csv", _read_csv)
register_reader(".txt", _read_csv)
register_reader(".mcap", _read_mcap)


def read_log(path: str | Path, channels: list[Channel], *, min_duration: float = 1.0,
             min_samples: int = 50, max_gap_factor: float = 3.0) -> Log:
    """Read ``path`` and return the channels in SI, or raise SysidError naming the problem."""
    path = Path(path)
    try:  # every format's reader opens a regular file only: a FIFO or a device never blocks
        check_regular(path, "log file")
    except InputFileError as exc:
        raise SysidError(str(exc)) from None
    reader = _READERS.get(path.suffix.lower())
    if reader is None:
        raise SysidError(f"{path}: unknown log format {path.suffix!r} "
                         f"(readable: {', '.join(sorted(_READERS))})")
    header, rows, lines = reader(path)
    return table_to_log(str(path), header, rows, lines, channels, min_duration=min_duration,
                        min_samples=min_samples, max_gap_factor=max_gap_factor)


# One regex over a whole column joined by newlines: the strict number grammar of bench.values,
# checked in C rather than cell by cell (a 10⁶-row log reads in seconds).
# Atomic groups: no backtracking across cells, so a bad cell at the end costs linear time.
_NUM = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
_COLUMN_OK = re.compile(rf"(?:(?>[ \t]*{_NUM}[ \t]*)\n)*+(?>[ \t]*{_NUM}[ \t]*)", re.ASCII)


def _parse_column(source: str, name: str, cells: list, lines: list[int]) -> np.ndarray:
    if cells and all(isinstance(c, str) for c in cells):
        if max(map(len, cells)) <= MAX_NUMBER_CHARS and "\n" not in "".join(cells) \
                and _COLUMN_OK.fullmatch("\n".join(cells)):
            return np.array(cells, dtype=float)
        for i, cell in enumerate(cells):            # find and name the first bad cell
            where = f"{source}: line {lines[i]}, column {name!r}"
            if cell.strip() == "":
                raise SysidError(f"{where} is empty (missing sample)")
            if cell.strip().lower().lstrip("+-") in ("nan", "inf", "infinity"):
                raise SysidError(f"{where}: NaN/inf value {cell.strip()!r}")
            try:
                parse_number(cell, where)
            except ValueTextError as exc:
                raise SysidError(f"{exc} (a plain decimal number is expected)") from None
    try:
        return np.array([float(c) for c in cells], dtype=float)
    except (TypeError, ValueError):
        raise SysidError(f"{source}: column {name!r} holds values that are not numbers") from None


def table_to_log(source: str, header: list[str], rows: Sequence[Sequence], lines: list[int],
                 channels: list[Channel], *, min_duration: float = 1.0, min_samples: int = 50,
                 max_gap_factor: float = 3.0) -> Log:
    index = {name: i for i, name in enumerate(header)}
    if len(index) != len(header):
        dup = sorted({h for h in header if header.count(h) > 1})
        raise SysidError(f"{source}: duplicate column(s) {', '.join(dup) or '(empty name)'}")
    if "t" not in index:
        raise SysidError(f"{source}: no time column 't' (seconds); columns found: "
                         f"{', '.join(header)[:300]}")

    picked: dict[str, tuple[Channel, Column]] = {}
    for ch in channels:
        found = [c for c in ch.columns if c.name in index]
        if len(found) > 1:
            raise SysidError(f"{source}: channel {ch.name} given twice (columns "
                             f"{', '.join(c.name for c in found)}); keep one")
        if found:
            picked[ch.name] = (ch, found[0])
        elif ch.required:
            accepted = ", ".join(f"{c.name} [{c.unit}]" for c in ch.columns)
            raise SysidError(f"{source}: missing column for {ch.name}: expected one of {accepted}; "
                             f"columns found: {', '.join(header)[:300]}")
    used_cols = {"t", *(col.name for _, col in picked.values())}
    ignored = [h for h in header if h not in used_cols]

    if len(rows) < min_samples:
        raise SysidError(f"{source}: too short: {len(rows)} samples, need at least {min_samples}")

    def where(row: int) -> str:
        return f"line {lines[row]}" if lines else f"row {row + 1}"

    cols = {name: _parse_column(source, name, [r[index[name]] for r in rows], lines)
            for name in ["t", *(col.name for _, col in picked.values())]}
    t = cols["t"]
    for name, v in cols.items():
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise SysidError(f"{source}: column {name!r} has {bad.size} NaN/inf value(s), first at "
                             f"{where(bad[0])}")

    dts = np.diff(t)
    back = np.flatnonzero(dts <= 0)
    if back.size:
        i = back[0] + 1
        raise SysidError(f"{source}: time is not increasing at {where(i)}: t={t[i]:g} s after "
                         f"t={t[i - 1]:g} s")
    dt = float(np.median(dts))
    if dt > 0.5:
        raise SysidError(f"{source}: median sample period is {dt:g} — 't' must be in seconds "
                         f"(milliseconds?)")
    gaps = np.flatnonzero(dts > max_gap_factor * dt)
    if gaps.size:
        i = gaps[0]
        raise SysidError(f"{source}: gap of {dts[i]:.3g} s in the samples at t={t[i]:g} s "
                         f"({where(i + 1)}); sample period {dt:.3g} s ({gaps.size} gap(s) in all)")
    if t[-1] - t[0] < min_duration:
        raise SysidError(f"{source}: too short: {t[-1] - t[0]:.3g} s of data, need at least "
                         f"{min_duration:g} s")

    out: dict[str, np.ndarray] = {}
    used: dict[str, str] = {}
    for name, (ch, col) in picked.items():
        raw = cols[col.name]
        if col.register is not None:
            _check_counts(source, col, raw, where)
        if ch.is_angle and col.unit == "rad":
            peak = float(np.max(np.abs(raw)))
            if peak > ch.max_abs_rad:
                raise SysidError(f"{source}: column {col.name!r} reaches {peak:.4g}, beyond "
                                 f"{ch.max_abs_rad:.3g} rad ({math.degrees(ch.max_abs_rad):.0f}°) "
                                 f"that {ch.name} can take in radians: looks like degrees (give it "
                                 f"as {ch.name}_deg, or convert to radians)")
        out[name] = np.asarray(col.to_si(raw), dtype=float)
        used[name] = col.name
    return Log(t.copy(), out, source, used, columns_ignored=ignored)


def _check_counts(source: str, col: Column, raw: np.ndarray, where) -> None:
    """Raw counts are whole numbers the sensor's register holds; anything else is not this
    sensor's reading (a different ADC width, a scaled value, a shifted zero)."""
    lo, hi = col.register
    frac = np.flatnonzero(raw != np.round(raw))
    if frac.size:
        i = frac[0]
        raise SysidError(f"{source}: column {col.name!r} holds counts, but {raw[i]:g} at "
                         f"{where(i)} is not a whole number ({frac.size} such value(s))")
    out = np.flatnonzero((raw < lo) | (raw > hi))
    if out.size:
        i = out[0]
        raise SysidError(f"{source}: column {col.name!r}: {out.size} value(s) outside the "
                         f"sensor's register {lo}..{hi}, first {raw[i]:g} at {where(i)}: not "
                         f"counts of this sensor (give SI values under another accepted column)")


def _column_units() -> dict[str, str]:
    """The unit of each column name the channels above accept (t in s)."""
    out = {"t": "s"}
    for ch in (THETA1, THETA2, CURRENT, FORCE):
        out.update({c.name: c.unit for c in ch.columns})
    return out


def write_csv(path: str | Path, t: np.ndarray, columns: dict[str, np.ndarray],
              comment: str | None = None) -> Path:
    """Write a log in the format ``read_log`` reads: a header line and rows, nothing else (counts
    as integers, floats as their shortest round-trip text), so any CSV reader takes it with its
    defaults; what made it (`comment`), the columns' types and units go into the CSVW sidecar
    FILE.csv-metadata.json (bench.files.write_csv_metadata)."""
    from bench.units import spell
    cols = {"t": np.asarray(t, dtype=float), **columns}
    out = files.write_csv(path, cols, float_format=None, formats={"t": "%.6f"})
    units = _column_units()
    meta = [{"name": n, "datatype": "integer" if np.issubdtype(np.asarray(v).dtype, np.integer)
             else "double", **({"schema:unitText": spell(units[n])} if n in units else {})}
            for n, v in cols.items()]
    files.write_csv_metadata(out, meta, **({"dc:description": comment} if comment else {}))
    return out
