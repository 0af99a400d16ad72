"""What a run keeps: the plant's truth, the sensor counts, the firmware's answers and telemetry,
every frame on the wire, and events — in bench time, with wall-time figures kept apart.

The bench-time part is deterministic: the same scenario and seed give the same `digest()` on
every lockstep rung. Wall-time figures (answer latency, tick lateness) live in `timing`, outside
the digest. `save(dir)` writes `record.npz` (+ `timing.npz`, `events.jsonl`); `load(dir)` reads it
back; `RunRecord` is also the `ChannelSource` the verdict's measurements are computed from.
(The telemetry issue replaces the file format with MCAP; this interface stays.)
"""

from __future__ import annotations

import hashlib
import json
import math
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bench.errors import UserInputError
from bench.files import ordinary_mode, write_text

GROUPS = ("plant", "sensors", "actuators", "telemetry")
DIRECTIONS = {"to_firmware": 0, "from_firmware": 1}
RECORD_FILE = "record.npz"
ARCHIVE_FILE = "run.mcap"
TIMING_FILE = "timing.npz"
EVENTS_FILE = "events.jsonl"


class RecordError(UserInputError):
    """A run folder whose record is missing or unreadable."""


@dataclass
class _Group:
    names: tuple[str, ...]
    t: list = field(default_factory=list)
    rows: list = field(default_factory=list)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(self.t, dtype=np.float64)
        rows = np.asarray(self.rows, dtype=np.float64).reshape(len(self.rows), len(self.names))
        return t, rows


