"""The robot plant FMU, driven through fmpy's low-level API.

Loads either plant FMU (FMI 3.0 ``brachiator_plant.fmu`` or FMI 2.0 ``brachiator_plant_fmi2.fmu``),
extracts it once, instantiates it, and steps it with a fixed communication step. Names, not value
references, are the interface; the variables are those of docs/CONTRACTS.md, SI units.

    from bench.plant import Plant, default_fmu_path
    with Plant(default_fmu_path(fmi=3), step=1e-3, parameters={"Fc1": 0.2}) as p:
        p.set_inputs({"motor_duty": 0.1, "motor_enable": True})   # held until changed
        p.step()                                   # one communication step (or p.step(n=10))
        out = p.get(["theta1", "omega1"])          # dict name -> float (bool for Booleans)
        p.set_parameters({"Fc1": 0.3}); p.reset()  # parameters apply from the next reset
        run = p.simulate(2.0, inputs=lambda t, out: {"motor_duty": 0.2}, outputs=["theta2"])
        run["t"], run["theta2"]                    # numpy arrays

API summary
- ``Plant(fmu, step=1e-3, parameters=None, start_time=0.0, instance_name="plant")``: ``fmu`` is a
  ``.fmu`` file (extracted to a private temporary directory, removed on close) or an already
  extracted directory (left alone; several Plants may share one). The constructor initialises the
  FMU with ``parameters`` applied; a refused value raises :class:`FmuStatusError`.
- ``set_parameters(dict)``: stored overrides (``None`` drops one back to the FMU default), applied
  by the next ``reset()``. Unknown or non-parameter names raise :class:`UnknownVariableError`.
- ``set_inputs(dict)``: applied immediately, held (zero-order) over the following steps.
- ``inputs=`` / ``set_initial_inputs(dict)``: inputs set during initialisation (from the next
  reset), for initial states that depend on them (``gripper_cmd`` true: start gripped).
- ``step(n=1, dt=None, at=None)``: ``n`` communication steps of ``dt`` (default ``step``); ``at``
  overrides the claimed communication point (only for testing the FMU's own checks).
- ``get(names)`` -> dict; ``values(names)`` -> numpy array (a view reused by the next call with the
  same names: copy it to keep it). Value-reference arrays and ctypes buffers are cached per name
  list, so a batch of Float64 outputs is one ``getFloat64`` call and no per-step allocation.
- ``input_writer(names)`` / ``output_reader(names)``: the cached fast paths themselves.
- ``reset()``: back to the start time, parameters and initial inputs re-applied, every other
  input back to its start value.
- ``simulate(duration, inputs=None, outputs=None, every=1, progress=None)``: steps from the current
  state; ``inputs`` is a dict (applied once) or ``callable(t, outputs_dict) -> dict`` called before
  every step; returns dict name -> np.ndarray plus ``"t"``, sampled every ``every`` steps from the
  current time (first row = the state before the first step).
- ``variables`` (name -> :class:`Variable`), ``parameter_names``, ``input_names``,
  ``output_names``, ``log`` (the FMU's recent log messages), ``time``, ``fmi_version``.
- ``close()`` (idempotent; also the context manager's exit): terminate, free, remove extraction.

Errors: a non-OK FMI status (error/fatal/discard) raises :class:`FmuStatusError`, whose message
carries the FMU's log messages of that call; the instance then needs ``reset()``.
"""

from __future__ import annotations

import ctypes
import difflib
import math
import shutil
import tempfile
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException

REPO_ROOT = Path(__file__).resolve().parents[1]
FMU_DIST = REPO_ROOT / "plant_fmu" / "dist"
FMU_NAMES = {3: "brachiator_plant.fmu", 2: "brachiator_plant_fmi2.fmu"}
BUILD_HINT = "build it with `.venv/bin/python -m plant_fmu.build` (or `make fmu`)"

_STATUS_LABELS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]


class PlantError(Exception):
    """Base class of every error raised by the plant wrapper."""


class FmuNotFoundError(PlantError, FileNotFoundError):
    """The plant FMU file is missing."""


class UnknownVariableError(PlantError, LookupError):
    """A variable name the FMU does not have (or of the wrong causality)."""


