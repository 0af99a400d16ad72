"""The models the fits simulate: the plant FMU itself, and a naive solve_ivp model (benchmark baseline).

Both take a full FMU parameter dict and return the named outputs sampled on a uniform grid
``t = 0, step, 2 step, ...``; the experiments interpolate onto the log's own time stamps.
``PlantSimulator`` keeps one FMU instance and resets it between candidates, so a fit costs one
instantiation however many simulations it runs.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from bench.sysid.errors import SysidError, SysidFailure

Inputs = Callable[[float, dict], dict] | dict | None

# Fits run the FMU coarser than its defaults, at an accuracy far below the sensors' noise:
# - internal RK4 step: 2 ms (double pendulum, motor step) differs from the FMU's 0.25 ms by
#   < 1e-5 rad on a 60 s single-link release, 4 ms (single link) by < 2e-5 rad, 100x below the
#   pot's noise (1.7e-3 rad); on the double pendulum 4 ms would move Fc1 by 0.3σ, 2 ms by < 0.02σ;
# - communication step: angles are read between samples as cubic Hermite splines through the
#   plant's own rates (common.on_log_times), so release fits step 40 ms for a 100 Hz log
#   (< 1e-5 rad more); the motor current has no derivative output: its fits step at the log's
#   rate and interpolate linearly.
FIT_H_INTERNAL = 2e-3
RELEASE_H_INTERNAL = 4e-3
RELEASE_STEP = 0.04


def fit_step(log_dt: float) -> float:
    """Communication step for fitting a log sampled every log_dt (outputs interpolated onto it)."""
    return float(min(max(log_dt, 0.002), 0.02))


def release_step(log_dt: float) -> float:
    """Communication step for the release fits (angles only, Hermite interpolated)."""
    return float(max(log_dt, RELEASE_STEP))


_DEFAULTS: dict | None = None


def plant_defaults() -> dict[str, float]:
    """The plant's parameter defaults: the built FMU's start values (the single source of truth,
    generated from plant_fmu/variables.py), else that table itself."""
    global _DEFAULTS
    if _DEFAULTS is None:
        try:
            from bench.plant import default_fmu_path, read_variables
            found = {n: v.default() for n, v in read_variables(default_fmu_path()).items()
                     if v.causality == "parameter"}
        except Exception:        # no FMU built yet
            from plant_fmu.variables import VARIABLES
            found = {name: start for name, typ, caus, start, *_ in VARIABLES if caus == "parameter"}
        _DEFAULTS = {k: (v if isinstance(v, bool) else float(v)) for k, v in found.items()}
    return dict(_DEFAULTS)


def with_overrides(p: dict, overrides: dict | None, what: str = "plant parameter") -> dict:
    """``p`` updated by the user's ``overrides``, refusing names the plant does not have."""
    if overrides:
        unknown = set(overrides) - set(p)
        if unknown:
            raise SysidError(f"unknown {what}(s): {', '.join(sorted(unknown))}")
        p.update(overrides)
    return p


def robot_parameters(overrides: dict | None = None) -> dict:
    """The whole robot as the two-link fits model it: elbow free, no stiction (Fs1 = Fs2 = 0)."""
    p = plant_defaults()
    p.update(elbow_locked=False, Fs1=0.0, Fs2=0.0)
    return with_overrides(p, overrides)


def duty_for(volts: float, params: dict) -> float:
    """The duty cycle that puts ``volts`` on the motor from the plant's supply."""
    duty = volts / params["V_supply"]
    if not 0 < abs(duty) <= 1:
        raise SysidError(f"--volts {volts} is outside ±V_supply ({params['V_supply']} V)")
    return duty


