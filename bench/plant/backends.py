"""Raw FMI calls for one instance of either FMU version: the same few calls, status checked,
the FMU's log attached to every failure. Nothing here knows parameter names or the lifecycle.

FMI 3.0 is bound here, through ctypes, to the dozen functions the bench calls (fmi3.h's
prototypes): fmpy's FMU3Slave takes an `inspect.signature` of its ~75 methods per instance, and
importing fmpy at all costs a run ~40 ms (attrs, its model-description reader) that a run with the
description cached beside the FMU (bench.plant.variables) does not otherwise need. FMI 2.0 keeps
fmpy's FMU2Slave (its logger callback is variadic: fmpy's C proxy formats the message).
"""

from __future__ import annotations

import ctypes
import os
import platform
import sys
from collections import deque
from pathlib import Path

from bench.plant.errors import FmuStatusError, PlantError, status_label

__all__ = ["FMICallException", "FmuLog", "open_backend"]


class FMICallException(Exception):
    """An FMI call returned a status above warning (as fmpy's exception of the same name)."""

    def __init__(self, function: str, status: int):
        super().__init__(f"{function} failed with status {status} ({status_label(status)}).")
        self.function = function
        self.status = status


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
    """Raw FMI calls for one instance: get/set by kind, do_step, the lifecycle calls."""

    real_t = ctypes.c_double
    int_t = ctypes.c_int32
    bool_t: type

    def __init__(self, log: FmuLog):
        self.log = log

    def fail(self, exc: FMICallException, context: str = "",
             kind: type[FmuStatusError] = FmuStatusError) -> FmuStatusError:
        return kind(exc.function, exc.status, self.log.take(), context)


def _checked(fn, name: str, *args) -> None:
    status = fn(*args)
    if status > 1:
        raise FMICallException(name, status)


_c = ctypes
_INST, _VRS, _N, _BOOL, _F64 = _c.c_void_p, _c.POINTER(_c.c_uint32), _c.c_size_t, _c.c_bool, _c.c_double
_LOG_3 = _c.CFUNCTYPE(None, _c.c_void_p, _c.c_int, _c.c_char_p, _c.c_char_p)
# fmi3.h's prototypes of the functions the bench calls: name -> (result, arguments). fmi3DoStep's
# four out-pointers are plain addresses: ctypes then skips a pointer-type check per argument on
# every step (≈ 0.5 µs of a loop frame's doStep call).
_FMI3 = {
    "fmi3InstantiateCoSimulation": (_c.c_void_p, (_c.c_char_p, _c.c_char_p, _c.c_char_p, _BOOL,
                                                  _BOOL, _BOOL, _BOOL, _VRS, _N, _c.c_void_p,
                                                  _LOG_3, _c.c_void_p)),
    "fmi3FreeInstance": (None, (_INST,)),
    "fmi3EnterInitializationMode": (_c.c_int, (_INST, _BOOL, _F64, _F64, _BOOL, _F64)),
    "fmi3ExitInitializationMode": (_c.c_int, (_INST,)),
    "fmi3Reset": (_c.c_int, (_INST,)),
    "fmi3Terminate": (_c.c_int, (_INST,)),
    "fmi3DoStep": (_c.c_int, (_INST, _F64, _F64, _BOOL, *(_c.c_void_p,) * 4)),
    **{f"fmi3{op}{t}": (_c.c_int, (_INST, _VRS, _N, _c.POINTER(ct), _N))
       for op in ("Get", "Set")
       for t, ct in (("Float64", _F64), ("Boolean", _BOOL), ("Int32", _c.c_int32))},
}


def _platform_tuple() -> str:
    """The binaries/ folder of FMI 3.0 for this machine (the standard's platform tuple)."""
    machine = platform.machine().lower()
    if machine in ("aarch64", "arm64"):
        arch = "aarch64"
    elif machine in ("amd64", "i386", "i686", "x86", "x86_64", "x86pc"):
        arch = "x86_64" if sys.maxsize > 2 ** 32 else "x86"
    else:
        arch = machine
    system, ext = ({"win32": ("windows", ".dll"), "darwin": ("darwin", ".dylib")}
                   .get(sys.platform, ("linux", ".so")))
    return f"{arch}-{system}", ext


