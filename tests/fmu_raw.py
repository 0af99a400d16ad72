"""A bare fmpy instance of the plant FMU for tests that need what bench.plant does not expose
(FMU state get/set/serialisation, the FMI error state). FMI 3.0 and 2.0 behind one interface."""

from __future__ import annotations

import ctypes
import shutil
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException  # noqa: F401  (re-exported for the tests)


class RawPlant:
    """One instantiated plant; `init(params, inputs)` then `step()`; `close()` frees it."""

    def __init__(self, path: Path, fmi: int, name: str = "raw"):
        md = read_model_description(str(path))
        self.fmi = fmi
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.kind = {v.name: ("bool" if v.type == "Boolean" else "real") for v in md.modelVariables}
        self.outputs = [v.name for v in md.modelVariables if v.causality == "output"]
        self.dir = extract(str(path))
        self.log: list[str] = []
        self.time = 0.0
        if fmi == 3:
            from fmpy.fmi3 import FMU3Slave

            self.fmu = FMU3Slave(guid=md.guid, unzipDirectory=self.dir,
                                 modelIdentifier=md.coSimulation.modelIdentifier,
                                 instanceName=name)
            self.fmu.instantiate(loggingOn=True, logMessage=self._log3)
        else:
            from fmpy import calloc, free
            from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE,
                                   fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                                   fmi2CallbackLoggerTYPE)
            from fmpy.logging import addLoggerProxy

            self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.dir,
                                 modelIdentifier=md.coSimulation.modelIdentifier,
                                 instanceName=name)
            self._cb = fmi2CallbackFunctions()
            self._cb.logger = fmi2CallbackLoggerTYPE(self._log2)
            self._cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            self._cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            addLoggerProxy(ctypes.byref(self._cb))
            self.fmu.instantiate(callbacks=self._cb, loggingOn=True)

    def _log3(self, env, status, category, message):
        self.log.append(message.decode(errors="replace") if message else "")

    def _log2(self, env, name, status, category, message):
        self.log.append(message.decode(errors="replace") if message else "")

    # values ----------------------------------------------------------------------------------
    def set(self, values: dict) -> None:
        for name, value in values.items():
            vr = [self.vr[name]]
            if self.kind[name] == "bool":
                self.fmu.setBoolean(vr, [bool(value)])
            elif self.fmi == 3:
                self.fmu.setFloat64(vr, [float(value)])
            else:
                self.fmu.setReal(vr, [float(value)])

    def get(self, names) -> list:
        names = list(names)
        reals = [n for n in names if self.kind[n] == "real"]
        bools = [n for n in names if self.kind[n] == "bool"]
        got = {}
        if reals:
            vrs = [self.vr[n] for n in reals]
            vals = self.fmu.getFloat64(vrs) if self.fmi == 3 else self.fmu.getReal(vrs)
            got.update(zip(reals, vals))
        if bools:
            got.update(zip(bools, (bool(b) for b in self.fmu.getBoolean([self.vr[n] for n in bools]))))
        return [got[n] for n in names]

    # life cycle ------------------------------------------------------------------------------
    def init(self, params: dict | None = None, inputs: dict | None = None, t0: float = 0.0):
        self.set(params or {})
        if self.fmi == 3:
            self.fmu.enterInitializationMode(startTime=t0)
        else:
            self.fmu.setupExperiment(startTime=t0)
            self.fmu.enterInitializationMode()
        self.set(inputs or {})
        self.fmu.exitInitializationMode()
        self.time = t0

    def step(self, h: float = 1e-3, at: float | None = None) -> None:
        t = self.time if at is None else at
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        self.time = t + h

    def get_state(self):
        return self.fmu.getFMUState()

    def set_state(self, state, time: float) -> None:
        self.fmu.setFMUState(state)
        self.time = time

    def free_state(self, state) -> None:
        self.fmu.freeFMUState(state)

    def serialize(self, state) -> bytes:
        return self.fmu.serializeFMUState(state)

    def deserialize(self, data: bytes):
        return self.fmu.deserializeFMUState(data)

    def reset(self) -> None:
        self.fmu.reset()

    def close(self) -> None:
        try:
            self.fmu.freeInstance()
        finally:
            shutil.rmtree(self.dir, ignore_errors=True)
