"""Double-pendulum release (ROBOT.md §10.2, thesis §6.2, Table 6.2).

The whole robot hangs from the pivot, is released from a pose with the motor disabled
(freewheeling: no current, no torque) and swings to rest; θ1 from the potentiometer, θ2 from the
elbow encoder. The four friction coefficients Fc1, fv1, Fc2, fv2 are fitted by simulating the plant
FMU, together with the initial state (θ1, θ2 within ±2° of the first samples, ω1, ω2 free within
±5 rad/s) and the two sensors' zero offsets (±5°) as nuisance parameters. No stiction in the fitted model (Fs1 = Fs2 = 0): a real robot's
stiction shows as late-swing residuals (thesis §6.3).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

import numpy as np

from bench.files import write_json
from bench.sysid import logs, sensing
from bench.sysid.common import TrajectoryProblem, detect_release, fit_block, initial_rate
from bench.sysid.errors import SysidError
from bench.sysid.estimator import FreeParam, fit, rms
from bench.sysid.experiment import Estimate, Experiment, fit_quality, pm, stderr_quality
from bench.sysid.simulators import FIT_H_INTERNAL, PlantSimulator, release_step, robot_parameters

NAME = "double-pendulum-release"
FRICTION = ("Fc1", "fv1", "Fc2", "fv2")
CHANNELS = [logs.THETA1, logs.THETA2]
BOUNDS = {"Fc1": (0.0, 5.0), "fv1": (0.0, 5.0), "Fc2": (0.0, 5.0), "fv2": (0.0, 5.0)}


def read(path: str | Path) -> logs.Log:
    return logs.read_log(path, CHANNELS, min_duration=2.0, min_samples=100)


def simulate(out_dir: str | Path, *, seed: int = 1, theta1_deg: float = 25.0, theta2_deg: float = 40.0,
             duration: float = 10.0, hold: float = 0.5, rate: float = 100.0, truth: dict | None = None,
             overrides: dict | None = None, name: str = "double_release") -> dict:
    out_dir = Path(out_dir)
    params = robot_parameters(overrides)
    params.update(truth or {})
    params.update(theta1_0=math.radians(theta1_deg), theta2_0=math.radians(theta2_deg),
                  omega1_0=0.0, omega2_0=0.0)
    with PlantSimulator(step=1.0 / rate) as sim:
        res = sim.run(params, duration, [*sensing.SUITE_INPUTS, "detached"],
                      inputs={"motor_enable": False, "motor_duty": 0.0})
    if np.any(res["detached"] > 0.5):
        raise SysidError("the simulated release pulled the robot off the line; start from a "
                         "smaller pose")
    # held still before the release: the plant's first sample repeated
    n_hold = int(round(hold * rate))
    outputs = {k: np.concatenate([np.full(n_hold, v[0]), v]) for k, v in res.items() if k != "t"}
    t = np.arange(len(outputs["theta1"])) / rate
    counts = sensing.measure(outputs, t, seed, (sensing.POT_COLUMN, sensing.ENC_COLUMN))
    csv_path = logs.write_csv(out_dir / f"{name}.csv", t, counts,
                              comment=f"bench sysid {NAME} simulate, seed {seed}")
    doc = {"experiment": NAME, "seed": seed, "release_time": hold, "rate_hz": rate,
           "truth": {k: params[k] for k in FRICTION},
           "initial": {k: params[k] for k in ("theta1_0", "theta2_0", "omega1_0", "omega2_0")},
           "log": str(csv_path)}
    truth_path = write_json(out_dir / "truth.json", doc)
    return {**doc, "log": csv_path, "truth_file": truth_path}


# Sensor zero offsets (pot calibration, encoder zero) fitted as nuisance parameters within this.
OFFSET_LIMIT_DEG = 5.0
SIGMA = {"theta1": sensing.pot_sigma_rad(), "theta2": sensing.enc_sigma_rad()}
MOTOR_OFF = {"motor_enable": False, "motor_duty": 0.0}


def _trimmed(log: logs.Log) -> tuple[np.ndarray, dict, float]:
    i1 = detect_release(log.t, log["theta1"], SIGMA["theta1"])
    i2 = detect_release(log.t, log["theta2"], SIGMA["theta2"]) if np.ptp(log["theta2"]) > 0 else i1
    i0 = min(i1, i2)
    t = log.t[i0:] - log.t[i0]
    if t[-1] < 2.0:
        raise SysidError(f"{log.source}: only {t[-1]:.2f} s after the release; need at least 2 s")
    return t, {"theta1": log["theta1"][i0:], "theta2": log["theta2"][i0:]}, float(log.t[i0])


def _state_params(t: np.ndarray, meas: dict, guess: dict | None = None,
                  offsets: dict | None = None) -> list[FreeParam]:
    """Initial state and (unless ``offsets`` fixes them) the sensors' zero offsets."""
    guess = guess or {}
    off = offsets or {c: guess.get(f"{c}_offset", 0.0) for c in ("theta1", "theta2")}
    th1 = float(meas["theta1"][0]) - off["theta1"]
    th2 = float(meas["theta2"][0]) - off["theta2"]
    d2 = math.radians(2)
    w1 = guess.get("omega1_0", initial_rate(t, meas["theta1"]))
    w2 = guess.get("omega2_0", initial_rate(t, meas["theta2"]))
    free = [FreeParam("theta1_0", guess.get("theta1_0", th1), th1 - d2, th1 + d2, "rad"),
            FreeParam("theta2_0", guess.get("theta2_0", th2), th2 - d2, th2 + d2, "rad"),
            FreeParam("omega1_0", float(np.clip(w1, -4.9, 4.9)), -5.0, 5.0, "rad/s"),
            FreeParam("omega2_0", float(np.clip(w2, -4.9, 4.9)), -5.0, 5.0, "rad/s")]
    if offsets is None:
        lim = math.radians(OFFSET_LIMIT_DEG)
        free += [FreeParam(f"{c}_offset", float(np.clip(off[c], -0.99 * lim, 0.99 * lim)),
                           -lim, lim, "rad") for c in ("theta1", "theta2")]
    return free


