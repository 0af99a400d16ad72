"""Logs from the real robot into the archive format, so sysid and the dashboard read them like a
simulated run: the on-board logger's 100 Hz CSV (columns mapped by a mapping file) and the motor
controller's current export (ESCON Studio, one sample per 15.7 ms).

Mapping file (TOML; docs/recording.md has an example):

    [logger]
    time_column = "t_ms"           # the logger's clock
    time_scale = 0.001             # seconds per unit of the time column (ms here)
    [columns]                      # CSV column = "group.signal", or a table with scale/offset
    pot = "sensors.pot_adc"        # raw counts, as on the wire (sensors_si is derived from them)
    enc = "sensors.enc_counts"
    th1_deg = { to = "telemetry.est_theta1", scale = 0.017453292519943295 }
    [current]                      # optional: the controller's export (--current FILE)
    column = "Current Actual Value Averaged [A]"
    time_column = ""               # none: samples are period_s apart from start_s
    period_s = 0.0157
    start_s = 0.0                  # bench time of the first current sample (s after the log's first row)
    scale = 1.0                    # A per unit

Signals: sensors.* must be the wire's sensor signals (counts, whole numbers in their register),
telemetry.* and actuators.* the DBC's names (SI). Bench time is the logger's time from its first
row (t = 0); a message's log_time is that time too (the robot's wall clock is not known).
"""

from __future__ import annotations

import os

import csv
import io
from pathlib import Path

import numpy as np

from bench.errors import UserInputError
from bench.files import check_output_file
from bench.textfiles import key_line, read_text, read_toml
from bench.values import ValueTextError, parse_number

MAX_LOG_BYTES = 512 * 1024 * 1024
CURRENT_GROUP = "current"            # channel current.motor_current (A), on its own clock
ESCON_PERIOD_S = 0.0157
GROUP_ORDER = ("sensors", "actuators", "telemetry")


class MappingError(UserInputError):
    """A mapping file that names an unknown column, group or signal, or a bad field."""


def _signals(group: str) -> tuple[str, ...]:
    from protocols import codec
    if group == "actuators":
        from bench.loop.schema import ACTUATOR_FIELDS
        return ACTUATOR_FIELDS
    return tuple(codec.signals(group))