class FmuStatusError(PlantError):
    """An FMI call returned error, fatal or discard; ``log`` holds the FMU's messages."""

    def __init__(self, function: str, status: int, log: Sequence[str], context: str = ""):
        self.function = function
        self.status = status
        self.log = list(log)
        label = _STATUS_LABELS[status] if 0 <= status < len(_STATUS_LABELS) else str(status)
        where = f" ({context})" if context else ""
        text = "; ".join(self.log) if self.log else "the FMU logged nothing"
        super().__init__(f"{function} returned {label}{where}: {text}")

    @property
    def reason(self) -> str:
        """What the FMU said, for a user: its messages without the "[LEVEL] category: " prefix."""
        return "; ".join(line.split(": ", 1)[-1] for line in self.log) or str(self)


def default_fmu_path(fmi: int = 3) -> Path:
    """Path of the built plant FMU for FMI version 3 or 2; raises FmuNotFoundError if missing."""
    if fmi not in FMU_NAMES:
        raise ValueError(f"fmi must be 2 or 3, not {fmi!r}")
    path = FMU_DIST / FMU_NAMES[fmi]
    if not path.is_file():
        raise FmuNotFoundError(f"plant FMU {path} not found: {BUILD_HINT}")
    return path


# --- variables -------------------------------------------------------------------------------

_KIND_OF_TYPE = {
    "Float64": "real", "Real": "real",
    "Boolean": "bool",
    "Int32": "int", "Integer": "int", "Enumeration": "int",
}


@dataclass(frozen=True)
class Variable:
    """One FMU variable as the model description declares it."""

    name: str
    vr: int
    type: str  # as declared: Float64/Real, Boolean, Int32/Integer, ...
    kind: str  # "real" | "bool" | "int" | "other"
    causality: str
    variability: str
    unit: str | None
    start: str | None
    description: str | None
    min: str | None
    max: str | None

    def convert(self, value) -> float | bool | int:
        """``value`` as this variable's Python type; raises PlantError for an unusable value."""
        what = f"{self.causality} {self.name!r} ({self.type})"
        if self.kind == "real":  # NaN/Inf pass: refusing them is the FMU's job (and tested)
            try:
                return float(value)
            except (TypeError, ValueError):
                raise PlantError(f"{what}: {value!r} is not a number") from None
        if self.kind == "bool":
            if isinstance(value, str):
                low = value.strip().lower()
                if low in ("1", "true", "yes", "on"):
                    return True
                if low in ("0", "false", "no", "off"):
                    return False
                raise PlantError(f"{what}: {value!r} is not a Boolean (use true/false or 1/0)")
            if isinstance(value, (bool, np.bool_)):
                return bool(value)
            try:
                f = float(value)
            except (TypeError, ValueError):
                raise PlantError(f"{what}: {value!r} is not a Boolean") from None
            if f not in (0.0, 1.0):
                raise PlantError(f"{what}: {value!r} is not a Boolean (use 0 or 1)")
            return f == 1.0
        if self.kind == "int":
            try:
                f = float(value)
            except (TypeError, ValueError):
                raise PlantError(f"{what}: {value!r} is not an integer") from None
            if not math.isfinite(f) or f != int(f):
                raise PlantError(f"{what}: {value!r} is not an integer")
            return int(f)
        raise PlantError(f"{what}: variables of type {self.type} are not supported")

    def default(self) -> float | bool | int | None:
        """The start value as a Python value, or None if there is none."""
        if self.start is None or self.kind == "other":
            return None
        return self.convert(self.start)


def read_variables(fmu: str | Path) -> dict[str, Variable]:
    """The variables of an FMU file or extracted directory, without instantiating it."""
    return _variables(read_model_description(str(fmu)))


def _variables(model_description) -> dict[str, Variable]:
    out = {}
    for v in model_description.modelVariables:
        unit = v.unit
        if unit is None and v.declaredType is not None:
            unit = getattr(v.declaredType, "unit", None)
        out[v.name] = Variable(
            name=v.name, vr=int(v.valueReference), type=v.type,
            kind=_KIND_OF_TYPE.get(v.type, "other"), causality=v.causality,
            variability=v.variability, unit=unit, start=v.start, description=v.description,
            min=v.min, max=v.max,
        )
    return out