def _fit(sim, base: dict, t: np.ndarray, meas: dict, free: list[FreeParam], **kw):
    prob = TrajectoryProblem(sim, base, t, meas, SIGMA, [p.name for p in free], inputs=MOTOR_OFF)
    return prob, fit(prob.residuals, free, **kw)


def _rms_deg(sim_out: dict, meas: dict, sl: slice = slice(None)) -> dict:
    return {c: math.degrees(rms(sim_out[c][sl] - meas[c][sl])) for c in meas}


def _validate(sim, base: dict, result, t, meas, validate: logs.Log | None) -> dict:
    """Held-out check, as for the single pendulum: a second release with the friction fixed and
    only its initial state fitted, or a fit of the first half that predicts the second."""
    if validate is not None:
        t2, meas2, _ = _trimmed(validate)
        offsets = {c: result.values[f"{c}_offset"] for c in ("theta1", "theta2")}
        fixed = {**base, **{k: result.values[k] for k in FRICTION},
                 **{f"{c}_offset": v for c, v in offsets.items()}}
        prob, res = _fit(sim, fixed, t2, meas2, _state_params(t2, meas2, offsets=offsets),
                         n_starts=1)
        return {"kind": "second log", "log": validate.source,
                "rms_deg": _rms_deg(prob.simulate(res.x), meas2)}
    half = len(t) // 2
    if half < 50:
        return {"kind": "none", "reason": "log too short to split"}
    first = {c: v[:half] for c, v in meas.items()}
    free = [FreeParam(k, result.values[k], *BOUNDS[k]) for k in FRICTION]
    free += _state_params(t[:half], first, result.values)
    prob, res = _fit(sim, base, t[:half], first, free, n_starts=1)
    pred = prob.simulate(res.x, t)
    return {"kind": "second half", "fitted_on_s": [0.0, float(t[half - 1])],
            "predicted_s": [float(t[half]), float(t[-1])],
            "rms_deg": _rms_deg(pred, meas, slice(half, None)),
            "friction_first_half": {k: res.values[k] for k in FRICTION}}


def estimate(log: logs.Log, *, overrides: dict | None = None, n_starts: int = 3, seed: int = 0,
             validate: logs.Log | None = None, out_dir: str | Path | None = None,
             progress: Callable[[str], None] | None = None, sim=None) -> dict:
    """Fit the four frictions to a release log; with ``out_dir``, write every output there."""
    est = run_estimate(log, overrides=overrides, n_starts=n_starts, seed=seed, validate=validate,
                       progress=progress, sim=sim)
    if out_dir is not None:
        from bench.sysid.run import write_outputs
        write_outputs(Path(out_dir), est)
    return est.doc