def load_mapping(path) -> dict:
    """The mapping file, checked: {"time_column", "time_scale", "columns": {csv: (group, sig,
    scale, offset)}, "current": {...} | None}."""
    path = Path(path)
    data = read_toml(path, "mapping file")
    text = read_text(path, "mapping file")

    def err(key, msg):
        line = key_line(text, key)
        return MappingError(f"{path}{f':{line}' if line else ''}: {key}: {msg}")

    for k in data:
        if k not in ("logger", "columns", "current"):
            raise err(k, "unknown table (logger, columns, current)")
    lg = data.get("logger", {})
    for k in lg:
        if k not in ("time_column", "time_scale"):
            raise err(f"logger.{k}", "unknown key (time_column, time_scale)")
    if not isinstance(lg.get("time_column"), str) or not lg["time_column"]:
        raise err("logger.time_column", "required: the name of the logger's time column")
    scale = lg.get("time_scale", 1.0)
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not 0 < scale < 1e6:
        raise err("logger.time_scale", f"must be a positive number (s per unit), got {scale!r}")
    cols = {}
    for col, spec in (data.get("columns") or {}).items():
        key = f"columns.{col}" if col.isidentifier() else f'columns."{col}"'
        if isinstance(spec, str):
            spec = {"to": spec}
        if not isinstance(spec, dict) or not isinstance(spec.get("to"), str):
            raise err(key, 'must be "group.signal" or { to = "group.signal", scale = .., offset = .. }')
        extra = set(spec) - {"to", "scale", "offset"}
        if extra:
            raise err(key, f"unknown key {sorted(extra)[0]!r} (to, scale, offset)")
        group, _, sig = spec["to"].partition(".")
        if group not in GROUP_ORDER:
            raise err(key, f"{spec['to']}: group must be one of {', '.join(GROUP_ORDER)}")
        if sig not in _signals(group):
            import difflib
            close = difflib.get_close_matches(sig, _signals(group), n=1)
            raise err(key, f"{spec['to']}: no such {group} signal"
                      + (f" (did you mean {group}.{close[0]}?)" if close else ""))
        sc, off = spec.get("scale", 1.0), spec.get("offset", 0.0)
        for name, v in (("scale", sc), ("offset", off)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or v != v or abs(v) == float("inf"):
                raise err(key, f"{name} must be a finite number, got {v!r}")
        if group == "sensors" and (sc != 1.0 or off != 0.0):
            raise err(key, "sensors.* are raw counts as on the wire: no scale or offset")
        if any(g == group and s == sig for g, s, _, _ in cols.values()):
            raise err(key, f"{spec['to']} is mapped twice")
        cols[col] = (group, sig, float(sc), float(off))
    if not cols:
        raise err("columns", "map at least one column")
    cur = data.get("current")
    if cur is not None:
        allowed = {"column", "time_column", "time_scale", "period_s", "start_s", "scale"}
        for k in cur:
            if k not in allowed:
                raise err(f"current.{k}", f"unknown key ({', '.join(sorted(allowed))})")
        if not isinstance(cur.get("column"), str) or not cur["column"]:
            raise err("current.column", "required: the export's current column")
        def number(key, default):
            v = cur.get(key, default)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or v != v \
                    or abs(v) == float("inf"):
                raise err(f"current.{key}", f"must be a finite number, got {v!r}")
            return float(v)
        if not isinstance(cur.get("time_column", ""), str):
            raise err("current.time_column", "must be a column name")
        cur = {"column": cur["column"], "time_column": cur.get("time_column", "") or "",
               "time_scale": number("time_scale", 1.0), "period_s": number("period_s", ESCON_PERIOD_S),
               "start_s": number("start_s", 0.0), "scale": number("scale", 1.0)}
        if not cur["period_s"] > 0 or not cur["time_scale"] > 0:
            raise err("current.period_s", "period_s and time_scale must be positive")
    return {"time_column": lg["time_column"], "time_scale": float(scale), "columns": cols,
            "current": cur}


def _read_table(path: Path, wanted: list[str], what: str) -> dict[str, np.ndarray]:
    """The named columns of a CSV, parsed strictly; errors name file:line and column."""
    text = read_text(path, what, max_bytes=MAX_LOG_BYTES)
    text = text.lstrip("\ufeff")
    lines = [ln for ln in io.StringIO(text)]
    rows = csv.reader(lines)
    header = None
    head_line = 0
    for i, row in enumerate(rows, 1):
        if row and not row[0].lstrip().startswith("#"):
            header, head_line = [c.strip() for c in row], i
            break
    if header is None:
        raise UserInputError(f"{path}: no header row")
    missing = [w for w in wanted if w not in header]
    if missing:
        raise UserInputError(f"{path}:{head_line}: no column {missing[0]!r} (columns: "
                             f"{', '.join(header)})")
    idx = [header.index(w) for w in wanted]
    out: list[list[float]] = [[] for _ in wanted]
    for lineno, row in enumerate(rows, head_line + 1):
        if not row or (len(row) == 1 and not row[0].strip()) or row[0].lstrip().startswith("#"):
            continue
        if len(row) < len(header):
            raise UserInputError(f"{path}:{lineno}: {len(row)} cells, the header has {len(header)}")
        for j, (w, i) in enumerate(zip(wanted, idx)):
            try:
                out[j].append(parse_number(row[i], f"{path}:{lineno}: column {w!r}"))
            except ValueTextError as exc:
                raise UserInputError(str(exc)) from None
    return {w: np.asarray(v, dtype=float) for w, v in zip(wanted, out)}


def _check_time(path, name, t):
    if len(t) < 2:
        raise UserInputError(f"{path}: fewer than 2 samples")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        raise UserInputError(f"{path}: time column {name!r} does not increase at sample {bad[0] + 2} "
                             f"({t[bad[0]]!r} then {t[bad[0] + 1]!r})")


def import_robot(log_path, mapping_path, out_path, *, current=None) -> dict:
    """Write the robot's logs as an archive; returns counts of what went in."""
    from bench.record.recorder import McapRecorder
    from bench.sensors import SensorSuite

    log_path, mapping_path = Path(log_path), Path(mapping_path)
    out_path = check_output_file(out_path, flag="--out",
                                 inputs=[log_path, mapping_path, current])
    m = load_mapping(mapping_path)
    if current is not None and m["current"] is None:
        raise MappingError(f"{mapping_path}: --current given but the mapping has no [current] table")
    tcol = m["time_column"]
    cols = _read_table(log_path, [tcol, *m["columns"]], "logger CSV")
    t_raw = cols.pop(tcol) * m["time_scale"]
    _check_time(log_path, tcol, t_raw)
    t0 = float(t_raw[0])
    t = t_raw - t0
    scales = SensorSuite().scales
    groups: dict[str, list[tuple[str, np.ndarray]]] = {}
    for col, (group, sig, sc, off) in m["columns"].items():
        v = cols[col] * sc + off
        if group == "sensors" and sig in scales:
            s = scales[sig]
            bad = np.flatnonzero((v != np.round(v)) | (v < s.lo) | (v > s.hi))
            if bad.size:
                raise UserInputError(f"{log_path}: column {col!r} ({group}.{sig}, raw counts): "
                                     f"{v[bad[0]]!r} at sample {bad[0] + 1} is not a whole number in "
                                     f"{s.lo}..{s.hi}")
        groups.setdefault(group, []).append((sig, v))
    cur = None
    if current is not None:
        c = m["current"]
        wanted = [c["column"]] + ([c["time_column"]] if c["time_column"] else [])
        ct = _read_table(Path(current), wanted, "current export")
        amps = ct[c["column"]] * c["scale"]
        if c["time_column"]:
            tc = ct[c["time_column"]] * c["time_scale"]
            _check_time(current, c["time_column"], tc)
            tc = tc - tc[0] + c["start_s"]
        else:
            tc = c["start_s"] + c["period_s"] * np.arange(len(amps))
        cur = (tc, amps)
    order = [g for g in GROUP_ORDER if g in groups]
    layout = {g: tuple(s for s, _ in groups[g]) for g in order}
    if cur is not None:
        layout[CURRENT_GROUP] = ("motor_current",)
    units = {f"{CURRENT_GROUP}.motor_current": "A"}
    units.update(_telemetry_units())
    from protocols import codec
    choices = {"telemetry.fsm_state": codec.choices("TELEM_STATE", "fsm_state")}
    meta = {"source": "robot", "logger_csv": str(log_path), "mapping": str(mapping_path),
            "current_csv": str(current or ""), "logger_t0": repr(t0)}
    # written beside the target and renamed at the end: a failed import leaves the old file
    out_path = Path(out_path)
    tmp = out_path.with_name(f".{out_path.name}.importing")
    rec = McapRecorder(tmp, meta, scales=scales, log_time=lambda tb: max(0, int(round(tb * 1e9))))
    ok = False
    try:
        rec.start(layout, units, choices)
        mats = {g: np.column_stack([v for _, v in groups[g]]) for g in order}
        # rows in time order across the logger's groups and the current export
        events = [(float(t[i]), 0, g, i) for g in order for i in range(len(t))]
        if cur is not None:
            events += [(float(cur[0][i]), 1, CURRENT_GROUP, i) for i in range(len(cur[0]))]
        events.sort(key=lambda e: (e[0], e[1]))
        for tb, _, g, i in events:
            row = [float(cur[1][i])] if g == CURRENT_GROUP else mats[g][i].tolist()
            rec.row(g, float(t[i]) if g != CURRENT_GROUP else tb, row)
        rec.write_result({"reason": "imported robot log", "lost": False, "bench_s": float(t[-1]),
                    "frames": int(len(t))})
        ok = True
    finally:
        rec.close()
        if ok:
            os.replace(tmp, out_path)
        else:
            tmp.unlink(missing_ok=True)
    return {"out": str(out_path), "rows": int(len(t)), "groups": order,
            "current_samples": 0 if cur is None else int(len(cur[0])), "duration_s": float(t[-1])}


def _telemetry_units() -> dict[str, str]:
    from protocols import codec
    out = {}
    for name in codec.KIND_MESSAGES["telemetry"]:
        for sig in codec.MESSAGES[name][4]:
            out[f"telemetry.{sig[0]}"] = sig[1].replace("N.m", "N m")
    return out
