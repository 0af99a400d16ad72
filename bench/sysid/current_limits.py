"""The motor controller's effective current limits from a current log (ROBOT.md §5, thesis §6.3).

The ESCON delivered its 15 A peak for only 0.5-1 s and 3.7 A continuous. The plant models this as
an I²t budget (plant_fmu/c/model.c): the limit is I_peak while ∫(I² − I_cont²)⁺dt stays below
(I_peak² − I_cont²)·t_peak, then I_cont. From a log this reads as

- continuous limit: the flat level the current is held at after the drop;
- peak limit and its duration: a flat top before the drop (flat to the noise, without the drift
  a motor near stall below the limit shows), and how long it lasted: only when the demand exceeded
  the peak, e.g. a stall test; otherwise the peak is reported as not observed;
- t_peak: the I²t budget used up to the drop, over I_peak² − I_cont² (with the observed peak, or
  the nominal one when the peak was not reached): the plant's own parameter.

Levels carry a standard error (std / √n of the plateau samples); times a one-sample resolution.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from bench import files
from bench.files import write_json
from bench.sysid import logs, sensing
from bench.sysid.errors import SysidError
from bench.sysid.experiment import Estimate, Experiment, pm
from bench.sysid.simulators import PlantSimulator, duty_for, plant_defaults

NAME = "current-limits"


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index pairs of the True runs of mask (stop exclusive)."""
    d = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _level(a: np.ndarray) -> dict:
    return {"value": float(np.median(a)), "stderr": float(np.std(a) / math.sqrt(len(a)) + 1e-12),
            "samples": int(len(a))}


def _clipped_flat(t: np.ndarray, a: np.ndarray, sigma: float) -> bool:
    """A current held at a limit is flat to within the noise: no trend, no curvature. A motor
    near stall below the limit drifts with its speed (back-EMF), which this tells apart."""
    c = np.polyfit(t - t[0], a, 1)
    drift = abs(c[0]) * (t[-1] - t[0])
    resid = a - np.polyval(c, t - t[0])
    return drift < 3 * sigma and float(np.std(resid)) < 2 * sigma


def estimate(t: np.ndarray, current: np.ndarray, *, I_peak_nominal: float = 15.0,
             sigma: float | None = None, source: str = "") -> dict:
    sigma = sensing.current_sigma_a() if sigma is None else sigma
    a = np.abs(np.asarray(current, dtype=float))
    dt = float(np.median(np.diff(t)))
    imax = float(a.max())
    if imax < 20 * sigma:
        raise SysidError(f"{source}: the current never rises above the noise (max {imax:.3g} A): "
                         "no limits to estimate")
    tol = max(4 * sigma, 0.01 * imax)
    # the drop: the first fall of more than 15 % of the maximum within 3 samples, to a level the
    # current then holds (a back-EMF decay is slower and does not hold flat)
    k = 3
    falls = np.flatnonzero(a[:-k] - a[k:] > 0.15 * imax)
    drop = None
    for i in falls:
        j = i + k
        tail = a[j:]
        if len(tail) < 10:
            break
        level = float(np.median(tail[: max(10, int(0.3 / dt))]))
        held = np.abs(tail - level) < tol
        run = _runs(held)
        if run and run[0][0] <= 2 and (run[0][1] - run[0][0]) * dt >= 0.2:
            # the exact drop sample: the last one above the mid level between before and after
            mid = 0.5 * (a[i] + level)
            above = np.flatnonzero(a[: j + 1] > mid)
            drop = int(above[-1]) + 1 if above.size else j
            cont_idx = np.arange(j + run[0][0], j + run[0][1])
            break
    out: dict = {"log": source, "sample_period": dt, "max_current": imax}
    if drop is None:
        out.update(limited=False, reason="no drop to a held level: the continuous limit was not "
                   "reached (or the log ends before the drop)")
        return out
    cont = _level(a[cont_idx])
    out["limited"] = True
    out["I_cont"] = cont
    out["drop_time"] = float(t[drop])
    before = a[:drop]
    on = np.flatnonzero(before > max(20 * sigma, 0.2 * imax))
    t_on = float(t[on[0]]) if on.size else float(t[0])
    out["onset_time"] = t_on
    top = np.abs(before - before.max()) < max(4 * sigma, 0.002 * imax)
    runs = [r for r in _runs(top) if r[1] == drop or r[1] >= drop - 1]
    peak_observed = bool(runs) and (runs[-1][1] - runs[-1][0]) >= 5 and \
        _clipped_flat(t[runs[-1][0]:runs[-1][1]], before[runs[-1][0]:runs[-1][1]], sigma)
    if peak_observed:
        s, e = runs[-1]
        out["I_peak"] = {**_level(before[s:e]), "observed": True}
        out["peak_duration"] = {"value": float((e - s) * dt), "resolution": dt,
                                "from": float(t[s]), "to": float(t[drop])}
        I_peak = out["I_peak"]["value"]
    else:
        I_peak = I_peak_nominal
        out["I_peak"] = {"value": I_peak_nominal, "observed": False,
                         "lower_bound": float(before.max()),
                         "note": "the demand never exceeded the peak limit; nominal value used"}
    Ic = cont["value"]
    excess = np.clip(a[:drop] ** 2 - Ic ** 2, 0, None)
    budget = float(np.sum(excess) * dt)
    out["i2t_budget"] = budget
    out["t_peak"] = {"value": budget / max(I_peak ** 2 - Ic ** 2, 1e-9),
                     "resolution": dt * (I_peak ** 2) / max(I_peak ** 2 - Ic ** 2, 1e-9),
                     "meaning": "I2t budget / (I_peak^2 - I_cont^2), the plant's t_peak"}
    return out


