"""`Plant`: one instance of the plant FMU behind names, SI values and an explicit lifecycle."""

from __future__ import annotations

import atexit
import os
import math
import shutil
import tempfile
from pathlib import Path
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np

import bench.plant.simulation as _simulation
from bench.plant.backends import FMICallException, FmuLog, open_backend
from bench.plant.batch import InputWriter, OutputReader
from bench.plant.errors import (FmuNotFoundError, FmuStatusError, InitializationRefused,
                                PlantError)
from bench.plant.lifecycle import Lifecycle, Phase
from bench.plant.locate import BUILD_HINT
from bench.plant.variables import (Variable, described, file_version, lookup,
                                   read_description)


_EXTRACTED: dict[tuple[str, int, int], Path] = {}
_TEMPORARY: list[Path] = []   # this process's own extractions, removed at exit


def _extracted(key: tuple[str, int, int]) -> Path:
    """The extracted folder of an FMU file version, shared by this process's instances (the
    binary is loaded from there; a new folder per instance would load a new copy of it): the one
    kept beside the FMU (_kept_extraction), or where that cannot be written, one per process in
    a temporary folder removed at exit."""
    folder = _EXTRACTED.get(key)
    if folder is None or not folder.is_dir():
        folder = _kept_extraction(key)
        if folder is None:
            tmp = Path(tempfile.mkdtemp(prefix="brachiator_plant_"))
            if not _TEMPORARY:
                atexit.register(_remove_extractions)
            folder = _unzip(key[0], tmp)
            _TEMPORARY.append(folder)
        _EXTRACTED[key] = folder
    return folder


def kept_extraction_dir(fmu: str | Path) -> Path:
    """Where the extractions of an FMU's versions are kept: `.NAME.extracted/` beside it."""
    fmu = Path(fmu)
    return fmu.parent / f".{fmu.name}.extracted"


def _kept_extraction(key: tuple[str, int, int]) -> Path | None:
    """The version's extraction kept beside the FMU, as its description is (bench.plant.
    variables): made by the first process that needs it, in a fresh folder renamed into place
    once whole (a reader never sees half of one, two writers keep one), the other versions'
    removed. A run then neither imports zipfile nor unpacks the binary. None where the FMU's
    folder cannot be written (the caller extracts into a temporary folder)."""
    path, mtime, size = key
    top = kept_extraction_dir(path)
    final = top / f"{mtime}-{size}"
    if final.is_dir():
        return final
    try:
        top.mkdir(exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".partial-", dir=top))
    except OSError:
        return None
    try:
        _unzip(path, tmp)
        os.chmod(tmp, 0o755)   # mkdtemp's is the owner's alone; the FMU's readers are everyone's
        os.rename(tmp, final)
    except OSError:   # another process renamed its copy first (or the disk is full): use theirs
        shutil.rmtree(tmp, ignore_errors=True)
        return final if final.is_dir() else None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    for old in top.iterdir():   # earlier versions (a running process keeps what it mapped),
        # and what a process that died while extracting left (another may be extracting now)
        if old != final and (not old.name.startswith(".partial-") or _stale(old)):
            shutil.rmtree(old, ignore_errors=True)
    return final


def _stale(folder: Path, age_s: float = 600.0) -> bool:
    import time
    try:
        return time.time() - folder.stat().st_mtime > age_s
    except OSError:
        return False


def _unzip(fmu: str, into: Path) -> Path:
    """Extract the FMU archive into `into`, refusing the member names fmpy's extract refuses
    (backslashes, drive letters, absolute paths)."""
    import zipfile
    with zipfile.ZipFile(fmu) as zf:
        for name in zf.namelist():
            if "\\" in name or ":" in name or name.startswith("/"):
                raise PlantError(f"{fmu}: the archive holds an illegal path {name!r}")
        zf.extractall(into)
    return into


def _remove_extractions() -> None:
    for folder in _TEMPORARY:
        shutil.rmtree(folder, ignore_errors=True)
    _TEMPORARY.clear()
    _EXTRACTED.clear()