# --- FMI version back-ends: the same few raw calls, status checked, log attached ----------------

class _Backend:
    """Raw FMI calls for one instance. Subclasses bind fmpy's typed functions."""

    real_t = ctypes.c_double
    int_t = ctypes.c_int32
    bool_t: type

    def __init__(self, owner: "Plant"):
        self._owner = owner

    def fail(self, exc: FMICallException, context: str = "") -> FmuStatusError:
        return FmuStatusError(exc.function, exc.status, self._owner._take_log(), context)

    def _bind(self, name: str):
        """The C function fmpy loaded for ``name`` (argtypes set; returns the status).

        Calling it directly skips fmpy's per-call bookkeeping on the hot path; the status is
        checked by the caller. Falls back to fmpy's checked method if fmpy changes inside.
        """
        fns = getattr(self.fmu, "_functions", None)
        raw = fns.get(name) if isinstance(fns, dict) else None
        if raw is not None:
            return raw
        method = getattr(self.fmu, name)
        return lambda *args: method(*args) or 0

    def _bind_access(self, names: dict[str, tuple[str, str]]):
        self._get = {k: (self._bind(g), g) for k, (g, _) in names.items()}
        self._set = {k: (self._bind(s), s) for k, (_, s) in names.items()}

    # the same calls in both FMI versions (fmpy names them alike)
    def exit_init(self):
        self.fmu.exitInitializationMode()

    def reset(self):
        self.fmu.reset()

    def terminate(self):
        self.fmu.terminate()

    def free(self):
        self.fmu.freeInstance()


class _Fmi3Backend(_Backend):
    bool_t = ctypes.c_bool

    def __init__(self, owner, unzipdir, md, instance_name):
        super().__init__(owner)
        from fmpy.fmi3 import FMU3Slave

        self.fmu = FMU3Slave(guid=md.guid, unzipDirectory=str(unzipdir),
                             modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        self.fmu.instantiate(visible=False, loggingOn=True, logMessage=owner._log_callback3)
        self._inst = self.fmu.component
        self._bind_access({"real": ("fmi3GetFloat64", "fmi3SetFloat64"),
                           "bool": ("fmi3GetBoolean", "fmi3SetBoolean"),
                           "int": ("fmi3GetInt32", "fmi3SetInt32")})
        self._doStep = self._bind("fmi3DoStep")
        self._event, self._terminate = ctypes.c_bool(), ctypes.c_bool()
        self._early, self._last = ctypes.c_bool(), ctypes.c_double()
        self._refs = (ctypes.byref(self._event), ctypes.byref(self._terminate),
                      ctypes.byref(self._early), ctypes.byref(self._last))

    def get(self, kind, vrs, n, buf):
        fn, name = self._get[kind]
        status = fn(self._inst, vrs, n, buf, n)
        if status > 1:
            raise FMICallException(name, status)

    def set(self, kind, vrs, n, buf):
        fn, name = self._set[kind]
        status = fn(self._inst, vrs, n, buf, n)
        if status > 1:
            raise FMICallException(name, status)

    def enter_init(self, start_time):
        self.fmu.enterInitializationMode(startTime=start_time)

    def do_step(self, t, h) -> bool:
        e, term, early, last = self._refs
        status = self._doStep(self._inst, t, h, True, e, term, early, last)
        if status > 1:
            raise FMICallException("fmi3DoStep", status)
        return self._terminate.value


class _Fmi2Backend(_Backend):
    int_t = ctypes.c_int
    bool_t = ctypes.c_int

    def __init__(self, owner, unzipdir, md, instance_name):
        super().__init__(owner)
        from fmpy import calloc, free
        from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE,
                               fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                               fmi2CallbackLoggerTYPE)
        from fmpy.logging import addLoggerProxy

        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipdir),
                             modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        # the callbacks must outlive the instance: keep them on self
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(owner._log_callback2)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(self._callbacks))  # formats the variadic message in C
        self.fmu.instantiate(visible=False, callbacks=self._callbacks, loggingOn=True)
        self._inst = self.fmu.component
        self._bind_access({"real": ("fmi2GetReal", "fmi2SetReal"),
                           "bool": ("fmi2GetBoolean", "fmi2SetBoolean"),
                           "int": ("fmi2GetInteger", "fmi2SetInteger")})
        self._doStep = self._bind("fmi2DoStep")

    def get(self, kind, vrs, n, buf):
        fn, name = self._get[kind]
        status = fn(self._inst, vrs, n, buf)
        if status > 1:
            raise FMICallException(name, status)

    def set(self, kind, vrs, n, buf):
        fn, name = self._set[kind]
        status = fn(self._inst, vrs, n, buf)
        if status > 1:
            raise FMICallException(name, status)

    def enter_init(self, start_time):
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()

    def do_step(self, t, h) -> bool:
        status = self._doStep(self._inst, t, h, 1)
        if status > 1:
            raise FMICallException("fmi2DoStep", status)
        return False