def parameters_from(doc: dict) -> dict:
    """The plant parameters a current-limit estimate fixes."""
    if not doc.get("limited"):
        return {}
    p = {"I_cont": doc["I_cont"]["value"], "t_peak": doc["t_peak"]["value"]}
    if doc["I_peak"].get("observed"):
        p["I_peak"] = doc["I_peak"]["value"]
    return p


CHANNELS = [logs.CURRENT]


def read(path: str | Path) -> logs.Log:
    return logs.read_log(path, CHANNELS, min_duration=0.5, min_samples=30)


def simulate(out_dir: str | Path, *, seed: int = 1, volts: float = 12.0, duration: float = 3.0,
             pre: float = 0.2, rate: float = 100.0, truth: dict | None = None) -> dict:
    """A stall test on the bench: elbow locked, a voltage step whose stall current exceeds the
    peak limit; the current monitor (ADC) logs it. Writes current.csv (t, motor_current) and
    truth.json."""
    out_dir = Path(out_dir)
    params = plant_defaults()
    params.update(elbow_locked=True)
    params.update(truth or {})
    duty = duty_for(volts, params)
    with PlantSimulator(step=1.0 / rate) as sim:
        res = sim.run(params, duration, list(sensing.SUITE_INPUTS),
                      inputs={"motor_enable": True, "motor_duty": duty})
    # at rest before the step: the first sample (no current yet) repeated
    n_pre = int(round(pre * rate))
    outputs = {k: np.concatenate([np.full(n_pre, v[0]), v[1:]]) for k, v in res.items() if k != "t"}
    outputs["motor_current"][:n_pre] = 0.0
    t = np.arange(len(outputs["motor_current"])) / rate
    counts = sensing.measure(outputs, t, seed, (sensing.CURRENT_COLUMN,))[sensing.CURRENT_COLUMN]
    amps = sensing.current_counts_to_amps(counts)
    path = logs.write_csv(out_dir / "current.csv", t, {"motor_current": amps},
                          comment=f"bench sysid {NAME} simulate (stall test, {volts} V), seed {seed}")
    doc = {"experiment": NAME, "seed": seed, "volts": volts, "step_time": pre,
           "truth": {k: params[k] for k in ("I_peak", "I_cont", "t_peak")}, "log": str(path)}
    truth_path = write_json(out_dir / "truth.json", doc)
    return {**doc, "log": path, "truth_file": truth_path}


def outputs(out: Path, doc: dict, t: np.ndarray, current: np.ndarray) -> None:
    """Every output: current.png, report.md, estimates.json and params.toml (a limit was seen)."""
    from bench.sysid.run import write_outputs
    write_outputs(out, Estimate(doc, lambda o: _write(o, doc, t, current)))


