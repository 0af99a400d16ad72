"""Reading and validating experiment logs.

A log is a time column ``t`` (seconds, strictly increasing, evenly sampled) plus channels in SI
units. Readers are chosen by file suffix (``register_reader``): CSV today; the recorder's MCAP
reader plugs in here when it lands, and every experiment reads through ``read_log``.

Each experiment names the channels it needs as ``Channel`` specs; a channel can come from several
column names (SI, degrees, or raw counts), converted to SI on reading.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from bench.sysid import sensing
from bench.sysid.errors import SysidError


@dataclass(frozen=True)
class Column:
    """One accepted column name for a channel and how to turn its values into SI."""

    name: str
    unit: str
    to_si: Callable[[np.ndarray], np.ndarray] = staticmethod(lambda v: v)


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
        cols.append(Column(counts_column, "counts", counts_to_rad))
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
                                                sensing.current_counts_to_amps)))
FORCE = si_channel("force", "N", "F_orthogonal")


@dataclass
class Log:
    t: np.ndarray
    channels: dict[str, np.ndarray]
    source: str
    columns_used: dict[str, str] = field(default_factory=dict)
    current_log: "Log | None" = None      # a separate current log merged in (motor-step)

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
                   f"{self.source}[{t0}:{t1}]", dict(self.columns_used))


RawTable = tuple[list[str], np.ndarray, list[int]]   # header, values (rows x cols), file line numbers
_READERS: dict[str, Callable[[Path], RawTable]] = {}


def register_reader(suffix: str, reader: Callable[[Path], RawTable]) -> None:
    """Add a log format (e.g. the recorder's ``.mcap``): ``reader(path) -> (header, values, lines)``."""
    _READERS[suffix.lower()] = reader


def _read_csv(path: Path) -> RawTable:
    header: list[str] | None = None
    rows: list[list[float]] = []
    lines: list[int] = []
    with path.open(newline="", encoding="utf-8-sig") as fh:      # a spreadsheet's BOM is fine
        for lineno, row in enumerate(csv.reader(fh), start=1):
            if not row or all(not c.strip() for c in row) or row[0].lstrip().startswith("#"):
                continue
            if header is None:
                header = [c.strip() for c in row]
                continue
            if len(row) != len(header):
                raise SysidError(f"{path}: line {lineno} has {len(row)} fields, the header has "
                                 f"{len(header)} ({','.join(header)})")
            vals = []
            for col, cell in zip(header, row):
                cell = cell.strip()
                if cell == "":
                    raise SysidError(f"{path}: line {lineno}, column {col!r} is empty (missing sample)")
                try:
                    vals.append(float(cell))
                except ValueError:
                    raise SysidError(f"{path}: line {lineno}, column {col!r}: {cell!r} is not a number")
            rows.append(vals)
            lines.append(lineno)
    if header is None:
        raise SysidError(f"{path}: the file is empty (expected a header line such as 't,theta1')")
    values = np.array(rows, dtype=float).reshape(len(rows), len(header))
    return header, values, lines


register_reader(".csv", _read_csv)
register_reader(".txt", _read_csv)


def read_log(path: str | Path, channels: list[Channel], *, min_duration: float = 1.0,
             min_samples: int = 50, max_gap_factor: float = 3.0) -> Log:
    """Read ``path`` and return the channels in SI, or raise SysidError naming the problem."""
    path = Path(path)
    if not path.is_file():
        raise SysidError(f"{path}: no such log file")
    reader = _READERS.get(path.suffix.lower())
    if reader is None:
        raise SysidError(f"{path}: unknown log format {path.suffix!r} "
                         f"(readable: {', '.join(sorted(_READERS))})")
    try:
        header, values, lines = reader(path)
    except UnicodeDecodeError:
        raise SysidError(f"{path}: not a text CSV file")
    return table_to_log(str(path), header, values, lines, channels, min_duration=min_duration,
                        min_samples=min_samples, max_gap_factor=max_gap_factor)


def table_to_log(source: str, header: list[str], values: np.ndarray, lines: list[int],
                 channels: list[Channel], *, min_duration: float = 1.0, min_samples: int = 50,
                 max_gap_factor: float = 3.0) -> Log:
    index = {name: i for i, name in enumerate(header)}
    if len(index) != len(header):
        dup = sorted({h for h in header if header.count(h) > 1})
        raise SysidError(f"{source}: duplicate column(s) {', '.join(dup)}")
    if "t" not in index:
        raise SysidError(f"{source}: no time column 't' (seconds); columns found: {', '.join(header)}")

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
                             f"columns found: {', '.join(header)}")

    if len(values) < min_samples:
        raise SysidError(f"{source}: too short: {len(values)} samples, need at least {min_samples}")

    def where(row: int) -> str:
        return f"line {lines[row]}" if lines else f"row {row + 1}"

    t = values[:, index["t"]]
    for name in ["t", *(col.name for _, col in picked.values())]:
        bad = np.flatnonzero(~np.isfinite(values[:, index[name]]))
        if bad.size:
            raise SysidError(f"{source}: column {name!r} has {bad.size} NaN/inf value(s), first at "
                             f"{where(bad[0])} (t={t[bad[0]]:g} s)")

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
        raw = values[:, index[col.name]]
        if ch.is_angle and col.unit == "rad":
            peak = float(np.max(np.abs(raw)))
            if peak > ch.max_abs_rad:
                raise SysidError(f"{source}: column {col.name!r} reaches {peak:.4g}, beyond "
                                 f"{ch.max_abs_rad:.3g} rad ({math.degrees(ch.max_abs_rad):.0f}°) "
                                 f"that {ch.name} can take in radians: looks like degrees (give it "
                                 f"as {ch.name}_deg, or convert to radians)")
        out[name] = np.asarray(col.to_si(raw), dtype=float)
        used[name] = col.name
    return Log(t.copy(), out, source, used)


def write_csv(path: str | Path, t: np.ndarray, columns: dict[str, np.ndarray],
              comment: str | None = None) -> Path:
    """Write a log in the format ``read_log`` reads (integer columns are written as integers)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = list(columns)
    with path.open("w", newline="") as fh:
        if comment:
            for line in comment.splitlines():
                fh.write(f"# {line}\n")
        w = csv.writer(fh)
        w.writerow(["t", *names])
        cols = [np.asarray(columns[n]) for n in names]
        fmts = ["%d" if np.issubdtype(c.dtype, np.integer) else "%.9g" for c in cols]
        for i in range(len(t)):
            w.writerow([f"{t[i]:.6f}", *(f % c[i] for f, c in zip(fmts, cols))])
    return path