class RunRecord:
    def __init__(self, units: dict[str, str] | None = None, choices: dict[str, dict] | None = None):
        self._groups: dict[str, _Group] = {}
        self._frozen: dict[str, tuple[np.ndarray, dict[str, np.ndarray]]] = {}
        self.frames_t: list[float] = []
        self.frames_dir: list[int] = []
        self.frames_bytes: list[bytes] = []
        self.events: list[dict] = []
        self.timing: dict[str, list] = {}
        self.scalars: dict[str, float] = {}
        self.units = dict(units or {})
        self._choices = dict(choices or {})

    # -- writing ----------------------------------------------------------------------------------
    def declare(self, group: str, names) -> None:
        self._groups[group] = _Group(tuple(names))

    def add(self, group: str, t: float, row) -> None:
        g = self._groups[group]
        g.t.append(t)
        g.rows.append(row)

    def frame(self, t: float, direction: str, payload: bytes) -> None:
        self.frames_t.append(t)
        self.frames_dir.append(DIRECTIONS[direction])
        self.frames_bytes.append(bytes(payload))

    def event(self, t: float, kind: str, **info) -> None:
        self.events.append({"t": t, "kind": kind, **info})

    def time(self, name: str, value: float) -> None:
        self.timing.setdefault(name, []).append(value)

    # -- reading ----------------------------------------------------------------------------------
    def group(self, group: str) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        if group in self._frozen:
            return self._frozen[group]
        g = self._groups[group]
        t, rows = g.arrays()
        return t, {n: rows[:, i] for i, n in enumerate(g.names)}

    def group_names(self, group: str) -> tuple[str, ...]:
        if group in self._frozen:
            return tuple(self._frozen[group][1])
        return self._groups[group].names

    def groups(self) -> list[str]:
        return [g for g in GROUPS if g in self._groups or g in self._frozen]

    def channel(self, ref: str) -> tuple[np.ndarray, np.ndarray]:
        group, _, name = ref.partition(".")
        if group not in self._groups and group not in self._frozen:
            raise KeyError(ref)
        t, cols = self.group(group)
        if name not in cols:
            raise KeyError(ref)
        return t, cols[name]

    def unit(self, ref: str) -> str:
        self.channel(ref)
        return self.units.get(ref, "")

    def scalar(self, ref: str) -> float:
        return self.scalars[ref]

    def choices(self, ref: str) -> dict:
        return self._choices.get(ref, {})

    def frames(self) -> list[tuple[float, str, bytes]]:
        names = {v: k for k, v in DIRECTIONS.items()}
        return [(t, names[d], b) for t, d, b in zip(self.frames_t, self.frames_dir, self.frames_bytes)]

    # -- the deterministic part ---------------------------------------------------------------------
    def _arrays(self) -> dict[str, np.ndarray]:
        out: dict[str, np.ndarray] = {}
        for g in self.groups():
            t, cols = self.group(g)
            out[f"{g}/t"] = t
            for n, v in cols.items():
                out[f"{g}/{n}"] = v
        out["frames/t"] = np.asarray(self.frames_t, dtype=np.float64)
        out["frames/dir"] = np.asarray(self.frames_dir, dtype=np.uint8)
        lengths = np.asarray([len(b) for b in self.frames_bytes], dtype=np.uint32)
        out["frames/len"] = lengths
        out["frames/bytes"] = np.frombuffer(b"".join(self.frames_bytes), dtype=np.uint8).copy()
        return out

    def digest(self) -> str:
        """SHA-256 over every bench-time array (names, dtypes, bytes) and the events."""
        h = hashlib.sha256()
        for k, v in sorted(self._arrays().items()):
            h.update(k.encode())
            h.update(str(v.dtype).encode())
            h.update(np.ascontiguousarray(v).tobytes())
        h.update(json.dumps(self.events, sort_keys=True, default=str).encode())
        return h.hexdigest()

    # -- files ---------------------------------------------------------------------------------------
    def save(self, out_dir) -> None:
        out_dir = Path(out_dir)
        meta = {"units": self.units, "choices": {k: {str(c): n for c, n in v.items()}
                                                   for k, v in self._choices.items()},
                "scalars": self.scalars}
        arrays = self._arrays()
        arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
        _atomic_npz(out_dir / RECORD_FILE, arrays)
        _atomic_npz(out_dir / TIMING_FILE, {k: np.asarray(v, dtype=np.float64)
                                            for k, v in self.timing.items()})
        write_text(out_dir / EVENTS_FILE, "".join(json.dumps(e, default=_jsonable) + "\n"
                                                   for e in self.events))

    @classmethod
    def load(cls, run_dir) -> "RunRecord":
        run_dir = Path(run_dir)
        path = run_dir / RECORD_FILE
        if not path.is_file():   # (bench.record.load_run also reads a folder holding only run.mcap)
            raise RecordError(f"{run_dir}: no {RECORD_FILE} (not a run folder, or the run did not "
                              f"get as far as recording)")
        data = _read_npz(path, "record")
        try:
            meta = json.loads(bytes(data.pop("meta")).decode())
        except (KeyError, ValueError, UnicodeDecodeError) as exc:
            raise RecordError(f"{path}: not a bench record (its metadata: {exc})") from None
        rec = cls(meta.get("units"), {k: {int(c): n for c, n in v.items()}
                                      for k, v in meta.get("choices", {}).items()})
        rec.scalars = meta.get("scalars", {})
        for g in GROUPS:
            if f"{g}/t" in data:
                cols = {k.split("/", 1)[1]: v for k, v in data.items()
                        if k.startswith(g + "/") and k != f"{g}/t"}
                rec._frozen[g] = (data[f"{g}/t"], cols)
        lens = data.get("frames/len", np.zeros(0, np.uint32))
        blob = data.get("frames/bytes", np.zeros(0, np.uint8)).tobytes()
        offs = np.concatenate([[0], np.cumsum(lens)]).astype(np.int64)
        rec.frames_t = data.get("frames/t", np.zeros(0)).tolist()
        rec.frames_dir = data.get("frames/dir", np.zeros(0, np.uint8)).tolist()
        rec.frames_bytes = [blob[offs[i]:offs[i + 1]] for i in range(len(lens))]
        ev = run_dir / EVENTS_FILE
        if ev.is_file():
            try:
                rec.events = [json.loads(line) for line in ev.read_text().splitlines() if line.strip()]
            except (ValueError, UnicodeDecodeError) as exc:
                raise RecordError(f"{ev}: not an events file ({exc})") from None
        tf = run_dir / TIMING_FILE
        if tf.is_file():
            rec.timing = {k: v.tolist() for k, v in _read_npz(tf, "timing file").items()}
        return rec


# what a damaged .npz raises: a cut-short or overwritten zip, a bad member, a pickle in disguise
_NPZ_ERRORS = (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error)


def _read_npz(path: Path, what: str) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except _NPZ_ERRORS as exc:
        raise RecordError(f"{path}: unreadable {what} ({type(exc).__name__}: {exc})") from None


def _jsonable(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return str(o)


def _atomic_npz(path: Path, arrays: dict) -> None:
    import os
    import tempfile
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **arrays)
        ordinary_mode(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
