"""SensorSuite: every sensor of the robot, from one plant sample (or a batch) to a sensor frame.

    suite = SensorSuite(seed=1, faults=load_faults("scenario.toml"))
    frame = suite.sample(plant_outputs, t)          # dict signal name -> int (raw counts)
    frames = suite.measure(plant_arrays, t_array)   # dict signal name -> int64 ndarray
    si = suite.to_si(frame)                          # counts -> SI, through the same scales

Sensor-level faults (bench.faults) are applied here, each only inside its window: noise scaling
and SI bias before quantisation, then count bias, spikes, IR false positives, stuck-at and
drop-outs on the counts. Each sensor and each fault draws from its own Generator spawned from the
seed, so a frame does not depend on how samples are batched or which other faults exist.

sample() is the per-frame fast path of the HIL loop: plain-float model inputs, one affine map
for the whole frame with the scales folded in (written out as Python by bench.sensors.frame_code,
the matrix product's counts bit for bit), and noise drawn from the sensors' Generators in
blocks of rows ahead of use (_NoiseBlocks). The Generators draw row after row whatever the block
size, so sample() and measure() give the same counts for the same seed (tested); only code that
draws from a member model's Generator directly (suite.imu1.measure(...)) would see the rows the
suite has already drawn.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, is_dataclass

import numpy as np

import bench.faults as _faults
from bench.sensors.base import as_time, spawn_generators
from bench.sensors.current_monitor import CurrentMonitor, CurrentMonitorParams
from bench.sensors.encoder import Encoder, EncoderParams
from bench.sensors.frame_code import INPUT_LIMIT, CompiledFrame
from bench.sensors.imu import Imu, ImuParams
from bench.sensors.ir_line import IrLineSensor, IrParams
from bench.sensors.potentiometer import Potentiometer, PotParams
from bench.sensors.ranges import SensorParamError, checked_within
from bench.sensors.scale import Scale, ScaleSet
from bench.signals import CURRENT, ENCODER, IR, POT, SIGNAL_UNITS
from bench.sensors.vibration import ServoVibrationParams


@dataclass
class SuiteParams:
    """Every sensor model's parameters (a scenario's [sensors])."""

    imu1: ImuParams = field(default_factory=lambda: ImuParams(link=1))
    imu2: ImuParams = field(default_factory=lambda: ImuParams(link=2))
    vibration: ServoVibrationParams = field(default_factory=ServoVibrationParams)
    encoder: EncoderParams = field(default_factory=EncoderParams)
    pot: PotParams = field(default_factory=PotParams)
    ir: IrParams = field(default_factory=IrParams)
    current: CurrentMonitorParams = field(default_factory=CurrentMonitorParams)


def override(params, values: Mapping, where: str = "sensors"):
    """Apply a nested mapping (e.g. a scenario's [sensors] table) to a params dataclass in place."""
    if not isinstance(values, Mapping):
        raise ValueError(f"{where}: must be a table, got {values!r}")
    known = {f.name: f for f in fields(params)}
    for key, value in values.items():
        if key not in known:
            raise ValueError(f"{where}.{key}: unknown sensor parameter; expected one of "
                             + ", ".join(known))
        current = getattr(params, key)
        if is_dataclass(current):
            override(current, value, f"{where}.{key}")
            continue
        if isinstance(current, tuple):
            value = _as_tuple(value, current, f"{where}.{key}")
        elif isinstance(current, bool):
            if not isinstance(value, bool):
                raise ValueError(f"{where}.{key}: must be true or false, got {value!r}")
        elif current is None:
            pass
        elif isinstance(current, (int, float)) and (isinstance(value, bool)
                                                    or not isinstance(value, (int, float))):
            raise ValueError(f"{where}.{key}: must be a number, got {value!r}")
        elif isinstance(current, int) and isinstance(value, float) and value.is_integer():
            value = int(value)  # `bits = 12.0`: a whole number, as the scenario's integers
        setattr(params, key, value)  # ranges: bench.sensors.ranges, when the suite is built
    return params


def _as_tuple(value, like: tuple, where: str):
    if not isinstance(value, (list, tuple)) or len(value) != len(like):
        raise ValueError(f"{where}: must be a list of {len(like)}, got {value!r}")
    if any(not isinstance(l, tuple) and (isinstance(v, bool) or not isinstance(v, (int, float)))
           for v, l in zip(value, like)):
        raise ValueError(f"{where}: must be a list of {len(like)} numbers, got {value!r}")
    return tuple(_as_tuple(v, l, where) if isinstance(l, tuple) else float(v)
                 for v, l in zip(value, like))


# Plant outputs the suite reads (gripper_pos also gates the servo vibration).
PLANT_OUTPUTS = ("theta1", "theta2", "imu1_fx", "imu1_fy", "imu1_wz", "imu2_fx", "imu2_fy",
                 "imu2_wz", "motor_current", "line_dist", "gripper_pos")
# Read when present (the IR beam near the obstacle, a gripper on the line): a per-frame caller
# that passes only what the models read passes PLANT_OUTPUTS + PLANT_OPTIONAL.
PLANT_OPTIONAL = ("line_along", "holding_b")


class _NoiseBlocks:
    """Every model's white noise (SI, columns in the suite's signal order), drawn in blocks.

    `si` holds the block; `scaled` the same rows in counts with the frame's offset folded in
    (si / lsb + offset), for the per-frame path. Rows are handed out once, in order.
    """

    ROWS = 256

    def __init__(self, models, lsb: np.ndarray, offset: np.ndarray, tolerance):
        self.models, self.lsb, self.offset, self.tolerance = models, lsb, offset, tolerance
        self.si = self.scaled = np.empty((0, len(lsb)))
        self._rows: list[list[float]] | None = []  # `scaled` as lists, made once a block, on use
        self.tol = self.top = 0.0  # the compiled frame's tolerance for this block (frame_code)
        self.next = 0
        self._ahead: list[np.ndarray] = []   # blocks drawn ahead (draw_ahead), in order

    def _draw(self, n: int) -> np.ndarray:
        t = np.zeros(n)  # white noise: independent of the sample times
        return np.concatenate([m.noise_matrix(t) for m in self.models], axis=1)

    def _fresh(self) -> np.ndarray:
        """The block after those held: the first drawn ahead, else drawn now."""
        return self._ahead.pop(0) if self._ahead else self._draw(self.ROWS)

    def draw_ahead(self, n: int, in_use: int) -> None:
        """While a block of frames runs on the native lane's thread, reading up to `in_use` rows
        of `scaled` from `next` on: the blocks that hold n rows after those, drawn now and kept
        aside (ensure, refill and take hand them out first: the same rows in the same order).
        `si`, `scaled` and `next` are left alone: the lane is reading them."""
        left = len(self.si) - self.next - in_use + self.ROWS * len(self._ahead)
        while left < n:
            self._ahead.append(self._draw(self.ROWS))
            left += self.ROWS

    def row(self) -> int:
        """Index (into si / scaled / rows) of the next row."""
        i = self.next
        if i >= len(self.scaled):
            self.refill()
            i = 0
        self.next = i + 1
        return i

    def refill(self) -> None:
        """The next block (when this one is used up: the native lane asks for it too)."""
        self._hold(self._fresh())

    def ensure(self, n: int) -> None:
        """At least n rows from `next` on (a block the native lane runs on its thread): when fewer
        are left, the blocks that refill() would draw next (drawn ahead, or now) are held after
        them, one by one — the same rows in the same order; the tolerance is the one of the rows
        held (a bound for each of them, as a block's is)."""
        left = len(self.si) - self.next
        if left >= n:
            return
        pieces = [self.si[self.next:]]
        while left < n:
            pieces.append(self._fresh())
            left += self.ROWS
        self._hold(np.concatenate(pieces))

    def _hold(self, si: np.ndarray) -> None:
        self.si = si
        self.scaled = self.si / self.lsb + self.offset
        self._rows = None
        self.tol = self.tolerance(self.scaled)
        self.top = 1.0 - self.tol
        self.next = 0

    @property
    def rows(self) -> list[list[float]]:
        """The block's rows of `scaled` as lists (the per-frame path's; the native lane reads
        `scaled` itself)."""
        if self._rows is None:
            self._rows = self.scaled.tolist()
        return self._rows

    def take(self, n: int) -> np.ndarray:
        """The next n rows (SI), a fresh array."""
        rest = self.si[self.next:self.next + n]
        self.next += len(rest)
        if len(rest) == n:
            return rest.copy()
        if self._ahead:   # rows drawn ahead come first: held as the block, then taken
            self.ensure(n - len(rest))
            return np.concatenate([rest, self.take(n - len(rest))])
        return np.concatenate([rest, self._draw(n - len(rest))])


class _FaultState:
    """Per-fault state: its Generator and, for `stuck` without a value, the latched counts."""

    def __init__(self, fault: "_faults.Fault", rng: np.random.Generator):
        self.fault, self.rng, self.latched = fault, rng, {}


class SensorSuite:
    def __init__(self, params: SuiteParams | None = None, seed=0, faults=(), *,
                 checked: bool = False):
        """checked: `params` passed bench.sensors.ranges.check already (a resolved scenario's)."""
        self.params = params or SuiteParams()
        p = self.params
        ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        model_ss, fault_ss = ss.spawn(2)
        s = model_ss.spawn(6)
        # every parameter in its range (bench.sensors.ranges), named by its path: once, here
        with checked_within(p, checked):
            self.imu1 = Imu("imu1", p.imu1, p.vibration, s[0])
            self.imu2 = Imu("imu2", p.imu2, p.vibration, s[1])
            self.encoder = Encoder(p.encoder, s[2])
            self.pot = Potentiometer(p.pot, s[3])
            self.ir = IrLineSensor(p.ir, s[4])
            self.current = CurrentMonitor(p.current, s[5])
        self.models = (self.imu1, self.imu2, self.encoder, self.pot, self.ir, self.current)
        self.scales: dict[str, Scale] = {n: sc for m in self.models for n, sc in m.scales.items()}
        _check_wire(self.scales)  # and every register within the wire's range
        self._scaleset = ScaleSet(self.scales)
        faults = list(faults)
        if faults and isinstance(faults[0], Mapping):
            faults = _faults.parse_faults(faults)
        self.faults = _faults.sensor_faults(faults)
        gens = spawn_generators(fault_ss, max(len(self.faults), 1))
        self._fstate = [_FaultState(f, g) for f, g in zip(self.faults, gens)]
        self._names = tuple(self.scales)
        self._index = {n: i for i, n in enumerate(self._names)}
        self._last: dict[str, int] = {}
        self._prepare_frame_path()

    def _prepare_frame_path(self) -> None:
        """The per-frame map: one matrix from every model's frame inputs to the whole frame,
        in SI (A, c) and in counts before flooring (A / lsb, (c - si_zero) / lsb + 0.5 + zero)."""
        maps = [m.frame_map() for m in self.models]
        rows = sum(a.shape[0] for a, _ in maps)
        a_si, r = np.zeros((rows, len(self._names))), 0
        col = 0
        for a, _ in maps:
            a_si[r:r + a.shape[0], col:col + a.shape[1]] = a
            r, col = r + a.shape[0], col + a.shape[1]
        ss = self._scaleset
        self._a_si, self._c_si = a_si, np.concatenate([c for _, c in maps])
        self._a_counts = a_si / ss.lsb
        offset = (self._c_si - ss.si_zero) / ss.lsb + 0.5 + ss.zero
        self._lo, self._hi = ss.lo.astype(float), ss.hi.astype(float)
        self._clipped = np.empty(len(self._names))  # _quantised()'s work row
        # Wrapping registers (the encoder) are wrapped from the unclipped value, in Python ints.
        self._wraps = [(i, int(ss.lo[i]), int(ss.hi[i]), int(ss.span[i]))
                       for i in np.flatnonzero(ss.wrap)]
        self._compiled = CompiledFrame(self._names, self._a_counts, ss.lo, ss.hi,
                                       [(i, span) for i, _, _, span in self._wraps])
        self._noise = _NoiseBlocks(self.models, ss.lsb, offset, self._compiled.tolerance)
        self._inputs = [m.frame_inputs for m in self.models]
        self._windows = [(st.fault.start, st.fault.end) for st in self._fstate]
        self._holds = any(st.fault.kind == "dropout" for st in self._fstate)
        self._plans: dict[tuple[int, ...], _FramePlan] = {}

    @classmethod
    def from_scenario(cls, scenario: Mapping, seed=0, plant_parameters: Mapping | None = None,
                      *, checked: bool = False):
        """A suite from a parsed scenario (tomllib dict): its [sensors] overrides and [[faults]].

        `plant_parameters` (the plant's values by name) supply the facts the plant owns: T_ambient
        (K) for both IMUs' ambient temperature, obstacle_x/_length/_height for the IR beam; the
        scenario's [sensors] table still wins. Errors: ValueError naming the parameter path, or
        bench.faults.FaultSpecError naming the fault table and field.
        """
        params = SuiteParams()
        plant = plant_parameters or {}
        if "T_ambient" in plant:
            params.imu1.temp.ambient_c = params.imu2.temp.ambient_c = plant["T_ambient"] - 273.15
        for key in ("obstacle_x", "obstacle_length", "obstacle_height"):
            if key in plant:
                setattr(params.ir, key, float(plant[key]))
        override(params, scenario.get("sensors", {}))
        return cls(params=params, seed=seed, faults=_faults.parse_faults(scenario.get("faults")),
                   checked=checked)

    @property
    def signals(self) -> tuple[str, ...]:
        return tuple(self.scales)

    def reset(self) -> None:
        for m in self.models:
            m.reset()
        for st in self._fstate:
            st.latched.clear()
        self._last.clear()

    def to_si(self, counts: Mapping[str, object]) -> dict[str, object]:
        return {n: self.scales[n].to_si(c) for n, c in counts.items() if n in self.scales}

    def sample(self, plant: Mapping[str, float], t: float) -> dict[str, int]:
        """One sensor frame (raw counts as Python ints) from one plant sample at time t.

        The per-frame fast path; the same counts as measure() of the same samples."""
        try:
            t = float(t)
            u = []
            for inputs in self._inputs:
                u += inputs(plant, t)
        except (KeyError, TypeError, ValueError):  # missing or non-scalar output: the
            return dict(zip(self._names, self._measure(plant, t)[0].tolist()))  # general path
        within = sum(map(abs, u)) <= INPUT_LIMIT  # False for a NaN or inf as well
        if not within:
            total = sum(u)
            if total - total != 0.0:  # a NaN or inf input: the general path names the signal
                return dict(zip(self._names, self._measure(plant, t)[0].tolist()))
        if self._windows and any(s <= t < e for s, e in self._windows):
            return self._faulty_frame(u, t)
        noise = self._noise
        i = noise.row()  # first: it may draw a new block
        frame = self._compiled.frame(u, noise.rows[i], noise.tol, noise.top) if within else None
        if frame is None:  # near a whole count (or beyond INPUT_LIMIT): the matrix product
            v = np.array(u) @ self._a_counts
            v += noise.scaled[i]
            frame = dict(zip(self._names, self._quantised(v)))
        if self._holds:  # a later dropout window holds the last delivered value
            self._last = dict(frame)
        return frame

    def _quantised(self, v: np.ndarray) -> list[int]:
        """Counts (Python ints) from v = SI / lsb + 0.5 + zero, not yet floored.

        Clipped before it is floored: the limits are whole numbers, so the counts are the same
        as flooring first, and a wrapping register needs its unclipped value only at a limit."""
        c = self._clipped
        np.minimum(v, self._hi, out=c)
        np.maximum(c, self._lo, out=c)
        np.floor(c, out=c)
        counts = c.astype(np.int64).tolist()
        for i, lo, hi, span in self._wraps:
            if counts[i] == lo or counts[i] == hi:  # saturated: the counter wraps instead
                counts[i] = (math.floor(v[i]) - lo) % span + lo
        return counts

    def _faulty_frame(self, u: list[float], t: float) -> dict[str, int]:
        """One frame while some fault is active: _apply_faults' effects for one sample, in the
        same order, drawing the same rows from each fault's Generator (so measure()'s counts)."""
        active = tuple(k for k, (s, e) in enumerate(self._windows) if s <= t < e)
        plan = self._plans.get(active) or self._plan(active)
        v = np.array(u) @ self._a_counts
        i = self._noise.row()  # first: it may draw a new block
        v += self._noise.scaled[i]
        if plan.gain is not None:  # noise_scale: factor - 1 more of the noise
            v += plan.gain * (self._noise.si[i] / self._scaleset.lsb)
        if plan.shift is not None:  # bias in SI, in counts
            v += plan.shift
        counts = self._quantised(v)
        for effect in plan.effects:
            effect(counts)
        frame = dict(zip(self._names, counts))
        self._last = dict(frame)
        return frame

    def measure(self, plant: Mapping[str, object], t) -> dict[str, np.ndarray]:
        """Sensor frames for plant samples at times t (ascending), faults applied."""
        mat = self._measure(plant, t)
        return {n: mat[:, i] for i, n in enumerate(self._names)}

    def _measure(self, plant: Mapping[str, object], t) -> np.ndarray:
        t = as_time(t)
        missing = [k for k in PLANT_OUTPUTS if k not in plant]
        if missing:
            raise KeyError(f"plant sample lacks {', '.join(missing)} (the sensor models read "
                           f"{', '.join(PLANT_OUTPUTS)})")
        if len(t) > 1 and np.any(np.diff(t) < 0):
            raise ValueError("measure(): times must be ascending (faults hold state in time)")
        x = np.concatenate([m.clean_matrix(plant, t) for m in self.models], axis=1)
        noise = self._noise.take(len(t))
        if not self._fstate:
            return self._scaleset.quantise(x + noise)
        return self._apply_faults(x, noise, t)

    def _apply_faults(self, x: np.ndarray, noise: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Counts (samples, signals) from clean SI x and noise at times t, faults applied."""
        masks = {id(st): (t >= st.fault.start) & (t < st.fault.end) for st in self._fstate}
        for st in self._fstate:
            f, cols = st.fault, self._cols(st.fault.signals)
            if f.kind == "noise_scale":
                noise[:, cols] *= np.where(masks[id(st)], f["factor"], 1.0)[:, None]
        x = x + noise
        for st in self._fstate:
            f = st.fault
            if f.kind == "bias" and "value" in f.params:
                x[:, self._cols(f.signals)] += (masks[id(st)] * f["value"])[:, None]
        mat = self._scaleset.quantise(x)
        self._count_faults(mat, masks, ("bias", "spike", "ir_false_positive"))
        self._count_faults(mat, masks, ("stuck",))
        self._count_faults(mat, masks, ("dropout",))
        self._last = dict(zip(self._names, mat[-1].tolist()))
        return mat

    # -- per-frame fault effects: what _apply_faults does, for one sample ------------------------
    def _plan(self, active: tuple[int, ...]) -> "_FramePlan":
        """The effects of one set of active faults (cached: the set changes rarely)."""
        n = len(self._names)
        gain, shift = np.ones(n), np.zeros(n)
        states = [self._fstate[k] for k in active]
        for st in states:
            f, cols = st.fault, self._cols(st.fault.signals)
            if f.kind == "noise_scale":
                gain[cols] *= f["factor"]
            elif f.kind == "bias" and "value" in f.params:
                shift[cols] += f["value"] / self._scaleset.lsb[cols]
        effects = [self._frame_effect(st) for kinds in _COUNT_STAGES for st in states
                   if st.fault.kind in kinds and not (st.fault.kind == "bias"
                                                       and "counts" not in st.fault.params)]
        plan = _FramePlan(gain - 1.0 if np.any(gain != 1.0) else None,
                          shift if np.any(shift != 0.0) else None, effects)
        self._plans[active] = plan
        return plan

    def _frame_effect(self, st: _FaultState):
        """A function applying one count-level fault to a frame's counts (a list, in place)."""
        f = st.fault
        names = (IR,) if f.kind == "ir_false_positive" else f.signals
        cols = [(self._index[n], n, self.scales[n]) for n in names]
        limit = _limit_int
        if f.kind == "bias":
            def effect(c, d=f["counts"]):
                for i, _, sc in cols:
                    c[i] = limit(sc, c[i] + d)
        elif f.kind == "spike":
            steps = [(i, sc, f["counts"] if "counts" in f.params
                      else _si_delta_counts(sc, f["magnitude"])) for i, _, sc in cols]
            sign = {"positive": 1, "negative": -1}.get(f["sign"])

            def effect(c, p=f["probability"]):
                u = st.rng.random(2)  # the batch path's row for this sample
                if u[0] < p:
                    s = sign if sign is not None else (-1 if u[1] < 0.5 else 1)
                    for i, sc, step in steps:
                        c[i] = limit(sc, c[i] + s * step)
        elif f.kind == "ir_false_positive":
            sc = self.scales[IR]
            level = limit(sc, f["counts"] if "counts" in f.params else self.ir.blocked_counts)

            def effect(c, p=f["probability"], i=self._index[IR]):
                if st.rng.random(2)[0] < p:
                    c[i] = level
        elif f.kind == "stuck":
            def effect(c):
                for i, name, sc in cols:
                    if "counts" in f.params:
                        c[i] = limit(sc, f["counts"])
                    elif "value" in f.params:
                        c[i] = int(sc.to_counts(f["value"], name))
                    else:  # the first in-window reading, latched
                        c[i] = st.latched.setdefault(name, c[i])
        else:  # dropout
            def effect(c, p=f["probability"], zero=f["mode"] == "zero"):
                if st.rng.random(2)[0] < p:
                    for i, name, _ in cols:
                        c[i] = 0 if zero else self._last.get(name, c[i])
        return effect

    def _cols(self, names) -> list[int]:
        return [self._index[n] for n in names]

    def _count_faults(self, mat: np.ndarray, masks, kinds: tuple[str, ...]) -> None:
        """Apply the count-level faults of `kinds` to the counts matrix, column by column."""
        for st in self._fstate:
            f = st.fault
            if f.kind not in kinds:
                continue
            mask = masks[id(st)]
            if not mask.any():
                continue
            names = (IR,) if f.kind == "ir_false_positive" else f.signals
            if f.kind in ("spike", "dropout", "ir_false_positive"):
                # One draw (a row: hit, sign) per in-window sample, shared by the fault's
                # signals; rows keep the stream independent of how samples are batched.
                u = st.rng.random((int(mask.sum()), 2))
                hit = np.zeros_like(mask)
                hit[mask] = u[:, 0] < f["probability"]
                if f.kind == "spike":
                    sign = {"positive": 1, "negative": -1}.get(f["sign"])
                    spike_sign = np.zeros(len(mask), dtype=np.int64)
                    spike_sign[mask] = np.where(u[:, 1] < 0.5, -1, 1) if sign is None else sign
            for name in names:
                sc, col = self.scales[name], self._index[name]
                c = mat[:, col]
                if f.kind == "bias" and "counts" in f.params:
                    c = sc.limit(c + mask * f["counts"])
                elif f.kind == "spike":
                    step = f["counts"] if "counts" in f.params else _si_delta_counts(sc, f["magnitude"])
                    c = sc.limit(c + hit * spike_sign * step)
                elif f.kind == "ir_false_positive":
                    level = f["counts"] if "counts" in f.params else self.ir.blocked_counts
                    c = np.where(hit, sc.limit(level), c)
                elif f.kind == "stuck":
                    c = np.where(mask, self._stuck_value(st, name, sc, c, mask), c)
                elif f.kind == "dropout":
                    c = self._dropout(name, c, hit, f["mode"])
                mat[:, col] = c

    @staticmethod
    def _stuck_value(st: _FaultState, name: str, sc: Scale, c: np.ndarray, mask) -> int:
        f = st.fault
        if "counts" in f.params:
            return int(sc.limit(f["counts"]))
        if "value" in f.params:
            return int(sc.to_counts(f["value"], name))
        if name not in st.latched:  # stuck at whatever the sensor read when the fault began
            st.latched[name] = int(c[np.argmax(mask)])
        return st.latched[name]

    def _dropout(self, name: str, c: np.ndarray, hit: np.ndarray, mode: str) -> np.ndarray:
        if mode == "zero":
            return np.where(hit, 0, c)
        # Hold: a dropped sample repeats the last delivered value (forward fill across calls).
        prev = self._last.get(name)
        vals = np.concatenate([[c[0] if prev is None else prev], c])
        keep = np.concatenate([[True], ~hit])
        idx = np.maximum.accumulate(np.where(keep, np.arange(len(keep)), 0))
        return vals[idx][1:]


# The count-level fault kinds in the order _apply_faults applies them.
_COUNT_STAGES = (("bias", "spike", "ir_false_positive"), ("stuck",), ("dropout",))


@dataclass
class _FramePlan:
    """The active sensor faults of a frame, as factors and shifts per signal."""

    gain: np.ndarray | None  # per signal: noise factor - 1 (None: no noise_scale active)
    shift: np.ndarray | None  # per signal: SI bias in counts (None: none active)
    effects: list  # count-level effects, in _apply_faults' order


def _limit_int(sc: Scale, c: int) -> int:
    """Scale.limit for one Python int."""
    if sc.wrap:
        return (c - sc.lo) % (sc.hi - sc.lo + 1) + sc.lo
    return min(max(c, sc.lo), sc.hi)


def _si_delta_counts(sc: Scale, delta: float) -> int:
    """An SI step as a whole number of counts (at least one, at most the register's span)."""
    span = sc.hi - sc.lo + 1
    n = int(np.clip(np.round(delta / sc.lsb), 1 - span, span - 1))
    return n if n != 0 else (1 if delta / sc.lsb > 0 else -1)


def _check_wire(scales: Mapping[str, Scale]) -> None:
    """Every register within the protocol's raw range of its signal (else the encoding to the wire
    fails mid-run), blamed on the width parameter that made it."""
    width = {ENCODER: ("encoder", "bits"), POT: ("pot", "bits"), IR: ("ir", "adc_bits"),
             CURRENT: ("current", "adc_bits")}
    for problem in protocol_mismatches(scales):
        signal, _, reason = problem.partition(": ")
        raise SensorParamError(width.get(signal, (signal,)), f"{signal} {reason}")


def signal_units() -> dict[str, str]:
    """SI unit of each signal's converted value (the table is bench.signals')."""
    return dict(SIGNAL_UNITS)


def protocol_mismatches(scales: Mapping[str, Scale]) -> list[str]:
    """Where the sensor registers do not fit the wire: names missing from the protocol's sensor
    frame, or register limits outside its raw range (protocols/brachiator.dbc is the source)."""
    from protocols import codec

    wire = set(codec.signals("sensors")) - {"bench_time_us", "seq"}
    problems = [f"{n}: not in the protocol's sensor frame" for n in scales if n not in wire]
    problems += [f"{n}: in the protocol's sensor frame, not produced by the sensors"
                 for n in sorted(wire - set(scales))]
    for n, sc in scales.items():
        if n in wire:
            lo, hi = codec.signal_range("sensors", n)
            if sc.lo < lo or sc.hi > hi:
                problems.append(f"{n}: register [{sc.lo}, {sc.hi}] exceeds the wire's [{lo}, {hi}]")
    return problems