class PlantSimulator:
    """Simulates through bench.plant.Plant (the FMU), one instance reused across candidates."""

    name = "plant FMU"

    def __init__(self, step: float = 0.01, fmu: str | None = None, fmi: int = 3,
                 h_internal: float | None = None):
        try:
            from bench.plant import Plant, PlantError, default_fmu_path
        except ImportError as exc:
            raise SysidError(f"the plant wrapper bench.plant is not available ({exc})")
        try:
            self._plant = Plant(fmu or default_fmu_path(fmi=fmi), step=step)
        except FileNotFoundError as exc:
            raise SysidError(str(exc))
        except PlantError as exc:
            raise SysidError(f"cannot start the plant FMU: {exc}")
        self.step = step
        self.h_internal = h_internal
        self.runs = 0

    def run(self, params: dict, duration: float, outputs: list[str], inputs: Inputs = None,
            lead: float = 0.0) -> dict:
        """Outputs every step on t = 0, step, ...; ``lead`` > 0 first advances the plant by that
        much (one short step) with the inputs already applied, so t = 0 is ``lead`` after the
        start: a step input that happened ``lead`` before the first sample."""
        if self.h_internal is not None:
            params = {**params, "h_internal": self.h_internal}
        from bench.plant import PlantError
        try:
            self._plant.set_parameters(params)
            self._plant.reset()
        except PlantError as exc:        # a parameter the plant refuses: the user's input
            raise SysidError(f"the plant refused the parameters: {_said(exc)}") from None
        try:
            self.runs += 1
            if lead > 0:
                if callable(inputs):
                    raise SysidError("a lead needs constant inputs")
                if inputs:
                    self._plant.set_inputs(inputs)
                self._plant.step(dt=lead)
            # whole steps covering the duration (the last sample at or after it)
            n = max(1, math.ceil(duration / self.step - 1e-6))
            out = self._plant.simulate(n * self.step, inputs=inputs, outputs=outputs)
        except PlantError as exc:
            raise SysidFailure(f"the plant could not complete the simulation: {_said(exc)}") \
                from None
        res = {k: np.asarray(v, dtype=float) for k, v in out.items()}
        res["t"] = res["t"] - res["t"][0]
        return res

    def close(self) -> None:
        self._plant.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _said(exc) -> str:
    """A plant error in the FMU's own words where it gave some."""
    return getattr(exc, "reason", None) or str(exc)


def friction(omega, Fc: float, fv: float, omega_th: float):
    """The plant's friction law (ROBOT.md §4): Coulomb ramped through zero below omega_th, + viscous."""
    return Fc * np.clip(omega / omega_th, -1.0, 1.0) + fv * omega


class NaiveSingleLinkSimulator:
    """The single-link release as a Python ODE under scipy solve_ivp: the benchmark's baseline.

    Same equations as the FMU with elbow_locked, m2 = I2 = 0 and no stiction (Fs1 = 0). Only
    theta1/omega1 outputs.
    """

    name = "solve_ivp (Python RHS)"

    def __init__(self, step: float = 0.01, rtol: float = 1e-8, atol: float = 1e-10):
        self.step, self.rtol, self.atol = step, rtol, atol
        self.runs = 0

    def run(self, params: dict, duration: float, outputs: list[str], inputs: Inputs = None) -> dict:
        if params.get("Fs1", 0.0) > 0:
            raise SysidError("the naive simulator has no stiction (Fs1 must be 0)")
        from scipy.integrate import solve_ivp      # imported here: `bench` starts fast
        m, lc, I, g = params["m1"], params["lc1"], params["I1"], params["g"]
        Fc, fv, wth = params["Fc1"], params["fv1"], params["omega_th"]
        J = I + m * lc * lc
        mgl = m * g * lc

        def rhs(_t, y):
            th, w = y
            return (w, (-mgl * math.sin(th) - Fc * min(max(w / wth, -1.0), 1.0) - fv * w) / J)

        n = max(1, math.ceil(duration / self.step - 1e-6)) + 1
        t = np.arange(n) * self.step
        sol = solve_ivp(rhs, (0.0, t[-1]), [params["theta1_0"], params["omega1_0"]], t_eval=t,
                        method="RK45", rtol=self.rtol, atol=self.atol)
        self.runs += 1
        res = {"t": t, "theta1": sol.y[0], "omega1": sol.y[1]}
        return {k: res[k] for k in ["t", *outputs]}

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
