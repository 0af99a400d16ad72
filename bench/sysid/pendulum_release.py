"""Single-pendulum release (ROBOT.md §10.1, thesis §6.1, Table 6.1).

One link hangs from the replacement gripper, is released from an angle and swings to rest; θ1 is
read from the pivot potentiometer. The pivot friction is fitted twice, Coulomb + viscous and
viscous only, by simulating the plant FMU itself with the elbow locked and m2 = I2 = 0 (a single
rigid link with link-1 parameters).

Initial state: the log is trimmed at the release (see common.detect_release); θ(0) and ω(0) are
then fitted as nuisance parameters, θ(0) within ±2° of the first sample and ω(0) within ±5 rad/s
(a release from rest fits ω(0) ≈ 0; a log that starts mid-swing works too), so neither a noisy first sample nor a trim a sample late
biases the friction. The pot's zero offset is fitted alongside (the swing's centre shows it).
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
from bench.sysid.estimator import FreeParam, fit
from bench.sysid.experiment import Estimate, Experiment, fit_quality, pm, stderr_quality
from bench.sysid.simulators import (RELEASE_H_INTERNAL, PlantSimulator, plant_defaults,
                                    release_step, with_overrides)

NAME = "pendulum-release"
TABLE_6_1 = {"Fc1": 0.105, "fv1": 0.05}          # Coulomb+viscous fit of the thesis (truth default)
LINK_KEYS = ("m1", "lc1", "I1", "l1", "g")
# The pot's zero is a calibration, not a certainty: its offset (reading at the true hanging
# position) is fitted with the initial state, within ±OFFSET_LIMIT_DEG. Not an FMU parameter.
OFFSET = "theta1_offset"
OFFSET_LIMIT_DEG = 5.0
W_MAX = 5.0          # |ω(0)| bound, rad/s: a log may start mid-swing (a 60° release peaks at 3.3)
CHANNELS = [logs.THETA1]


def single_link_parameters(link: dict | None = None) -> dict:
    """FMU parameters for one rigid link on the pivot: elbow locked, m2 = I2 = 0, no stiction."""
    p = plant_defaults()
    p.update(elbow_locked=True, m2=0.0, I2=0.0, theta2_0=0.0, omega2_0=0.0, Fs1=0.0, Fs2=0.0)
    p.update(TABLE_6_1)
    return with_overrides(p, link, "link parameter")


def read(path: str | Path) -> logs.Log:
    return logs.read_log(path, CHANNELS, min_duration=2.0, min_samples=100)


# --- simulate -----------------------------------------------------------------------------------

def simulate(out_dir: str | Path, *, seed: int = 1, theta0_deg: float = 30.0, duration: float = 20.0,
             hold: float = 0.5, rate: float = 100.0, truth: dict | None = None, link: dict | None = None,
             name: str = "release", sim=None) -> dict:
    """A release on the bench: the plant's outputs through the seeded SensorSuite (the pot's
    quantisation and noise); writes ``<name>.csv`` (t, theta1 in rad, as the pot reads it) and
    ``<name>_truth.json`` (``truth.json`` for the default name)."""
    out_dir = Path(out_dir)
    params = single_link_parameters(link)
    params.update(truth or {})
    params.update(theta1_0=math.radians(theta0_deg), omega1_0=0.0)
    own = sim is None
    sim = sim or PlantSimulator(step=1.0 / rate)
    try:
        res = sim.run(params, duration, list(sensing.SUITE_INPUTS))
    finally:
        if own:
            sim.close()
    # held still before the release: the plant's first sample repeated
    n_hold = int(round(hold * rate))
    outputs = {k: np.concatenate([np.full(n_hold, v[0]), v]) for k, v in res.items() if k != "t"}
    t = np.arange(len(outputs["theta1"])) / rate
    counts = sensing.measure(outputs, t, seed, (sensing.POT_COLUMN,))[sensing.POT_COLUMN]
    theta_meas = sensing.pot_counts_to_rad(counts)
    csv_path = logs.write_csv(out_dir / f"{name}.csv", t, {"theta1": theta_meas},
                              comment=f"bench sysid {NAME} simulate, seed {seed}")
    truth_doc = {
        "experiment": NAME, "seed": seed, "release_time": hold, "rate_hz": rate,
        "truth": {k: params[k] for k in ("Fc1", "fv1")},
        "initial": {"theta1_0": params["theta1_0"], "omega1_0": 0.0},
        "link": {k: params[k] for k in LINK_KEYS},
        "fixed": {"omega_th": params["omega_th"], "Fs1": params["Fs1"]},
        "sensor": {"pot_rad_per_count": sensing.POT_RAD_PER_COUNT,
                   "pot_noise_counts": sensing.POT_NOISE_COUNTS},
        "log": str(csv_path),
    }
    truth_path = write_json(out_dir / ("truth.json" if name == "release" else f"{name}_truth.json"),
                            truth_doc)
    return {**truth_doc, "log": csv_path, "truth_file": truth_path}


# --- estimate -------------------------------------------------------------------------------------

MODELS = {
    "coulomb_viscous": {"Fc1": ("Fc", 0.1, 0.0, 5.0), "fv1": ("fv", 0.05, 0.0, 5.0)},
    "viscous_only": {"fv1": ("fv", 0.1, 0.0, 5.0)},
}


def _problem(sim, base: dict, t: np.ndarray, theta: np.ndarray, free: list[str],
             fixed: dict | None = None) -> TrajectoryProblem:
    """Residuals of one model on one (trimmed) log: θ1 as the pot reads it (the plant's angle
    plus the pot's zero offset, OFFSET) minus measured, over σ_pot."""
    return TrajectoryProblem(sim, {**base, **(fixed or {})}, t, {"theta1": theta},
                             {"theta1": sensing.pot_sigma_rad()}, free)


def _trimmed(log: logs.Log) -> tuple[np.ndarray, np.ndarray, float]:
    i0 = detect_release(log.t, log["theta1"], sensing.pot_sigma_rad())
    t = log.t[i0:] - log.t[i0]
    return t, log["theta1"][i0:], float(log.t[i0])


def _initial_params(t: np.ndarray, theta: np.ndarray, guess: dict | None = None,
                    offset: float | None = None) -> list[FreeParam]:
    """θ(0), ω(0) and (unless ``offset`` fixes it) the pot's zero offset, as free parameters."""
    guess = guess or {}
    off0 = offset if offset is not None else guess.get(OFFSET, swing_centre(theta))
    th0 = float(theta[0]) - off0
    w0 = float(np.clip(guess.get("omega1_0", initial_rate(t, theta)), -0.99 * W_MAX, 0.99 * W_MAX))
    free = [FreeParam("theta1_0", guess.get("theta1_0", th0), th0 - math.radians(2),
                      th0 + math.radians(2), "rad"),
            FreeParam("omega1_0", w0, -W_MAX, W_MAX, "rad/s")]
    if offset is None:
        lim = math.radians(OFFSET_LIMIT_DEG)
        free.append(FreeParam(OFFSET, float(np.clip(off0, -0.99 * lim, 0.99 * lim)), -lim, lim, "rad"))
    return free


def swing_centre(theta: np.ndarray) -> float:
    """Where the swing oscillates about: the pot's reading of the hanging position."""
    ext = extrema(theta, sensing.pot_sigma_rad())
    if len(ext) < 3:
        return 0.0
    mids = 0.5 * (theta[ext[:-1]] + theta[ext[1:]])
    return float(np.median(mids))


def extrema(theta: np.ndarray, sigma: float) -> np.ndarray:
    """Indices of the turning points of a swing (sign changes of the smoothed slope)."""
    k = 5
    smooth = np.convolve(theta, np.ones(k) / k, mode="same")
    d = np.diff(smooth)
    idx = np.flatnonzero(np.sign(d[1:]) != np.sign(d[:-1])) + 1
    idx = idx[(idx > k) & (idx < len(theta) - k)]
    keep, last = [], None      # drop wiggles of the noise: successive extrema must alternate sides
    for i in idx:
        if last is None or abs(theta[i] - theta[last]) > 6 * sigma:
            keep.append(i)
            last = i
    return np.array(keep, dtype=int)


def decay_guess(t: np.ndarray, theta: np.ndarray, base: dict) -> dict:
    """Starting friction from the amplitude decay: per half swing the amplitude drops by
    2 Fc / (m g lc) (Coulomb) plus pi zeta A (viscous, zeta = fv / (2 J w_n)); a line through
    (A, dA) gives both. Small-angle theory, only a starting point for the fit."""
    J = base["I1"] + base["m1"] * base["lc1"] ** 2
    mgl = base["m1"] * base["g"] * base["lc1"]
    wn = math.sqrt(mgl / J)
    ext = extrema(theta, sensing.pot_sigma_rad())
    amps = np.abs(theta[ext] - swing_centre(theta))
    guess = {"Fc1": 0.1, "fv1": 0.05, "fv1_only": 0.1}
    if len(amps) >= 4:
        dA = amps[:-1] - amps[1:]
        Am = 0.5 * (amps[:-1] + amps[1:])
        ok = amps[1:] > math.radians(0.5)
        if ok.sum() >= 3:
            c1, c0 = np.polyfit(Am[ok], dA[ok], 1)
            guess["Fc1"] = float(np.clip(c0 * mgl / 2, 1e-3, 4.0))
            guess["fv1"] = float(np.clip(c1 * 2 * J * wn / math.pi, 1e-3, 4.0))
            c_only = float(np.sum(Am[ok] * dA[ok]) / np.sum(Am[ok] ** 2))
            guess["fv1_only"] = float(np.clip(c_only * 2 * J * wn / math.pi, 1e-3, 4.0))
    return guess


def fit_model(sim, base: dict, t: np.ndarray, theta: np.ndarray, model: str, *, n_starts: int,
              seed: int, progress: Callable[[str], None] | None = None,
              guess: dict | None = None):
    spec = MODELS[model]
    fixed = {} if model == "coulomb_viscous" else {"Fc1": 0.0}
    if guess is None:
        g = decay_guess(t, theta, base)
        guess = {"Fc1": g["Fc1"], "fv1": g["fv1"] if model == "coulomb_viscous" else g["fv1_only"]}
    free = [FreeParam(k, guess.get(k, g), lo, hi) for k, (_, g, lo, hi) in spec.items()]
    free += _initial_params(t, theta, guess)
    prob = _problem(sim, base, t, theta, [p.name for p in free], fixed)
    result = fit(prob.residuals, free, n_starts=n_starts, seed=seed, progress=progress)
    return prob, result


def estimate(log: logs.Log, *, link: dict | None = None, sim=None, n_starts: int = 3, seed: int = 0,
             validate: logs.Log | None = None, out_dir: str | Path | None = None,
             progress: Callable[[str], None] | None = None) -> dict:
    """Fit both friction models to a release log; returns the result document (see docs/sysid.md)
    and, with ``out_dir``, writes every output there."""
    est = run_estimate(log, link=link, sim=sim, n_starts=n_starts, seed=seed, validate=validate,
                       progress=progress)
    if out_dir is not None:
        from bench.sysid.run import write_outputs
        write_outputs(Path(out_dir), est)
    return est.doc


def run_estimate(log: logs.Log, *, link: dict | None = None, sim=None, n_starts: int = 3,
                 seed: int = 0, validate: logs.Log | None = None,
                 progress: Callable[[str], None] | None = None) -> Estimate:
    say = progress or (lambda _m: None)
    base = single_link_parameters(link)
    t, theta, t_release = _trimmed(log)
    if t[-1] < 2.0:
        raise SysidError(f"{log.source}: only {t[-1]:.2f} s of data after the release at "
                         f"t={t_release:.2f} s; need at least 2 s")
    own = sim is None
    sim = sim or PlantSimulator(step=release_step(log.dt), h_internal=RELEASE_H_INTERNAL)
    doc: dict = {
        "experiment": NAME, "log": log.source, "samples": int(len(t)), "sample_period": log.dt,
        "release_time": t_release, "duration_fitted": float(t[-1]),
        "simulator": getattr(sim, "name", type(sim).__name__),
        "link": {k: base[k] for k in LINK_KEYS}, "omega_th": base["omega_th"],
    }
    fitted: dict[str, np.ndarray] = {}
    try:
        for model in MODELS:
            say(f"{NAME}: fitting {model.replace('_', ' ')} friction")
            prob, result = fit_model(sim, base, t, theta, model, n_starts=n_starts, seed=seed,
                                     progress=progress)
            names = {k: short for k, (short, *_r) in MODELS[model].items()}
            names.update(theta1_0="theta1_0", omega1_0="omega1_0", theta1_offset="theta1_offset")
            sim_theta = prob.simulate(result.x)["theta1"]
            fitted[model] = sim_theta
            block = fit_block(result, {"theta1": theta}, {"theta1": sim_theta}, names)
            block["theta1_0_deg"] = math.degrees(block["theta1_0"])
            block["theta1_offset_deg"] = math.degrees(block["theta1_offset"])
            block["residual_std_deg"] = float(np.degrees(np.std(sim_theta - theta)))
            block["validation"] = _validate(sim, base, model, result, log.source, t, theta,
                                            validate, progress)
            doc[model] = block
            if model == "coulomb_viscous":
                check_not_degrees(log, doc, link, sim)
    finally:
        if own:
            sim.close()
    cv, vo = doc["coulomb_viscous"], doc["viscous_only"]
    doc["rms_ratio_viscous_over_coulomb"] = vo["rms_deg"] / max(cv["rms_deg"], 1e-12)
    # the thesis's other symptom: the viscous-only model swings on after the link has stopped
    centre = cv["theta1_offset"]
    doc["settling_time_s"] = {"measured": settling_time(t, theta - centre),
                              **{m: settling_time(t, fitted[m] - doc[m]["theta1_offset"])
                                 for m in MODELS}}
    doc["parameters"] = {"Fc1": cv["Fc"], "fv1": cv["fv"]}
    doc["uncertainty"] = {"Fc1": cv["Fc_stderr"], "fv1": cv["fv_stderr"]}

    def write(out: Path) -> None:
        from bench.sysid import report
        report.pendulum_release_outputs(out, doc, t, theta, fitted)
    return Estimate(doc, write)


def check_not_degrees(log: logs.Log, doc: dict, link: dict | None, sim) -> None:
    """A swing logged in degrees under the radian column ``theta1`` can lie within the pot's
    ±2.3 rad, and then no range check sees it; the fit does: read as radians the swing is a
    different pendulum the model cannot follow. When the fit is far from the noise, the same
    log read as degrees is fitted once more; if that explains it far better, the log is refused.
    """
    cv = doc["coulomb_viscous"]
    if log.columns_used.get("theta1") != "theta1" or cv["fit"]["residual_std"] < 5.0:
        return
    as_deg = logs.Log(log.t, {"theta1": np.radians(log["theta1"])}, log.source,
                      {"theta1": "theta1_deg"})
    try:
        t, theta, _ = _trimmed(as_deg)
        _, res = fit_model(sim, single_link_parameters(link), t, theta, "coulomb_viscous",
                           n_starts=1, seed=0)
    except SysidError:
        return
    # degrees read as radians: the fit is far from the noise, the same log read as degrees fits
    # at the noise, and the sample-to-sample noise is many times the pot's
    noise = noise_estimate(log["theta1"])
    if (res.residual_std < 2.0 and noise > 10 * sensing.pot_sigma_rad()
            and res.residual_std < 0.2 * cv["fit"]["residual_std"]):
        raise SysidError(f"{log.source}: column 'theta1' read as radians leaves residuals "
                         f"{cv['fit']['residual_std']:.0f}x the pot's noise and is "
                         f"{noise / sensing.pot_sigma_rad():.0f}x noisier than the pot; read as "
                         f"degrees it fits to {res.residual_std:.1f}x: looks like degrees (give "
                         "it as theta1_deg, or convert to radians)")


def noise_estimate(x: np.ndarray) -> float:
    """The white-noise σ of a sampled signal from its third differences (a swing's own curvature
    barely shows in them at 100 Hz), robustly (median absolute deviation)."""
    d3 = np.diff(x, 3)
    return float(1.4826 * np.median(np.abs(d3 - np.median(d3))) / math.sqrt(20))


SETTLED_DEG = 0.5


def settling_time(t: np.ndarray, theta: np.ndarray, band_deg: float = SETTLED_DEG) -> float | None:
    """When the swing last leaves ±band_deg about the hanging position (None: still swinging
    at the end of the log)."""
    out = np.flatnonzero(np.abs(theta) > math.radians(band_deg))
    if out.size == 0:
        return 0.0
    if out[-1] >= len(t) - 1 - int(round(1.0 / max(float(np.median(np.diff(t))), 1e-6))):
        return None          # outside the band within the last second: not settled
    return float(t[out[-1] + 1])


def _validate(sim, base: dict, model: str, result, source: str, t: np.ndarray, theta: np.ndarray,
              validate: logs.Log | None, progress) -> dict:
    """Held-out check: friction from the fit, only the initial state refitted on the other data.

    With a second release log: that log. Without: fit the first half of this log, predict the
    second half from the state the fit reaches there (an honest out-of-sample prediction).
    """
    friction = {k: result.values[k] for k in MODELS[model]}
    if model == "viscous_only":
        friction["Fc1"] = 0.0
    if validate is not None:
        t2, theta2, _ = _trimmed(validate)
        # the same pot: its offset carries over, only the release's own state is refitted
        friction[OFFSET] = result.values[OFFSET]
        free = _initial_params(t2, theta2, offset=result.values[OFFSET])
        prob = _problem(sim, base, t2, theta2, [p.name for p in free], friction)
        res2 = fit(prob.residuals, free, n_starts=1)
        err = prob.simulate(res2.x)["theta1"] - theta2
        return {"kind": "second log", "log": validate.source,
                "rms_deg": math.degrees(float(np.sqrt(np.mean(err ** 2)))),
                "samples": int(len(t2))}
    half = len(t) // 2
    if half < 50:
        return {"kind": "none", "reason": "log too short to split"}
    guess = dict(result.values)
    prob_h, res_h = fit_model(sim, base, t[:half], theta[:half], model, n_starts=1, seed=0,
                              guess=guess)
    pred = prob_h.simulate(res_h.x, t)["theta1"]
    err = pred[half:] - theta[half:]
    fr = {k: res_h.values[k] for k in MODELS[model]}
    return {"kind": "second half", "fitted_on_s": [0.0, float(t[half - 1])],
            "predicted_s": [float(t[half]), float(t[-1])],
            "rms_deg": math.degrees(float(np.sqrt(np.mean(err ** 2)))),
            "friction_first_half": fr}


class PendulumRelease(Experiment):
    name = NAME
    help = ("single link released from an angle: pivot friction, Coulomb+viscous vs "
            "viscous-only (thesis §6.1)")
    truth_names = ("Fc1", "fv1")
    simulated_files = ("release.csv", "truth.json")
    seconds_per_log_second = 0.05

    def add_arguments(self, p, estimate, simulate) -> None:
        from bench.values import number_arg
        estimate.add_argument("--validate", type=Path, metavar="FILE",
                              help="a second release log to validate on (default: the second half)")
        simulate.add_argument("--theta1", type=number_arg("--theta1", low=-120, high=120),
                              default=30.0, metavar="DEG", help="release angle")
        simulate.add_argument("--duration", type=number_arg("--duration", low=0, high=3600,
                                                            low_open=True),
                              default=20.0, metavar="S", help="swing time logged")
        simulate.add_argument("--hold", type=number_arg("--hold", low=0, high=60), default=0.5,
                              metavar="S", help="held still before release")

    def input_files(self, opts) -> list[Path]:
        return [Path(f) for f in (opts.log, getattr(opts, "validate", None)) if f is not None]

    def simulate(self, opts, out_dir, *, seed, truth, overrides) -> dict:
        return simulate(out_dir, seed=seed, theta0_deg=opts.theta1, duration=opts.duration,
                        hold=opts.hold, truth=truth, link=overrides)

    def read(self, opts) -> dict:
        return {"log": read(opts.log),
                "validate": read(opts.validate) if getattr(opts, "validate", None) else None}

    def estimate(self, opts, logs, *, overrides, seed, progress) -> Estimate:
        return run_estimate(logs["log"], link=overrides, n_starts=opts.starts, seed=seed,
                            validate=logs["validate"], progress=progress)

    def quality(self, doc) -> list[str]:
        cv = doc["coulomb_viscous"]
        return (fit_quality(cv["metrics"], "Coulomb + viscous fit")
                + stderr_quality(doc["uncertainty"], "Coulomb + viscous fit"))

    def summary(self, doc) -> str:
        cv, vo = doc["coulomb_viscous"], doc["viscous_only"]
        rows = [f"{'model':<20} {'Fc [N m]':>20} {'fv [N m s/rad]':>20} {'RMS [deg]':>10} "
                f"{'fit [%]':>8} {'valid. RMS':>10}",
                f"{'Coulomb + viscous':<20} {pm(cv['Fc'], cv['Fc_stderr']):>20} "
                f"{pm(cv['fv'], cv['fv_stderr']):>20} {cv['rms_deg']:>10.3f} "
                f"{cv['fit_percent']:>8.2f} {cv['validation'].get('rms_deg', math.nan):>10.3f}",
                f"{'viscous only':<20} {'-':>20} {pm(vo['fv'], vo['fv_stderr']):>20} "
                f"{vo['rms_deg']:>10.3f} {vo['fit_percent']:>8.2f} "
                f"{vo['validation'].get('rms_deg', math.nan):>10.3f}",
                f"RMS ratio viscous-only / Coulomb+viscous: "
                f"{doc['rms_ratio_viscous_over_coulomb']:.2f} (thesis: 13.6 / 3.5 = 3.9)"]
        st = doc["settling_time_s"]
        rows.append("settles within ±0.5°: " + ", ".join(
            f"{k.replace('_', ' ')} {'at %.1f s' % v if v is not None else 'not in the log'}"
            for k, v in st.items()))
        return "\n".join(rows)


EXPERIMENT = PendulumRelease()
