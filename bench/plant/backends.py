"""Raw FMI calls for one instance of either FMU version: the same few calls, status checked,
the FMU's log attached to every failure. Nothing here knows parameter names or the lifecycle."""

from __future__ import annotations

import ctypes
from collections import deque
from pathlib import Path

from fmpy.fmi1 import FMICallException

from bench.plant.errors import FmuStatusError, status_label

__all__ = ["FMICallException", "FmuLog", "open_backend"]


class FmuLog:
    """The FMU's recent log messages (a ring buffer) and which of them were already reported."""

    def __init__(self, size: int = 200):
        self._lines: deque[str] = deque(maxlen=size)
        self._count = 0
        self._mark = 0  # messages before this count were already reported

    def record(self, status: int, category: bytes | None, message: bytes | None) -> None:
        try:
            text = message.decode("utf-8", "replace") if message else ""
            cat = category.decode("utf-8", "replace") if category else ""
            self._lines.append(f"[{status_label(status)}] {cat + ': ' if cat else ''}{text}")
            self._count += 1
        except Exception:  # never let an exception cross the C boundary
            pass

    def callback3(self, env, status, category, message):
        self.record(status, category, message)

    def callback2(self, env, instance_name, status, category, message):
        self.record(status, category, message)

    def take(self) -> list[str]:
        """Messages logged since the last take (at most the ring buffer's size)."""
        fresh = min(self._count - self._mark, len(self._lines))
        self._mark = self._count
        return list(self._lines)[len(self._lines) - fresh:] if fresh else []

    @property
    def lines(self) -> list[str]:
        return list(self._lines)

    def clear(self) -> None:
        """Forget every message (an instance restarted as a new one)."""
        self._lines.clear()
        self._mark = self._count


class _Backend:
    """Raw FMI calls for one instance. Subclasses bind fmpy's typed functions."""

    real_t = ctypes.c_double
    int_t = ctypes.c_int32
    bool_t: type

    def __init__(self, log: FmuLog):
        self.log = log

    def fail(self, exc: FMICallException, context: str = "",
             kind: type[FmuStatusError] = FmuStatusError) -> FmuStatusError:
        return kind(exc.function, exc.status, self.log.take(), context)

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


# fmi3DoStep with its four out-pointers as plain addresses: ctypes then skips the pointer-type
# checks of fmpy's prototype on every step (≈ 0.5 µs of a loop frame's doStep call)
_DO_STEP_3 = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                              ctypes.c_bool, *(ctypes.c_void_p,) * 4)


class _Fmi3Backend(_Backend):
    bool_t = ctypes.c_bool

    def __init__(self, log, unzipdir, md, instance_name):
        super().__init__(log)
        from fmpy.fmi3 import FMU3Slave

        self.fmu = FMU3Slave(guid=md.guid, unzipDirectory=str(unzipdir),
                             modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        self.fmu.instantiate(visible=False, loggingOn=True, logMessage=log.callback3)
        self._inst = self.fmu.component
        self._bind_access({"real": ("fmi3GetFloat64", "fmi3SetFloat64"),
                           "bool": ("fmi3GetBoolean", "fmi3SetBoolean"),
                           "int": ("fmi3GetInt32", "fmi3SetInt32")})
        self._event, self._terminate = ctypes.c_bool(), ctypes.c_bool()
        self._early, self._last = ctypes.c_bool(), ctypes.c_double()
        outs = (self._event, self._terminate, self._early, self._last)
        raw = self._bind("fmi3DoStep")
        if isinstance(raw, ctypes._CFuncPtr):  # the same C function (self.fmu keeps it loaded)
            self._doStep = _DO_STEP_3(ctypes.cast(raw, ctypes.c_void_p).value)
            self._refs = tuple(ctypes.addressof(o) for o in outs)
        else:
            self._doStep, self._refs = raw, tuple(ctypes.byref(o) for o in outs)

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
        """One doStep; True when the FMU asks to terminate."""
        e, term, early, last = self._refs
        status = self._doStep(self._inst, t, h, True, e, term, early, last)
        if status > 1:
            raise FMICallException("fmi3DoStep", status)
        return self._terminate.value


class _Fmi2Backend(_Backend):
    int_t = ctypes.c_int
    bool_t = ctypes.c_int

    def __init__(self, log, unzipdir, md, instance_name):
        super().__init__(log)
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
        self._callbacks.logger = fmi2CallbackLoggerTYPE(log.callback2)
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


def open_backend(fmi_version: int, log: FmuLog, unzipdir: Path, model_description,
                 instance_name: str) -> _Backend:
    """Instantiate the FMU (version 2 or 3) in ``unzipdir``, logging into ``log``."""
    cls = {3: _Fmi3Backend, 2: _Fmi2Backend}[fmi_version]
    return cls(log, unzipdir, model_description, instance_name)