# --- cached batch access -----------------------------------------------------------------------

def _typed_groups(backend: _Backend, variables: Sequence[Variable]) -> list[tuple]:
    """One batch per FMI type present: (kind, value references, count, ctypes buffer, positions
    of its variables in ``variables``)."""
    ctype = {"real": backend.real_t, "bool": backend.bool_t, "int": backend.int_t}
    groups = []
    for kind in ("real", "bool", "int"):
        idx = [i for i, v in enumerate(variables) if v.kind == kind]
        if idx:
            vrs = (ctypes.c_uint * len(idx))(*[variables[i].vr for i in idx])
            groups.append((kind, vrs, len(idx), (ctype[kind] * len(idx))(), idx))
    return groups


class OutputReader:
    """Reads a fixed list of variables in one FMI call per type into reused buffers."""

    def __init__(self, plant: "Plant", names: Sequence[str]):
        self.names = tuple(names)
        variables = [plant._lookup(n) for n in self.names]
        self._plant = plant
        self._backend = plant._backend
        self._out = np.empty(len(self.names), dtype=np.float64)
        kinds = {v.kind for v in variables}
        # (kind, vr array, n, ctypes buffer, numpy view, positions)
        self._groups = [(kind, vrs, n, buf, np.ctypeslib.as_array(buf), np.array(idx))
                        for kind, vrs, n, buf, idx in _typed_groups(plant._backend, variables)]
        for v in variables:
            if v.kind == "other":
                raise PlantError(f"{v.name!r} has type {v.type}, which the wrapper cannot read")
        # all Float64: the ctypes buffer is the output, in the caller's order, no copy
        self._direct = kinds == {"real"}
        if self._direct:
            self._out = self._groups[0][4]
        self._convert = [{"bool": bool, "int": int}.get(v.kind, float) for v in variables]

    def read(self) -> np.ndarray:
        """Current values as float64 (a reused buffer: copy it to keep it)."""
        backend = self._backend
        try:
            for kind, vrs, n, buf, view, pos in self._groups:
                backend.get(kind, vrs, n, buf)
                if not self._direct:
                    self._out[pos] = view
        except FMICallException as exc:
            raise backend.fail(exc, f"reading {', '.join(self.names)}") from None
        return self._out

    def read_dict(self) -> dict:
        return {name: convert(x) for name, convert, x
                in zip(self.names, self._convert, self.read().tolist())}


class InputWriter:
    """Writes a fixed list of variables in one FMI call per type from reused buffers."""

    def __init__(self, plant: "Plant", names: Sequence[str], variables: Sequence[Variable]):
        self.names = tuple(names)
        self._vars = list(variables)
        self._plant = plant
        self._backend = plant._backend
        # (kind, vrs, n, buf, positions)
        self._groups = [(kind, vrs, n, buf, tuple(idx))
                        for kind, vrs, n, buf, idx in _typed_groups(plant._backend, self._vars)]

    def write(self, values: Sequence) -> None:
        """Set the variables to ``values`` (same order as ``names``), converted per type."""
        vars_ = self._vars
        backend = self._backend
        for kind, vrs, n, buf, idx in self._groups:
            if kind == "real":
                for j, i in enumerate(idx):
                    v = values[i]
                    buf[j] = v if type(v) is float else vars_[i].convert(v)
            elif kind == "bool":
                for j, i in enumerate(idx):
                    v = values[i]
                    buf[j] = v if type(v) is bool else vars_[i].convert(v)
            else:
                for j, i in enumerate(idx):
                    buf[j] = vars_[i].convert(values[i])
            try:
                backend.set(kind, vrs, n, buf)
            except FMICallException as exc:
                self._plant._state = "error"
                shown = ", ".join(f"{vars_[i].name}={values[i]!r}" for i in idx)
                raise backend.fail(exc, f"setting {shown}") from None