class _Fmi3Backend(_Backend):
    bool_t = ctypes.c_bool

    def __init__(self, log, unzipdir, md, instance_name):
        super().__init__(log)
        folder, ext = _platform_tuple()
        library = Path(unzipdir, "binaries", folder, md.coSimulation.modelIdentifier + ext)
        if not library.is_file():
            raise PlantError(f"{unzipdir}: the FMU has no binary for this machine "
                             f"(binaries/{folder}/{library.name})")
        self._dll = ctypes.CDLL(str(library))
        fn = {}
        for name, (restype, argtypes) in _FMI3.items():
            f = fn[name] = getattr(self._dll, name)
            f.restype, f.argtypes = restype, argtypes
        self._fn = fn
        self._logger = _LOG_3(log.callback3)    # kept: the FMU calls it until freed
        self._inst = fn["fmi3InstantiateCoSimulation"](
            instance_name.encode(), md.guid.encode(),
            (os.path.join(unzipdir, "resources") + os.sep).encode(),
            False, True, False, False, None, 0, None, self._logger, None)
        if not self._inst:   # NULL: what the FMU logged says why
            self._release()
            raise self.fail(FMICallException("fmi3InstantiateCoSimulation", 3), "instantiating")
        self._get = {k: (fn[f"fmi3Get{t}"], f"fmi3Get{t}") for k, t in self._KINDS}
        self._set = {k: (fn[f"fmi3Set{t}"], f"fmi3Set{t}") for k, t in self._KINDS}
        self._event, self._terminate = ctypes.c_bool(), ctypes.c_bool()
        self._early, self._last = ctypes.c_bool(), ctypes.c_double()
        self._refs = tuple(ctypes.addressof(o)
                           for o in (self._event, self._terminate, self._early, self._last))
        self._doStep = fn["fmi3DoStep"]

    _KINDS = (("real", "Float64"), ("bool", "Boolean"), ("int", "Int32"))

    def _call(self, name: str, *args) -> None:
        _checked(self._fn[name], name, self._inst, *args)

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
        self._call("fmi3EnterInitializationMode", False, 0.0, start_time, False, 0.0)

    def exit_init(self):
        self._call("fmi3ExitInitializationMode")

    def reset(self):
        self._call("fmi3Reset")

    def terminate(self):
        self._call("fmi3Terminate")

    def free(self):
        inst, self._inst = self._inst, None
        if inst:
            self._fn["fmi3FreeInstance"](inst)
        self._release()

    def _release(self) -> None:
        """Unload the library (as fmpy does when an instance is freed): the next instance
        loads it anew."""
        dll, self._dll = self._dll, None
        if dll is not None:
            _dlclose(dll._handle)

    def do_step(self, t, h) -> bool:
        """One doStep; True when the FMU asks to terminate."""
        e, term, early, last = self._refs
        status = self._doStep(self._inst, t, h, True, e, term, early, last)
        if status > 1:
            raise FMICallException("fmi3DoStep", status)
        return self._terminate.value


def _dlclose(handle) -> None:
    if sys.platform == "win32":
        ctypes.windll.kernel32.FreeLibrary(ctypes.c_void_p(handle))
    else:
        from _ctypes import dlclose
        dlclose(handle)


class _Fmi2Backend(_Backend):
    """FMI 2.0 through fmpy's FMU2Slave: loaded and instantiated by fmpy, called raw."""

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
        self._get = {k: (self._bind(g), g) for k, g in
                     (("real", "fmi2GetReal"), ("bool", "fmi2GetBoolean"), ("int", "fmi2GetInteger"))}
        self._set = {k: (self._bind(s), s) for k, s in
                     (("real", "fmi2SetReal"), ("bool", "fmi2SetBoolean"), ("int", "fmi2SetInteger"))}
        self._doStep = self._bind("fmi2DoStep")

    def _bind(self, name: str):
        """The C function fmpy loaded for ``name`` (argtypes set; returns the status), called
        without fmpy's per-call bookkeeping; the caller checks the status."""
        return self.fmu._functions[name]

    def _call(self, name: str, *args) -> None:
        _checked(self._bind(name), name, self._inst, *args)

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
        self._call("fmi2SetupExperiment", False, 0.0, start_time, False, 0.0)
        self._call("fmi2EnterInitializationMode")

    def exit_init(self):
        self._call("fmi2ExitInitializationMode")

    def reset(self):
        self._call("fmi2Reset")

    def terminate(self):
        self._call("fmi2Terminate")

    def free(self):
        self.fmu.freeInstance()   # and fmpy unloads the library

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
