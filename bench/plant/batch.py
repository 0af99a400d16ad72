"""Cached batch access: a fixed list of variables read or written in one FMI call per type,
through reused ctypes buffers (no per-step allocation)."""

from __future__ import annotations

import ctypes
from typing import Callable, Sequence

import numpy as np

from bench.plant.backends import FMICallException
from bench.plant.errors import BadValueError
from bench.plant.variables import Variable


def _typed_groups(backend, variables: Sequence[Variable]) -> list[tuple]:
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

    def __init__(self, backend, names: Sequence[str], variables: Sequence[Variable]):
        self.names = tuple(names)
        for v in variables:
            if v.kind == "other":
                raise BadValueError(f"{v.name!r} has type {v.type}, which the wrapper cannot read")
        self._backend = backend
        self._out = np.empty(len(self.names), dtype=np.float64)
        kinds = {v.kind for v in variables}
        # (kind, vr array, n, ctypes buffer, numpy view, positions)
        self._groups = [(kind, vrs, n, buf, np.ctypeslib.as_array(buf), np.array(idx))
                        for kind, vrs, n, buf, idx in _typed_groups(backend, variables)]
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
    """Writes a fixed list of variables in one FMI call per type from reused buffers.
    ``on_failure`` is called before a refused write raises (the plant enters its failed phase)."""

    def __init__(self, backend, names: Sequence[str], variables: Sequence[Variable],
                 on_failure: Callable[[], None] = lambda: None):
        self.names = tuple(names)
        self._vars = list(variables)
        self._backend = backend
        self._on_failure = on_failure
        # (kind, vrs, n, buf, positions)
        self._groups = [(kind, vrs, n, buf, tuple(idx))
                        for kind, vrs, n, buf, idx in _typed_groups(backend, self._vars)]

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
                self._on_failure()
                shown = ", ".join(f"{vars_[i].name}={values[i]!r}" for i in idx)
                raise backend.fail(exc, f"setting {shown}") from None