def _write(out: Path, doc: dict, t: np.ndarray, current: np.ndarray) -> None:
    """current.png and report.md."""
    from bench.sysid import plots
    from bench.sysid.report import quality_lines
    h = []
    md = ["# Controller current limits", "", f"Log: `{doc.get('log', '')}`", "",
          *quality_lines(doc)]
    if doc.get("limited"):
        pk = doc["I_peak"]
        h = [(f"I_cont {doc['I_cont']['value']:.2f} A", doc["I_cont"]["value"])]
        if pk.get("observed"):
            h.append((f"I_peak {pk['value']:.2f} A", pk["value"]))
        md += [f"- continuous limit: {doc['I_cont']['value']:.3f} ± {doc['I_cont']['stderr']:.2g} A",
               f"- peak limit: {pk['value']:.3f} A" + (f" held {doc['peak_duration']['value']:.2f} s"
                                                       if pk.get("observed") else
                                                       f" (not reached; log max {pk['lower_bound']:.2f} A)"),
               f"- t_peak (I²t budget): {doc['t_peak']['value']:.3f} s (resolution "
               f"{doc['t_peak']['resolution']:.2g} s); drop at t = {doc['drop_time']:.2f} s",
               "", "Thesis §6.3: 15 A for 0.5–1 s, 3.7 A continuous (datasheet: 15 A < 20 s, 5 A)."]
    else:
        md.append(f"No limit reached: {doc.get('reason')}.")
    plots.lines(out / "current.png", [("|current|", t, np.abs(current))],
                "Motor controller output current", "current [A]", hlines=h)
    md += ["", "![current](current.png)", ""]
    files.write_text(out / "report.md", "\n".join(md))


def limits_line(doc: dict) -> str:
    """One line saying which limits a current log shows."""
    if not doc.get("limited"):
        return f"current limits: none reached ({doc.get('reason')}); max {doc['max_current']:.2f} A"
    pk = doc["I_peak"]
    peak = (f"{pk['value']:.2f} A for {doc['peak_duration']['value']:.2f} s" if pk.get("observed")
            else f"not reached (log max {pk['lower_bound']:.2f} A; nominal {pk['value']:.1f} A)")
    return (f"current limits: continuous {pm(doc['I_cont']['value'], doc['I_cont']['stderr'])} A, "
            f"peak {peak}, t_peak (I²t) {doc['t_peak']['value']:.3f} s, drop at "
            f"{doc['drop_time']:.2f} s")


class CurrentLimits(Experiment):
    name = NAME
    help = "controller's peak/continuous current limits from a current log (§6.3)"
    truth_names = ("I_peak", "I_cont", "t_peak")
    simulated_files = ("current.csv", "truth.json")
    multistart = False

    def add_arguments(self, p, estimate, simulate) -> None:
        from bench.values import number_arg
        estimate.add_argument("--i-peak", type=number_arg("--i-peak", low=0, high=1000,
                                                          low_open=True),
                              default=None, metavar="A",
                              help="nominal peak limit used when the log never reaches it "
                                   "(default: the plant's I_peak)")
        simulate.add_argument("--volts", type=number_arg("--volts", low=-1000, high=1000),
                              default=12.0, metavar="V", help="stall-test voltage (elbow locked)")
        simulate.add_argument("--duration", type=number_arg("--duration", low=0, high=600,
                                                            low_open=True),
                              default=3.0, metavar="S", help="logged after the step")

    def simulate(self, opts, out_dir, *, seed, truth, overrides) -> dict:
        return simulate(out_dir, seed=seed, volts=opts.volts, duration=opts.duration,
                        truth={**overrides, **truth})

    def read(self, opts) -> dict:
        return {"log": read(opts.log)}

    def estimate(self, opts, logs, *, overrides, seed, progress) -> Estimate:
        log = logs["log"]
        i_peak = opts.i_peak if opts.i_peak is not None else overrides.get(
            "I_peak", plant_defaults()["I_peak"])
        doc = estimate(log.t, log["motor_current"], I_peak_nominal=i_peak, source=log.source)
        doc["experiment"] = NAME
        doc["parameters"] = parameters_from(doc)
        return Estimate(doc, lambda out: _write(out, doc, log.t, log["motor_current"]))

    def summary(self, doc) -> str:
        return limits_line(doc)


EXPERIMENT = CurrentLimits()