# --- the plant ------------------------------------------------------------------------------------

class Plant:
    """One instance of the plant FMU. See the module docstring for the API."""

    def __init__(self, fmu: str | Path, step: float = 1e-3,
                 parameters: Mapping[str, object] | None = None, start_time: float = 0.0,
                 instance_name: str = "plant", inputs: Mapping[str, object] | None = None):
        self._closed = True  # until fully constructed, close() has nothing to undo
        self._backend = None
        self._tmpdir: Path | None = None
        fmu = Path(fmu)
        if not fmu.exists():
            raise FmuNotFoundError(f"plant FMU {fmu} not found: {BUILD_HINT}")
        if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
            raise PlantError(f"step must be a positive number of seconds, not {step!r}")
        self.path = fmu
        self.step_size = float(step)
        self.start_time = float(start_time)
        self.model_description = read_model_description(str(fmu))
        if self.model_description.coSimulation is None:
            raise PlantError(f"{fmu} is not a co-simulation FMU")
        self.fmi_version = int(self.model_description.fmiVersion.split(".")[0])
        self.variables = _variables(self.model_description)
        self.parameter_names = [n for n, v in self.variables.items() if v.causality == "parameter"]
        self.input_names = [n for n, v in self.variables.items() if v.causality == "input"]
        self.output_names = [n for n, v in self.variables.items() if v.causality == "output"]
        self._log: deque[str] = deque(maxlen=200)
        self._log_mark = 0  # messages before this index were already reported
        self._log_count = 0
        self._overrides: dict[str, object] = {}
        self._initial_inputs: dict[str, object] = {}
        self._readers: dict[tuple, OutputReader] = {}
        self._writers: dict[tuple, InputWriter] = {}
        self.time = self.start_time
        self._state = "new"  # new | stepping | error | terminated | closed
        if parameters:
            self.set_parameters(parameters)
        if inputs:
            self.set_initial_inputs(inputs)

        if fmu.is_dir():
            unzipdir = fmu
        else:
            self._tmpdir = Path(tempfile.mkdtemp(prefix="brachiator_plant_"))
            unzipdir = Path(extract(str(fmu), unzipdir=str(self._tmpdir)))
        self._closed = False
        try:
            cls = _Fmi3Backend if self.fmi_version == 3 else _Fmi2Backend
            if self.fmi_version not in (2, 3):
                raise PlantError(f"{fmu}: FMI {self.model_description.fmiVersion} not supported")
            self._backend = cls(self, unzipdir, self.model_description, instance_name)
            self._initialize()
        except BaseException:
            self.close()
            raise

    # logging -------------------------------------------------------------------------------
    def _record(self, status: int, category: bytes | None, message: bytes | None) -> None:
        try:
            label = _STATUS_LABELS[status] if 0 <= status < len(_STATUS_LABELS) else str(status)
            text = message.decode("utf-8", "replace") if message else ""
            cat = category.decode("utf-8", "replace") if category else ""
            self._log.append(f"[{label}] {cat + ': ' if cat else ''}{text}")
            self._log_count += 1
        except Exception:  # never let an exception cross the C boundary
            pass

    def _log_callback3(self, env, status, category, message):
        self._record(status, category, message)

    def _log_callback2(self, env, instance_name, status, category, message):
        self._record(status, category, message)

    def _take_log(self) -> list[str]:
        """Messages logged since the last report (at most the ring buffer's size)."""
        fresh = min(self._log_count - self._log_mark, len(self._log))
        self._log_mark = self._log_count
        return list(self._log)[len(self._log) - fresh:] if fresh else []

    @property
    def log(self) -> list[str]:
        """The FMU's most recent log messages (up to 200)."""
        return list(self._log)

    # names ---------------------------------------------------------------------------------
    def _lookup(self, name: str, causality: str | None = None) -> Variable:
        var = self.variables.get(name)
        if var is None or (causality is not None and var.causality != causality):
            pool = (self.variables if causality is None else
                    [n for n, v in self.variables.items() if v.causality == causality])
            close = difflib.get_close_matches(str(name), list(pool), n=5, cutoff=0.6)
            kind = causality or "variable"
            if var is not None:
                msg = f"{name!r} is a {var.causality}, not a {kind}"
            else:
                msg = f"the plant FMU has no {kind} {name!r}"
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise UnknownVariableError(f"{msg}{hint} (see `bench plant info`)")
        return var

    # parameters and inputs -----------------------------------------------------------------
    def set_parameters(self, values: Mapping[str, object]) -> None:
        """Store parameter overrides (None drops one); they apply from the next reset()."""
        self._store(self._overrides, values, "parameter")

    def set_initial_inputs(self, values: Mapping[str, object]) -> None:
        """Inputs to set during initialisation (None drops one), from the next reset() on.

        For states that depend on an input at t = 0, e.g. ``gripper_cmd`` true at
        initialisation starts the free gripper closed (caught if the line is in its jaw).
        """
        self._store(self._initial_inputs, values, "input")

    def _store(self, into: dict, values: Mapping[str, object], causality: str) -> None:
        """Check every name and value first (all or nothing), then apply; None drops a name."""
        checked = {}
        for name, value in values.items():
            var = self._lookup(name, causality)
            checked[name] = None if value is None else var.convert(value)
        for name, value in checked.items():
            if value is None:
                into.pop(name, None)
            else:
                into[name] = value

    @property
    def parameters(self) -> dict[str, object]:
        """Every parameter's value for the next reset: defaults with the overrides applied."""
        out = {n: self.variables[n].default() for n in self.parameter_names}
        out.update(self._overrides)
        return out

    def input_writer(self, names: Sequence[str]) -> InputWriter:
        key = tuple(names)
        writer = self._writers.get(key)
        if writer is None:
            writer = InputWriter(self, key, [self._lookup(n, "input") for n in key])
            self._writers[key] = writer
        return writer

    def set_inputs(self, values: Mapping[str, object]) -> None:
        """Set inputs now; they hold over the following steps."""
        self._require("stepping", "set inputs")
        self.input_writer(tuple(values)).write(tuple(values.values()))

    # outputs -------------------------------------------------------------------------------
    def output_reader(self, names: Sequence[str]) -> OutputReader:
        key = tuple(names)
        reader = self._readers.get(key)
        if reader is None:
            reader = OutputReader(self, key)
            self._readers[key] = reader
        return reader

    def get(self, names: Iterable[str] | str) -> dict:
        """Current values of ``names`` (any causality) as dict name -> float/bool/int."""
        if isinstance(names, str):
            names = (names,)
        self._require_open()
        return self.output_reader(tuple(names)).read_dict()

    def values(self, names: Sequence[str]) -> np.ndarray:
        """Current values as a float64 array (reused buffer: copy to keep)."""
        self._require_open()
        return self.output_reader(tuple(names)).read()

    # life cycle ----------------------------------------------------------------------------
    def _require_open(self):
        if self._closed:
            raise PlantError("the plant is closed")

    def _require(self, state: str, doing: str):
        self._require_open()
        if self._state != state:
            why = {"error": "an FMI call failed; call reset() first",
                   "terminated": "the FMU ended the simulation; call reset() first"}
            raise PlantError(f"cannot {doing}: {why.get(self._state, 'plant is ' + self._state)}")

    def _initialize(self) -> None:
        backend = self._backend
        self._take_log()
        try:
            if self._overrides:
                names = tuple(self._overrides)
                # exact parameters are set in the Instantiated state, before initialisation
                InputWriter(self, names, [self.variables[n] for n in names]).write(
                    tuple(self._overrides.values()))
            backend.enter_init(self.start_time)
            if self._initial_inputs:
                names = tuple(self._initial_inputs)
                InputWriter(self, names, [self.variables[n] for n in names]).write(
                    tuple(self._initial_inputs.values()))
            backend.exit_init()
        except FMICallException as exc:
            self._state = "error"
            given = {**self._overrides, **self._initial_inputs}
            raise backend.fail(exc, "initialising with " + (
                ", ".join(f"{k}={v!r}" for k, v in given.items()) or "defaults")) from None
        except FmuStatusError:
            self._state = "error"
            raise
        self.time = self.start_time
        self._state = "stepping"

    def reset(self) -> None:
        """Back to the start time and initial state; parameter overrides re-applied."""
        self._require_open()
        try:
            self._backend.reset()
        except FMICallException as exc:
            self._state = "error"
            raise self._backend.fail(exc, "reset") from None
        self._initialize()

    def _ended(self, t: float) -> PlantError:
        """The FMU asked to stop at ``t``: the plant is terminated until reset()."""
        self._state = "terminated"
        self.time = t
        return PlantError(f"the FMU ended the simulation at t = {t:.6g} s: "
                          + ("; ".join(self._take_log()) or "no message"))

    def step(self, n: int = 1, dt: float | None = None, at: float | None = None) -> None:
        """Advance ``n`` communication steps of ``dt`` (default: the step size)."""
        self._require("stepping", "step")
        h = self.step_size if dt is None else dt
        backend = self._backend
        t = self.time if at is None else at
        try:
            for _ in range(n):
                if backend.do_step(t, h):
                    raise self._ended(t + h)
                t += h
        except FMICallException as exc:
            self._state = "error"
            raise backend.fail(exc, f"step from t = {t:.9g} s by {h:.9g} s") from None
        self.time = t

    def simulate(self, duration: float, inputs=None, outputs: Sequence[str] | None = None,
                 every: int = 1, progress: Callable[[float], None] | None = None) -> dict:
        """Step ``duration`` seconds from the current state; see the module docstring."""
        self._require("stepping", "simulate")
        n_steps = int(round(duration / self.step_size))
        if not duration > 0 or n_steps < 1:
            raise PlantError(f"duration must be at least one step ({self.step_size} s), "
                             f"not {duration!r}")
        if not (isinstance(every, int) and every >= 1):
            raise PlantError(f"every must be a positive integer, not {every!r}")
        names = tuple(self.output_names if outputs is None else outputs)
        reader = self.output_reader(names)
        n_rows = n_steps // every + 1
        data = np.empty((n_rows, len(names)))
        times = np.empty(n_rows)
        call = inputs if callable(inputs) else None
        if inputs is not None and call is None:
            self.set_inputs(inputs)
        writer = None
        backend = self._backend
        h = self.step_size
        t = self.time
        data[0] = reader.read()
        times[0] = t
        row = 1
        tick = max(1, n_steps // 100)
        try:
            for k in range(1, n_steps + 1):
                if call is not None:
                    u = call(t, reader.read_dict())
                    if u:
                        if writer is None or writer.names != tuple(u):
                            writer = self.input_writer(tuple(u))
                        writer.write(tuple(u.values()))
                if backend.do_step(t, h):
                    t += h
                    raise self._ended(t)
                t += h
                if k % every == 0:
                    data[row] = reader.read()
                    times[row] = t
                    row += 1
                if progress is not None and k % tick == 0:
                    progress(k / n_steps)
        except FMICallException as exc:
            self._state = "error"
            raise backend.fail(exc, f"step at t = {t:.9g} s") from None
        finally:
            self.time = t
        result = {"t": times[:row].copy()}
        for i, name in enumerate(names):
            result[name] = data[:row, i].copy()
        return result

    def close(self) -> None:
        """Terminate and free the instance, remove the extraction. Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        backend, self._backend = self._backend, None
        try:
            if backend is not None:
                if self._state == "stepping":
                    try:
                        backend.terminate()
                    except FMICallException:
                        pass
                try:
                    backend.free()
                except FMICallException:
                    pass
        finally:
            self._state = "closed"
            self._readers.clear()
            self._writers.clear()
            if self._tmpdir is not None:
                shutil.rmtree(self._tmpdir, ignore_errors=True)

    def __enter__(self) -> "Plant":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    def __repr__(self) -> str:
        return (f"Plant({str(self.path)!r}, FMI {self.fmi_version}, step={self.step_size}, "
                f"t={self.time:.6g}, {self._state})")
