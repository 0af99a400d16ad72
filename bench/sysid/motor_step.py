"""Motor step on the hanging robot (ROBOT.md §10.3, thesis §6.3).

The robot hangs at rest, the motor is enabled and its voltage stepped 0 → 5 V (duty 5/48). From
θ1 (pot), θ2 (encoder) and the controller's current the fit recovers the motor and gearbox
parameters k_m, R_m and eta_gear (so k_m·eta, the torque per amp at the joint over N, eq 6.1) over
the 0–1.25 s transient (later the real robot is locked by static friction, thesis Fig 6.7), with
the sensors' zero offsets (their readings while the robot hangs straight down at rest) as nuisance
parameters. The controller's current limits are estimated first
from the whole current log (bench.sysid.current_limits) and held fixed in the fit.

Step time: the step fell between the last sample without current and the first with it (the
plant's motor has no inductance, so its current jumps with the step). The fit starts at that first
sample and fits ``step_lead``, the time since the step (within one sample period), with the robot
at rest at the step: the current's fast initial fall (back-EMF) pins it down.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

import numpy as np

from bench.files import write_json
from bench.sysid import current_limits, logs, sensing
from bench.sysid.common import LEAD, TrajectoryProblem, fit_block
from bench.sysid.errors import SysidError
from bench.sysid.estimator import FreeParam, fit, rms
from bench.sysid.experiment import Estimate, Experiment, fit_quality, pm, stderr_quality
from bench.sysid.simulators import (FIT_H_INTERNAL, PlantSimulator, duty_for, fit_step,
                                    robot_parameters)

NAME = "motor-step"
MOTOR = ("k_m", "R_m", "eta_gear")
BOUNDS = {"k_m": (0.002, 0.5), "R_m": (0.02, 20.0), "eta_gear": (0.05, 1.0)}
CHANNELS = [logs.THETA1, logs.THETA2, logs.CURRENT]
WINDOW = 1.25
OFFSET_LIMIT_DEG = 5.0


def read(path: str | Path, current_log: str | Path | None = None) -> logs.Log:
    """The step log; with ``current_log`` the current comes from that separate log (e.g. ESCON
    Studio's, 15.7 ms a sample, on the same clock), kept on its own time stamps as
    ``log.current_log``."""
    if current_log is None:
        return logs.read_log(path, CHANNELS, min_duration=1.0, min_samples=60)
    log = logs.read_log(path, CHANNELS[:2], min_duration=1.0, min_samples=60)
    cur = current_limits.read(current_log)
    overlap = min(log.t[-1], cur.t[-1]) - max(log.t[0], cur.t[0])
    if overlap < 1.0:
        raise SysidError(f"{current_log}: covers t = {cur.t[0]:g}..{cur.t[-1]:g} s, {path} covers "
                         f"t = {log.t[0]:g}..{log.t[-1]:g} s: they overlap by less than 1 s (the "
                         "two logs must share a clock)")
    log.current_log = cur
    log.source = f"{log.source} + {cur.source}"
    return log


def simulate(out_dir: str | Path, *, seed: int = 1, volts: float = 5.0, duration: float = 3.0,
             pre: float = 0.5, rate: float = 100.0, truth: dict | None = None,
             overrides: dict | None = None, lead: float | None = None,
             current_period: float | None = None) -> dict:
    """The step on the bench: robot hanging at rest, motor enabled, duty volts/V_supply from
    between two samples (``lead`` before the first sample after ``pre``; default a seeded draw
    within the sample period, as on a real logger); pot, encoder and current monitor models.
    Writes step.csv and truth.json; with ``current_period`` (ESCON Studio: 0.0157 s) the current
    goes to its own current.csv on that period (same clock) instead of a step.csv column."""
    out_dir = Path(out_dir)
    params = robot_parameters(overrides)
    params.update(truth or {})
    params.update(theta1_0=0.0, theta2_0=0.0, omega1_0=0.0, omega2_0=0.0)
    duty = duty_for(volts, params)
    if lead is None:
        lead = float(np.random.default_rng(seed + 2000).uniform(0.05, 0.95)) / rate
    if not 0 <= lead < 1.0 / rate:
        raise SysidError(f"lead {lead} must be within one sample period [0, {1 / rate:g}) s")
    n_pre = int(round(pre * rate))
    t_step = n_pre / rate - lead
    names = ["theta1", "theta2", "motor_current"]
    inputs = {"motor_enable": True, "motor_duty": duty}
    if current_period is None:
        with PlantSimulator(step=1.0 / rate) as sim:
            res = sim.run(params, duration, names, inputs=inputs, lead=lead)
        # at rest before the step (zero duty: no current, no torque); row 0 of the run is the
        # first sample after the step, ``lead`` after it
        th1, th2, cur = (np.concatenate([np.zeros(n_pre), res[n]]) for n in names)
    else:
        # two clocks: simulate finely from the step, sample the angles at the log's rate and the
        # current at the ESCON's period
        fine = 1.0 / (rate * 40)
        with PlantSimulator(step=fine) as sim:
            res = sim.run(params, duration + 2 / rate, names, inputs=inputs)
        n_after = int(round(duration * rate))
        t_ang = (n_pre + np.arange(n_after)) / rate
        th1, th2 = (np.concatenate([np.zeros(n_pre), np.interp(t_ang - t_step, res["t"], res[n])])
                    for n in ("theta1", "theta2"))
        t_cur = np.arange(0.0, (n_pre + n_after) / rate, current_period)
        cur_c = np.where(t_cur >= t_step,
                         np.interp(t_cur - t_step, res["t"], res["motor_current"]), 0.0)
    t = np.arange(len(th1)) / rate
    # the sensor frames come from the SensorSuite (outputs the log does not hold are zero)
    if current_period is None:
        counts = sensing.measure({"theta1": th1, "theta2": th2, "motor_current": cur}, t, seed,
                                 (sensing.POT_COLUMN, sensing.ENC_COLUMN, sensing.CURRENT_COLUMN))
        cols = {sensing.POT_COLUMN: counts[sensing.POT_COLUMN],
                sensing.ENC_COLUMN: counts[sensing.ENC_COLUMN],
                "motor_current": sensing.current_counts_to_amps(counts[sensing.CURRENT_COLUMN])}
    else:
        cols = sensing.measure({"theta1": th1, "theta2": th2}, t, seed,
                               (sensing.POT_COLUMN, sensing.ENC_COLUMN))
        amps = sensing.current_counts_to_amps(sensing.measure(
            {"motor_current": cur_c}, t_cur, seed + 1000,
            (sensing.CURRENT_COLUMN,))[sensing.CURRENT_COLUMN])
        cur_path = logs.write_csv(out_dir / "current.csv", t_cur, {"motor_current": amps},
                                  comment=f"bench sysid {NAME} simulate: current every "
                                          f"{current_period * 1e3:g} ms, seed {seed}")
    path = logs.write_csv(out_dir / "step.csv", t, cols,
                          comment=f"bench sysid {NAME} simulate ({volts} V step at {pre} s), seed {seed}")
    doc = {"experiment": NAME, "seed": seed, "volts": volts, "duty": duty,
           "step_time": t_step,
           "truth": {**{k: params[k] for k in (*MOTOR, "I_peak", "I_cont", "t_peak")},
                     **({"step_lead": lead} if current_period is None else {})},
           "fixed": {k: params[k] for k in ("N_gear", "V_supply", "Fc1", "fv1", "Fc2", "fv2")},
           "log": str(path)}
    if current_period is not None:
        doc["current_log"] = str(cur_path)
    truth_path = write_json(out_dir / "truth.json", doc)
    return {**doc, "log": path, "truth_file": truth_path}


def step_index(current: np.ndarray) -> int:
    """The first sample whose current stands above the noise: the instant of the step."""
    thr = max(10 * sensing.current_sigma_a(), 0.3)
    on = np.flatnonzero(np.abs(current) > thr)
    if on.size == 0:
        raise SysidError(f"the current never exceeds {thr:.2f} A: no motor step in this log")
    return int(on[0])


def _elbow_speed(t: np.ndarray, theta2: np.ndarray) -> np.ndarray:
    """Elbow speed from the encoder: a Savitzky-Golay derivative (a plain difference of 0.18°
    counts at 100 Hz is ±0.3 rad/s of noise, ±1.5 A through the back-EMF)."""
    from scipy.signal import savgol_filter      # imported here: `bench` starts fast
    return savgol_filter(theta2, 9, 2, deriv=1, delta=float(np.median(np.diff(t))))


def _linear_guess(w2: np.ndarray, cur: np.ndarray, volts: float, base: dict) -> tuple[float, float]:
    """Starting R_m and k_m from the armature law I = (V u − k_m N ω2) / R, a straight line in
    the measured elbow speed (unlimited samples only); datasheet values if the line is useless."""
    ok = np.zeros(len(cur), bool)
    ok[4:-4] = True
    ok &= np.abs(cur) < 0.98 * base["I_peak"]
    R, km = base["R_m"], base["k_m"]
    if ok.sum() >= 10 and np.ptp(w2[ok]) > 0.2:
        slope, icpt = np.polyfit(w2[ok], cur[ok], 1)
        if icpt * volts > 0 and slope * volts < 0:
            R = volts / icpt
            km = -slope * R / base["N_gear"]
    return (float(np.clip(R, *BOUNDS["R_m"])) * (1 - 1e-9),
            float(np.clip(km, *BOUNDS["k_m"])) * (1 - 1e-9))


def estimate(log: logs.Log, *, volts: float = 5.0, window: float = WINDOW,
             overrides: dict | None = None, n_starts: int = 3, seed: int = 0,
             out_dir: str | Path | None = None, progress: Callable[[str], None] | None = None,
             sim=None) -> dict:
    """Fit the motor and gearbox to a step log; with ``out_dir``, write every output there."""
    est = run_estimate(log, volts=volts, window=window, overrides=overrides, n_starts=n_starts,
                       seed=seed, progress=progress, sim=sim)
    if out_dir is not None:
        from bench.sysid.run import write_outputs
        write_outputs(Path(out_dir), est)
    return est.doc


def run_estimate(log: logs.Log, *, volts: float = 5.0, window: float = WINDOW,
                 overrides: dict | None = None, n_starts: int = 3, seed: int = 0,
                 progress: Callable[[str], None] | None = None, sim=None) -> Estimate:
    say = progress or (lambda _m: None)
    base = robot_parameters(overrides)
    duty = duty_for(volts, base)
    # the current may come on its own clock (a separate log): the step is found in it
    cur_log = log.current_log
    t_cur = cur_log.t if cur_log is not None else log.t
    i_cur = cur_log["motor_current"] if cur_log is not None else log["motor_current"]
    dt_cur = float(np.median(np.diff(t_cur)))
    ic = step_index(i_cur)
    t0 = float(t_cur[ic])                      # first current sample after the step
    ia = int(np.searchsorted(log.t, t0 - 1e-9))  # first angle sample at or after it
    ta_all = log.t[ia:] - t0
    tc_all = t_cur[ic:] - t0
    if min(ta_all[-1], tc_all[-1]) < min(window, 0.5):
        raise SysidError(f"{log.source}: only {min(ta_all[-1], tc_all[-1]):.2f} s after the step "
                         f"at t={t0:.2f} s")
    pre = slice(0, max(int(np.searchsorted(log.t, t0 - dt_cur - 1e-9)), 1))
    if pre.stop >= 5 and np.ptp(log["theta2"][pre]) > math.radians(1.0):
        raise SysidError(f"{log.source}: the elbow moves by {math.degrees(np.ptp(log['theta2'][pre])):.1f}° "
                         "before the step: the robot must hang at rest")

    # the limits first, from the whole current log
    limits = current_limits.estimate(t_cur, i_cur, I_peak_nominal=base["I_peak"],
                                     source=cur_log.source if cur_log is not None else log.source)
    lim_params = current_limits.parameters_from(limits)
    base.update(lim_params)

    na = int(np.searchsorted(ta_all, window + 1e-9))
    nc = int(np.searchsorted(tc_all, window + 1e-9))
    t, tc = ta_all[:na], tc_all[:nc]
    meas = {"theta1": log["theta1"][ia:ia + na], "theta2": log["theta2"][ia:ia + na],
            "motor_current": i_cur[ic:ic + nc]}
    times = {"theta1": t, "theta2": t, "motor_current": tc}
    sig = {"theta1": sensing.pot_sigma_rad(), "theta2": sensing.enc_sigma_rad(),
           "motor_current": sensing.current_sigma_a()}
    w2_meas = _elbow_speed(t, meas["theta2"])
    R_guess, km_guess = _linear_guess(np.interp(tc, t, w2_meas), meas["motor_current"],
                                      duty * base["V_supply"], base)
    # hanging at rest = θ1 = θ2 = 0; what the sensors read there is their zero offset
    lim = math.radians(OFFSET_LIMIT_DEG)
    th1, th2 = float(np.median(log["theta1"][pre])), float(np.median(log["theta2"][pre]))
    for name, v in (("θ1", th1), ("θ2", th2)):
        if abs(v) > 0.99 * lim:
            raise SysidError(f"{log.source}: {name} reads {math.degrees(v):.1f}° before the step; "
                             f"the robot must hang straight down (sensor zero within "
                             f"±{OFFSET_LIMIT_DEG:g}°)")
    free = [FreeParam("k_m", km_guess, *BOUNDS["k_m"]),
            FreeParam("R_m", R_guess, *BOUNDS["R_m"]),
            FreeParam("eta_gear", base["eta_gear"], *BOUNDS["eta_gear"]),
            FreeParam("theta1_offset", th1, -lim, lim, "rad"),
            FreeParam("theta2_offset", th2, -lim, lim, "rad"),
            # the step fell between the last quiet current sample and the first with current
            FreeParam(LEAD, 0.5 * dt_cur, 0.0, dt_cur, "s")]
    base.update(theta1_0=0.0, theta2_0=0.0, omega1_0=0.0, omega2_0=0.0)
    inputs = {"motor_enable": True, "motor_duty": duty}
    # a current on its own clock is compared between simulation samples: simulate finer
    step = fit_step(log.dt) if cur_log is None else min(fit_step(min(log.dt, dt_cur)) / 5, 0.002)
    own = sim is None
    sim = sim or PlantSimulator(step=step, h_internal=FIT_H_INTERNAL)
    try:
        prob = TrajectoryProblem(sim, base, t, meas, sig, [p.name for p in free], inputs=inputs,
                                 times=times)
        say(f"{NAME}: fitting k_m, R_m, eta_gear on the first {t[-1]:.2f} s after the step")
        result = fit(prob.residuals, free, n_starts=n_starts, seed=seed, progress=progress)
        simd = prob.simulate(result.x, extra=("motor_torque", "omega2"))
        sim_tau_c = prob.simulate(result.x, t=tc, extra=("motor_torque",))["motor_torque"]
        full = TrajectoryProblem(sim, base, ta_all, {k: log[k][ia:] for k in ("theta1", "theta2")},
                                 sig, prob.free, inputs=inputs).simulate(result.x)
    finally:
        if own:
            sim.close()
    block = fit_block(result, meas, {k: simd[k] for k in meas}, {k: k for k in result.names})
    v = result.values
    N = base["N_gear"]
    # eq 6.1: joint torque from the logged current, against the model's torque (own speed) and the
    # motor law driven by the measured elbow speed (thesis Fig 6.6)
    tau_meas = v["k_m"] * v["eta_gear"] * N * meas["motor_current"]
    i_lim = base["I_peak"]
    i_ms = np.clip((duty * base["V_supply"] - v["k_m"] * N * np.interp(tc, t, w2_meas)) / v["R_m"],
                   -i_lim, i_lim)
    tau_ms = v["eta_gear"] * N * v["k_m"] * i_ms
    # k_m*eta's standard error through the covariance of the two
    names = result.names
    ik, ie = names.index("k_m"), names.index("eta_gear")
    cov = np.outer(result.stderr, result.stderr) * result.corr
    g = np.zeros(len(names))
    g[ik], g[ie] = v["eta_gear"], v["k_m"]
    kme_se = float(math.sqrt(max(g @ cov @ g, 0.0)))
    doc = {"experiment": NAME, "log": log.source, "volts": volts, "duty": duty,
           "step_time": t0 - v[LEAD], "step_lead": {"value": v[LEAD],
                                                                 "stderr": result.sigmas[LEAD]},
           "window_s": float(t[-1]), "samples": int(len(t)),
           "simulator": sim.name, "fit": block,
           "estimates": {k: {"value": v[k], "stderr": result.sigmas[k]} for k in MOTOR},
           "k_m_eta": {"value": v["k_m"] * v["eta_gear"], "stderr": kme_se},
           "stall_torque": {"value": v["eta_gear"] * N * v["k_m"] * base["V_supply"] / v["R_m"],
                            "meaning": "eta N k_m V / R at full duty, unlimited (sigma of eq 2.30)"},
           "torque": {"rms_model_vs_current_Nm": rms(sim_tau_c - tau_meas),
                      "rms_measured_speed_vs_current_Nm": rms(tau_ms - tau_meas),
                      "peak_from_current_Nm": float(np.max(np.abs(tau_meas)))},
           "after_window": {"rms_deg_theta1": math.degrees(rms(full["theta1"] - log["theta1"][ia:])),
                            "rms_deg_theta2": math.degrees(rms(full["theta2"] - log["theta2"][ia:]))},
           "current_limits": limits,
           "parameters": {**{k: v[k] for k in MOTOR}, **lim_params},
           "uncertainty": {k: result.sigmas[k] for k in MOTOR}}

    def write(out: Path) -> None:
        _outputs(out, doc, t, tc, meas, simd, sim_tau_c, tau_meas, tau_ms, ta_all, log, ia, full)
    return Estimate(doc, write)


def _outputs(out: Path, doc, t, tc, meas, simd, sim_tau_c, tau_meas, tau_ms, t_all, log, i0,
             full) -> None:
    from bench.sysid import plots, report
    deg = 180 / math.pi
    est = doc["estimates"]
    table = ["| parameter | estimate | datasheet (Table 3.5) |", "|---|---|---|",
             f"| k_m [N m/A] | {est['k_m']['value']:.4g} ± {est['k_m']['stderr']:.2g} | 0.0277 |",
             f"| R_m [Ω] | {est['R_m']['value']:.4g} ± {est['R_m']['stderr']:.2g} | 0.39 |",
             f"| eta_gear | {est['eta_gear']['value']:.4g} ± {est['eta_gear']['stderr']:.2g} | ~0.72 |",
             f"| k_m·eta [N m/A] | {doc['k_m_eta']['value']:.4g} ± {doc['k_m_eta']['stderr']:.2g} | 0.0199 |",
             "", f"Fitted window: 0–{doc['window_s']:.2f} s after the step at {doc['step_time']:.2f} s.",
             f"Torque (eq 6.1) RMS: model vs current {doc['torque']['rms_model_vs_current_Nm']:.3f} N m, "
             f"measured-speed model vs current {doc['torque']['rms_measured_speed_vs_current_Nm']:.3f} N m."]
    lim = doc["current_limits"]
    extra = ["## Controller current limits", ""]
    if lim.get("limited"):
        pk = lim["I_peak"]
        extra += [f"- continuous: {lim['I_cont']['value']:.3f} ± {lim['I_cont']['stderr']:.2g} A",
                  f"- peak: {pk['value']:.3f} A" + ("" if pk.get("observed") else
                                                     f" (not reached: nominal; the log peaks at {pk['lower_bound']:.2f} A)"),
                  f"- t_peak (I²t budget): {lim['t_peak']['value']:.3f} s; drop at t = {lim['drop_time']:.2f} s"]
    else:
        extra.append(f"- no limit reached ({lim.get('reason')})")
    extra += ["", "![torque](torque_eq6_1.png)", "", "![full log](step_full.png)"]
    report.generic_fit_outputs(out, doc, "Motor step: motor and gearbox", "step_transient.png", t,
                               [("theta1", "θ1", meas["theta1"]), ("theta2", "θ2", meas["theta2"]),
                                ("motor_current", "I", meas["motor_current"], tc)],
                               [simd["theta1"], simd["theta2"], simd["motor_current"]],
                               {"theta1": deg, "theta2": deg}, {"theta1": "deg", "theta2": "deg",
                                                                "motor_current": "A"},
                               table, extra)
    plots.lines(out / "torque_eq6_1.png",
                [("from current (eq 6.1)", tc, tau_meas), ("model (own speed)", tc, sim_tau_c),
                 ("model (measured speed)", tc, tau_ms)],
                "Elbow torque: from the logged current vs the motor model", "torque [N m]")
    plots.lines(out / "step_full.png",
                [("θ2 measured", t_all, log["theta2"][i0:] * deg), ("θ2 fitted model", t_all, full["theta2"] * deg),
                 ("θ1 measured", t_all, log["theta1"][i0:] * deg), ("θ1 fitted model", t_all, full["theta1"] * deg)],
                "Motor step, whole log (fitted on the shaded window)", "angle [deg]",
                vspan=(0.0, doc["window_s"]))


class MotorStep(Experiment):
    name = NAME
    help = "0 → 5 V step on the hanging robot: k_m, R_m, eta_gear, current limits (§6.3)"
    truth_names = ("k_m", "R_m", "eta_gear", "I_peak", "I_cont", "t_peak")
    simulated_files = ("step.csv", "current.csv", "truth.json")
    seconds_per_log_second = 0.0       # the fit covers --window, not the whole log

    def add_arguments(self, p, estimate, simulate) -> None:
        from bench.values import number_arg
        p.add_argument("--volts", type=number_arg("--volts", low=-1000, high=1000), default=5.0,
                       metavar="V", help="step voltage (duty = V / V_supply)")
        estimate.add_argument("--current-log", type=Path, metavar="FILE",
                              help="the current in its own CSV (t, motor_current; e.g. ESCON "
                                   "Studio's 15.7 ms log on the same clock) instead of a column "
                                   "of --log")
        estimate.add_argument("--window", type=number_arg("--window", low=0, high=60,
                                                          low_open=True),
                              default=WINDOW, metavar="S",
                              help="transient fitted after the step (thesis: 0–1.25 s)")
        simulate.add_argument("--duration", type=number_arg("--duration", low=0, high=600,
                                                            low_open=True),
                              default=3.0, metavar="S", help="logged after the step")
        simulate.add_argument("--pre", type=number_arg("--pre", low=0, high=60), default=0.5,
                              metavar="S", help="logged before the step")
        simulate.add_argument("--current-period", type=number_arg("--current-period", low=0,
                                                                  high=1, low_open=True),
                              default=None, metavar="S",
                              help="write the current to its own current.csv every S seconds "
                                   "(ESCON Studio: 0.0157) instead of a step.csv column")

    def input_files(self, opts) -> list[Path]:
        return [Path(f) for f in (opts.log, getattr(opts, "current_log", None)) if f is not None]

    def simulate(self, opts, out_dir, *, seed, truth, overrides) -> dict:
        return simulate(out_dir, seed=seed, volts=opts.volts, duration=opts.duration,
                        pre=opts.pre, truth=truth, overrides=overrides,
                        current_period=opts.current_period)

    def read(self, opts) -> dict:
        return {"log": read(opts.log, getattr(opts, "current_log", None))}

    def estimate(self, opts, logs, *, overrides, seed, progress) -> Estimate:
        return run_estimate(logs["log"], volts=opts.volts, window=opts.window,
                            overrides=overrides, n_starts=opts.starts, seed=seed,
                            progress=progress)

    def predicted_seconds(self, opts, logs) -> float:
        return 4.0 * min(opts.window, logs["log"].duration) * (opts.starts or 1)

    def quality(self, doc) -> list[str]:
        return (fit_quality(doc["fit"]["metrics"], "motor fit", angle_channels=("theta2", "motor_current"))
                + stderr_quality(doc["uncertainty"], "motor fit"))

    def summary(self, doc) -> str:
        est = {**doc["estimates"], "k_m*eta": doc["k_m_eta"]}
        rows = [f"{k:<10} {pm(e['value'], e['stderr'])}" for k, e in est.items()]
        rows.append(f"RMS angle error {doc['fit']['rms_deg']:.3f}°")
        rows.append(current_limits.limits_line(doc["current_limits"]))
        return "\n".join(rows)


EXPERIMENT = MotorStep()