def run_estimate(log: logs.Log, *, overrides: dict | None = None, n_starts: int = 3, seed: int = 0,
                 validate: logs.Log | None = None, progress: Callable[[str], None] | None = None,
                 sim=None) -> Estimate:
    say = progress or (lambda _m: None)
    base = robot_parameters(overrides)
    t, meas, t_release = _trimmed(log)
    free = [FreeParam(k, base[k], *BOUNDS[k]) for k in FRICTION] + _state_params(t, meas)
    own = sim is None
    # the elbow's faster motion wants the 2 ms RK4 step (4 ms moves Fc1 by 0.3σ)
    sim = sim or PlantSimulator(step=release_step(log.dt), h_internal=FIT_H_INTERNAL)
    try:
        say(f"{NAME}: fitting Fc1, fv1, Fc2, fv2 and the initial state ({len(t)} samples)")
        prob, result = _fit(sim, base, t, meas, free, n_starts=n_starts, seed=seed,
                            progress=progress)
        simd = prob.simulate(result.x)
        say(f"{NAME}: validating ({'second log' if validate is not None else 'second half'})")
        validation = _validate(sim, base, result, t, meas, validate)
    finally:
        if own:
            sim.close()
    names = {k: k for k in result.names}
    block = fit_block(result, meas, simd, names)
    doc = {"experiment": NAME, "log": log.source, "samples": int(len(t)), "sample_period": log.dt,
           "release_time": t_release, "duration_fitted": float(t[-1]),
           "validation": validation,
           "simulator": sim.name, "fit": block,
           "estimates": {k: {"value": block[k], "stderr": block[f"{k}_stderr"]} for k in FRICTION},
           "rms_deg": block["rms_deg"],
           "parameters": {k: block[k] for k in FRICTION},
           "uncertainty": {k: block[f"{k}_stderr"] for k in FRICTION}}

    def write(out: Path) -> None:
        from bench.sysid import report
        table = ["| parameter | estimate | thesis Table 6.2 |", "|---|---|---|"]
        thesis = {"Fc1": 0.255, "fv1": 0.15, "Fc2": 0.3, "fv2": 0.25}
        for k in FRICTION:
            table.append(f"| {k} | {block[k]:.4g} ± {block[k + '_stderr']:.2g} | {thesis[k]} |")
        table += ["", f"RMS θ1 {block['metrics']['theta1']['rms_deg']:.3f}°, θ2 "
                  f"{block['metrics']['theta2']['rms_deg']:.3f}°; fit θ1 "
                  f"{block['metrics']['theta1']['fit_percent']:.1f} %, θ2 "
                  f"{block['metrics']['theta2']['fit_percent']:.1f} %.",
                  f"Validation ({validation['kind']}): RMS " + ", ".join(
                      f"{c} {v:.3f}°" for c, v in validation.get("rms_deg", {}).items())]
        report.generic_fit_outputs(out, doc, "Double-pendulum release: joint friction",
                                   "double_release_fit.png", t,
                                   [("theta1", "θ1", meas["theta1"]), ("theta2", "θ2", meas["theta2"])],
                                   [simd["theta1"], simd["theta2"]],
                                   {"theta1": 180 / math.pi, "theta2": 180 / math.pi},
                                   {"theta1": "deg", "theta2": "deg"}, table)
    return Estimate(doc, write)


class DoublePendulumRelease(Experiment):
    name = NAME
    help = "whole robot released, motor off: Fc1, fv1, Fc2, fv2 (thesis §6.2)"
    truth_names = FRICTION
    simulated_files = ("double_release.csv", "truth.json")
    seconds_per_log_second = 0.35

    def add_arguments(self, p, estimate, simulate) -> None:
        from bench.values import number_arg
        estimate.add_argument("--validate", type=Path, metavar="FILE",
                              help="a second release log to validate on (default: the second half)")
        simulate.add_argument("--theta1", type=number_arg("--theta1", low=-120, high=120),
                              default=25.0, metavar="DEG", help="initial θ1")
        simulate.add_argument("--theta2", type=number_arg("--theta2", low=-170, high=170),
                              default=40.0, metavar="DEG", help="initial θ2")
        simulate.add_argument("--duration", type=number_arg("--duration", low=0, high=3600,
                                                            low_open=True),
                              default=10.0, metavar="S", help="swing time logged")
        simulate.add_argument("--hold", type=number_arg("--hold", low=0, high=60), default=0.5,
                              metavar="S", help="held still before release")

    def input_files(self, opts) -> list[Path]:
        return [Path(f) for f in (opts.log, getattr(opts, "validate", None)) if f is not None]

    def simulate(self, opts, out_dir, *, seed, truth, overrides) -> dict:
        return simulate(out_dir, seed=seed, theta1_deg=opts.theta1, theta2_deg=opts.theta2,
                        duration=opts.duration, hold=opts.hold, truth=truth, overrides=overrides)

    def read(self, opts) -> dict:
        return {"log": read(opts.log),
                "validate": read(opts.validate) if getattr(opts, "validate", None) else None}

    def estimate(self, opts, logs, *, overrides, seed, progress) -> Estimate:
        return run_estimate(logs["log"], overrides=overrides, n_starts=opts.starts, seed=seed,
                            validate=logs["validate"], progress=progress)

    def quality(self, doc) -> list[str]:
        return (fit_quality(doc["fit"]["metrics"], "friction fit")
                + stderr_quality(doc["uncertainty"], "friction fit"))

    def summary(self, doc) -> str:
        rows = [f"{k:<10} {pm(e['value'], e['stderr'])}" for k, e in doc["estimates"].items()]
        rows.append(f"RMS angle error {doc['rms_deg']:.3f}°")
        v = doc["validation"]
        if "rms_deg" in v:
            rows.append(f"validation ({v['kind']}): RMS " + ", ".join(
                f"{c} {r:.3f}°" for c, r in v["rms_deg"].items()))
        return "\n".join(rows)


EXPERIMENT = DoublePendulumRelease()