class Plant:
    """One instance of the plant FMU. See the package docstring (bench.plant) for the API."""

    def __init__(self, fmu: str | Path, step: float = 1e-3,
                 parameters: Mapping[str, object] | None = None, start_time: float = 0.0,
                 instance_name: str = "plant", inputs: Mapping[str, object] | None = None):
        self._life = Lifecycle()
        self._backend = None
        fmu = Path(fmu)
        if not fmu.exists():
            raise FmuNotFoundError(f"plant FMU {fmu} not found: {BUILD_HINT}")
        if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
            raise PlantError(f"step must be a positive number of seconds, not {step!r}")
        self.path = fmu
        self.step_size = float(step)
        self.start_time = float(start_time)
        key = file_version(fmu) if fmu.is_file() else None
        # read once per file version (and kept on disk: bench.plant.variables), shared read-only
        # by the instances; an extracted folder is read each time
        self.model_description = described(*key) if key else read_description(fmu)
        if self.model_description.coSimulation is None:
            raise PlantError(f"{fmu} is not a co-simulation FMU")
        self.fmi_version = int(self.model_description.fmiVersion.split(".")[0])
        if self.fmi_version not in (2, 3):
            raise PlantError(f"{fmu}: FMI {self.model_description.fmiVersion} not supported")
        self.variables: dict[str, Variable] = dict(self.model_description.variables)
        self.parameter_names = [n for n, v in self.variables.items() if v.causality == "parameter"]
        self.input_names = [n for n, v in self.variables.items() if v.causality == "input"]
        self.output_names = [n for n, v in self.variables.items() if v.causality == "output"]
        self._log = FmuLog()
        self._overrides: dict[str, object] = {}
        self._initial_inputs: dict[str, object] = {}
        self._readers: dict[tuple, OutputReader] = {}
        self._writers: dict[tuple, InputWriter] = {}
        self.time = self.start_time
        if parameters:
            self.set_parameters(parameters)
        if inputs:
            self.set_initial_inputs(inputs)

        unzipdir = _extracted(key) if key else fmu
        try:
            self._backend = open_backend(self.fmi_version, self._log, unzipdir,
                                         self.model_description, instance_name)
            self._initialize()
        except BaseException:
            self.close()
            raise

    # lifecycle -----------------------------------------------------------------------------
    @property
    def phase(self) -> Phase:
        """Where the plant is in its lifecycle (bench.plant.Phase)."""
        return self._life.phase

    def require_stepping(self, doing: str) -> None:
        """PlantError saying why ``doing`` is impossible unless the plant is stepping."""
        self._life.require(Phase.STEPPING, doing)

    def _fail(self) -> None:
        self._life.move(Phase.FAILED)

    # logging -------------------------------------------------------------------------------
    @property
    def log(self) -> list[str]:
        """The FMU's most recent log messages (up to 200)."""
        return self._log.lines

    # names ---------------------------------------------------------------------------------
    def _lookup(self, name: str, causality: str | None = None) -> Variable:
        return lookup(self.variables, name, causality)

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

    def _writer_for(self, names: Sequence[str]) -> InputWriter:
        return InputWriter(self._backend, names, [self.variables[n] for n in names], self._fail)

    def input_writer(self, names: Sequence[str]) -> InputWriter:
        key = tuple(names)
        writer = self._writers.get(key)
        if writer is None:
            writer = InputWriter(self._backend, key, [self._lookup(n, "input") for n in key],
                                 self._fail)
            self._writers[key] = writer
        return writer

    def set_inputs(self, values: Mapping[str, object]) -> None:
        """Set inputs now; they hold over the following steps."""
        self.require_stepping("set inputs")
        self.input_writer(tuple(values)).write(tuple(values.values()))

    # outputs -------------------------------------------------------------------------------
    def output_reader(self, names: Sequence[str]) -> OutputReader:
        key = tuple(names)
        reader = self._readers.get(key)
        if reader is None:
            reader = OutputReader(self._backend, key, [self._lookup(n) for n in key])
            self._readers[key] = reader
        return reader

    def get(self, names: Iterable[str] | str) -> dict:
        """Current values of ``names`` (any causality) as dict name -> float/bool/int."""
        if isinstance(names, str):
            names = (names,)
        self._life.require_open()
        return self.output_reader(tuple(names)).read_dict()

    def values(self, names: Sequence[str]) -> np.ndarray:
        """Current values as a float64 array (reused buffer: copy to keep)."""
        self._life.require_open()
        return self.output_reader(tuple(names)).read()

    # initialisation, reset, stepping --------------------------------------------------------
    def _initialize(self) -> None:
        backend = self._backend
        self._log.take()
        try:
            if self._overrides:  # exact parameters are set before initialisation
                names = tuple(self._overrides)
                self._writer_for(names).write(tuple(self._overrides.values()))
            backend.enter_init(self.start_time)
            if self._initial_inputs:
                names = tuple(self._initial_inputs)
                self._writer_for(names).write(tuple(self._initial_inputs.values()))
            backend.exit_init()
        except FMICallException as exc:
            self._fail()
            given = {**self._overrides, **self._initial_inputs}
            raise backend.fail(exc, "initialising with " + (
                ", ".join(f"{k}={v!r}" for k, v in given.items()) or "defaults"),
                InitializationRefused) from None
        except FmuStatusError:
            if self._life.phase is not Phase.FAILED:
                self._fail()
            raise
        self.time = self.start_time
        self._life.move(Phase.STEPPING)

    def reset(self) -> None:
        """Back to the start time and initial state; parameter overrides re-applied."""
        self._life.require_open()
        try:
            self._backend.reset()
        except FMICallException as exc:
            self._fail()
            raise self._backend.fail(exc, "reset") from None
        self._initialize()

    def restart(self, parameters: Mapping[str, object]) -> None:
        """Back to the start as a new instance with exactly these parameter overrides (every
        other parameter at its default, the same initial inputs) would be, its log begun anew:
        many runs on one instance (a new one costs ~0.5 ms, the binary loaded again; a reset
        ~0.01 ms)."""
        overrides: dict[str, object] = {}
        self._store(overrides, parameters, "parameter")   # checked before anything changes
        self._life.require_open()
        self._overrides = overrides
        self._log.clear()
        self.reset()

    def _ended(self, t: float) -> PlantError:
        """The FMU asked to stop at ``t``: the plant is terminated until reset()."""
        self._life.move(Phase.TERMINATED)
        self.time = t
        return PlantError(f"the FMU ended the simulation at t = {t:.6g} s: "
                          + ("; ".join(self._log.take()) or "no message"))

    def step(self, n: int = 1, dt: float | None = None, at: float | None = None) -> None:
        """Advance ``n`` communication steps of ``dt`` (default: the step size); ``at``
        overrides the claimed communication point (only for testing the FMU's own checks)."""
        if self._life.phase is not Phase.STEPPING:
            self.require_stepping("step")
        h = self.step_size if dt is None else dt
        backend = self._backend
        t = self.time if at is None else at
        try:
            for _ in range(n):
                if backend.do_step(t, h):
                    raise self._ended(t + h)
                t += h
        except FMICallException as exc:
            raise self._step_failed(exc, t, h) from None
        self.time = t

    def _step_failed(self, exc: FMICallException, t: float, h: float) -> PlantError:
        """The error of a doStep from t by h the FMU refused (the plant enters its failed phase);
        the native lane's steps fail through here too (bench/loop/lane.py)."""
        self._fail()
        return self._backend.fail(exc, f"step from t = {t:.9g} s by {h:.9g} s")

    def simulate(self, duration: float, inputs=None, outputs: Sequence[str] | None = None,
                 every: int = 1, progress: Callable[[float], None] | None = None) -> dict:
        """Step ``duration`` seconds from the present state (bench.plant.simulation.simulate)."""
        return _simulation.simulate(self, duration, inputs, outputs, every, progress)

    # closing --------------------------------------------------------------------------------
    def close(self) -> None:
        """Terminate and free the instance. Safe to call twice."""
        if self._life.closed:
            return
        stepping = self._life.phase is Phase.STEPPING
        self._life.move(Phase.CLOSED)
        backend, self._backend = self._backend, None
        try:
            if backend is not None:
                if stepping:
                    try:
                        backend.terminate()
                    except FMICallException:
                        pass
                try:
                    backend.free()
                except FMICallException:
                    pass
        finally:
            self._readers.clear()
            self._writers.clear()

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
                f"t={self.time:.6g}, {self.phase.value})")
