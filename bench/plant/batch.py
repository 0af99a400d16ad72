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
    """Reads a fixed list of variables in one FMI call per type into reused buffers.

    Each type's values land side by side in one float64 array (the Float64 call writes into it
    directly), which one take() puts in the caller's order."""

    def __init__(self, backend, names: Sequence[str], variables: Sequence[Variable]):
        self.names = tuple(names)
        for v in variables:
            if v.kind == "other":
                raise BadValueError(f"{v.name!r} has type {v.type}, which the wrapper cannot read")
        self._backend = backend
        self._cat = np.empty(len(self.names), dtype=np.float64)   # by type, then in order
        self._groups = []   # (kind, vr array, n, ctypes buffer, its numpy view or None, slice)
        order, at = [], 0
        for kind, vrs, n, buf, idx in _typed_groups(backend, variables):
            sl = slice(at, at + n)
            if kind == "real" and backend.real_t is ctypes.c_double:
                buf, view = (ctypes.c_double * n).from_buffer(self._cat, at * 8), None
            else:
                view = np.frombuffer(buf, dtype=buf._type_)   # (np.ctypeslib: 10 ms to import)
            self._groups.append((kind, vrs, n, buf, view, sl))
            order += idx
            at += n
        self._inv = np.argsort(np.asarray(order, dtype=np.intp))   # caller's order from _cat's
        # already in the caller's order (every variable of one type, Float64): no take at all
        self._direct = order == list(range(len(order))) and all(g[4] is None for g in self._groups)
        self._out = self._cat if self._direct else np.empty(len(self.names), dtype=np.float64)
        self._convert = [{"bool": bool, "int": int}.get(v.kind, float) for v in variables]

    def _fetch(self) -> None:
        backend = self._backend
        try:
            for kind, vrs, n, buf, view, sl in self._groups:
                backend.get(kind, vrs, n, buf)
                if view is not None:
                    self._cat[sl] = view
        except FMICallException as exc:
            raise backend.fail(exc, f"reading {', '.join(self.names)}") from None

    def read(self) -> np.ndarray:
        """Current values as float64 (a reused buffer: copy it to keep it)."""
        self._fetch()
        if not self._direct:
            np.take(self._cat, self._inv, out=self._out)
        return self._out

    def read_new(self) -> np.ndarray:
        """Current values as a new float64 array (to keep)."""
        self._fetch()
        return self._cat.copy() if self._direct else self._cat.take(self._inv)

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
