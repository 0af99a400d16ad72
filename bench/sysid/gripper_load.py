"""Gripper load test (ROBOT.md §6 and §10.4, thesis §8.1.2, Table 8.2).

The gripper holds the line with a 3 kg mass hung from it and is pulled down through a spring scale
until it lets go (180 N in the thesis). From a pull log (t, force in N, orthogonal to the line)
the estimate finds the let-go (the first fall of more than half the force reached, within
``drop_window`` seconds), takes the peak force before it, and prints the margin of that capacity
over the peak orthogonal reaction forces of

- standard swings simulated on the plant (below; the bench has no scenario library sysid could
  read yet, so these stand in for "the bench's scenarios"), and
- the thesis's manoeuvres, Table 8.2: vibration damper 130 N, swing-up 265 N, jumper-to-main 275 N.

The capacity feeds back to the plant as F_hold_max.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from bench import files
from bench.files import write_json
from bench.sysid import logs
from bench.sysid.errors import SysidError
from bench.sysid.experiment import Estimate, Experiment
from bench.sysid.simulators import PlantSimulator, plant_defaults

NAME = "gripper-load"
CHANNELS = [logs.FORCE]
TABLE_8_2 = [("vibration damper (Table 8.2, slope 0°)", 130.0),
             ("swing-up (Table 8.2, slope 0°)", 265.0),
             ("jumper to main conductor (Table 8.2, slope 45°)", 275.0)]

# Standard swings: (name, initial state and inputs, duration). Motor swings run at constant duty.
STANDARD_SWINGS = [
    ("release from the brachiation start pose (θ1 30°, θ2 60°, motor off)",
     {"theta1_0": math.radians(30), "theta2_0": math.radians(60)}, {"motor_enable": False}, 3.0),
    ("fall from horizontal, links aligned (θ1 90°, θ2 0°, motor off)",
     {"theta1_0": math.radians(90), "theta2_0": 0.0}, {"motor_enable": False}, 3.0),
    ("elbow kick from hanging (12 V step)",
     {"theta1_0": 0.0, "theta2_0": 0.0}, {"motor_enable": True, "motor_duty": 12 / 48}, 2.0),
]


def read(path: str | Path) -> logs.Log:
    return logs.read_log(path, CHANNELS, min_duration=0.5, min_samples=20)


def find_let_go(t: np.ndarray, force: np.ndarray, drop_window: float = 0.1,
                source: str = "") -> dict:
    f = np.asarray(force, dtype=float)
    dt = float(np.median(np.diff(t)))
    k = max(1, int(round(drop_window / dt)))
    running = np.maximum.accumulate(f)
    ahead = np.array([f[i + 1:i + 1 + k].min() if i + 1 < len(f) else f[i] for i in range(len(f))])
    drop = np.flatnonzero((running - ahead > 0.5 * running) & (running > 0))
    if drop.size == 0:
        raise SysidError(f"{source}: the force never falls by half within {drop_window:g} s: the "
                         f"gripper did not let go in this log (highest force {f.max():.1f} N, a "
                         "lower bound only)")
    i = int(drop[0])
    below = np.flatnonzero(f[i + 1:] < 0.5 * running[i])
    i_drop = i + int(below[0])          # the last sample before the force has halved
    i_peak = int(np.argmax(f[:i_drop + 1]))
    pre = f[max(0, i_peak - int(1.0 / dt)):i_peak + 1]
    # the scale's noise from the second differences of the last second before the peak
    noise = float(np.std(np.diff(pre, 2)) / math.sqrt(6)) if len(pre) > 5 else float("nan")
    lo = max(0, i_peak - 2)
    return {"peak_N": float(f[i_peak]), "peak_time": float(t[i_peak]),
            "peak_smoothed_N": float(np.mean(f[lo:i_peak + 3])),
            "noise_N": noise, "drop_time": float(t[min(i_drop + 1, len(t) - 1)]),
            "after_drop_N": float(np.median(f[i_drop + 1:i_drop + 1 + k])) if i_drop + 1 < len(f) else None}


def swing_peaks(overrides: dict | None = None, step: float = 0.005) -> list[dict]:
    """Peak |F_orthogonal| of each standard swing, simulated on the plant."""
    base = plant_defaults()
    base.update(elbow_locked=False, F_hold_max=1e6)   # measure the demand, never let go
    base.update(overrides or {})
    out = []
    with PlantSimulator(step=step) as sim:
        for name, init, inputs, dur in STANDARD_SWINGS:
            p = {**base, **init, "omega1_0": 0.0, "omega2_0": 0.0}
            res = sim.run(p, dur, ["F_orthogonal"], inputs=inputs)
            out.append({"name": name, "peak_N": float(np.max(np.abs(res["F_orthogonal"]))),
                        "source": "plant simulation"})
    return out


def margin_table(capacity: float, loads: list[dict]) -> list[dict]:
    return [{**ld, "margin_N": capacity - ld["peak_N"], "safety_factor": capacity / ld["peak_N"],
             "holds": capacity > ld["peak_N"]} for ld in loads]


def estimate(log: logs.Log, *, drop_window: float = 0.1, overrides: dict | None = None,
             simulate_swings: bool = True, out_dir: str | Path | None = None, progress=None) -> dict:
    """Capacity and margins from a pull log; with ``out_dir``, write every output there."""
    est = run_estimate(log, drop_window=drop_window, overrides=overrides,
                       simulate_swings=simulate_swings, progress=progress)
    if out_dir is not None:
        from bench.sysid.run import write_outputs
        write_outputs(Path(out_dir), est)
    return est.doc


def run_estimate(log: logs.Log, *, drop_window: float = 0.1, overrides: dict | None = None,
                 simulate_swings: bool = True, progress=None) -> Estimate:
    say = progress or (lambda _m: None)
    let_go = find_let_go(log.t, log["force"], drop_window, log.source)
    cap = let_go["peak_N"]
    loads = []
    if simulate_swings:
        say(f"{NAME}: simulating {len(STANDARD_SWINGS)} standard swings for their reaction forces")
        loads += swing_peaks(overrides)
    loads += [{"name": n, "peak_N": v, "source": "thesis Table 8.2"} for n, v in TABLE_8_2]
    doc = {"experiment": NAME, "log": log.source, **let_go, "capacity_N": cap,
           "margins": margin_table(cap, loads),
           "parameters": {"F_hold_max": cap},
           "uncertainty": {"F_hold_max": let_go["noise_N"]} if math.isfinite(let_go["noise_N"]) else {}}
    return Estimate(doc, lambda out: _outputs(out, doc, log))


def format_table(doc: dict) -> str:
    rows = [f"Gripper capacity (peak orthogonal force before let-go): {doc['capacity_N']:.1f} N "
            f"at t = {doc['peak_time']:.2f} s", "",
            f"{'load case':<66} {'peak [N]':>9} {'margin [N]':>11} {'factor':>7}  holds",
            "-" * 102]
    for m in doc["margins"]:
        rows.append(f"{m['name']:<66} {m['peak_N']:>9.1f} {m['margin_N']:>11.1f} "
                    f"{m['safety_factor']:>7.2f}  {'yes' if m['holds'] else 'NO'}")
    return "\n".join(rows)


def _outputs(out: Path, doc: dict, log: logs.Log) -> None:
    """pull_test.png and report.md."""
    from bench.sysid import plots
    from bench.sysid.report import quality_lines
    plots.lines(out / "pull_test.png", [("force", log.t, log["force"])], "Gripper pull test",
                "force [N]", hlines=[(f"capacity {doc['capacity_N']:.0f} N", doc["capacity_N"], "red")]
                + [(m["name"].split(" (")[0], m["peak_N"]) for m in doc["margins"]])
    md = ["# Gripper load: capacity and margins", "", f"Log: `{doc['log']}`", "",
          *quality_lines(doc),
          "| load case | peak [N] | margin [N] | safety factor | holds |", "|---|---|---|---|---|"]
    for m in doc["margins"]:
        md.append(f"| {m['name']} | {m['peak_N']:.1f} | {m['margin_N']:.1f} | "
                  f"{m['safety_factor']:.2f} | {'yes' if m['holds'] else '**no**'} |")
    md += ["", f"Capacity {doc['capacity_N']:.1f} N (scale noise ≈ {doc['noise_N']:.2g} N), "
           f"let go at t = {doc['drop_time']:.2f} s.", "", "![pull test](pull_test.png)", ""]
    files.write_text(out / "report.md", "\n".join(md))


def simulate(out_dir: str | Path, *, seed: int = 1, capacity: float = 180.0, rate: float = 100.0,
             pull_rate: float = 40.0, mass: float = 3.0, noise: float = 0.8) -> dict:
    """A synthetic pull test (the plant has no external-force input, so the test is modelled
    here): the 3 kg mass's weight, then a hand pull rising at ``pull_rate`` N/s with a slow
    tremor, scale noise ``noise`` N, until the force reaches ``capacity``, where the gripper lets
    go and the scale reads ~0 with a decaying ring. Writes pull.csv (t, force) and truth.json."""
    w0 = mass * 9.81
    if not (math.isfinite(capacity) and capacity > w0):
        raise SysidError(f"capacity {capacity:g} N: must exceed the hanging mass's weight "
                         f"({w0:.1f} N) for the pull to reach it")
    rng = np.random.default_rng(seed)
    t_let = 0.5 + (capacity - w0) / pull_rate
    t = np.arange(0.0, t_let + 1.0, 1.0 / rate)
    phase = rng.uniform(0, 2 * math.pi)
    pull = np.clip(t - 0.5, 0, None) * pull_rate * (1 + 0.03 * np.sin(2 * math.pi * 0.7 * t + phase))
    f = w0 + pull
    i_let = int(np.argmax(f >= capacity)) if np.any(f >= capacity) else len(t) - 1
    f_true = f.copy()
    f_true[i_let] = capacity
    after = t[i_let + 1:] - t[i_let]
    f_true[i_let + 1:] = 5.0 * np.exp(-after / 0.1) * np.cos(2 * math.pi * 4 * after)
    meas = f_true + rng.normal(0.0, noise, size=len(t))
    meas[i_let] = capacity + rng.normal(0.0, noise)
    out_dir = Path(out_dir)
    path = logs.write_csv(out_dir / "pull.csv", t[: i_let + int(0.5 * rate)],
                          {"force": meas[: i_let + int(0.5 * rate)]},
                          comment=f"bench sysid {NAME} simulate, seed {seed}")
    doc = {"experiment": NAME, "seed": seed, "truth": {"F_hold_max": capacity},
           "noise_N": noise, "let_go_time": float(t[i_let]), "log": str(path)}
    truth_path = write_json(out_dir / "truth.json", doc)
    return {**doc, "log": path, "truth_file": truth_path}


class GripperLoad(Experiment):
    name = NAME
    help = "pull test: gripper capacity and margins against swing loads (§8.1.2)"
    truth_names = ("F_hold_max",)
    simulated_files = ("pull.csv", "truth.json")
    multistart = False

    def add_arguments(self, p, estimate, simulate) -> None:
        from bench.values import number_arg
        estimate.add_argument("--drop-window", type=number_arg("--drop-window", low=0, high=10,
                                                               low_open=True),
                              default=0.1, metavar="S",
                              help="the let-go is a fall to half the force within this time")
        estimate.add_argument("--no-swings", action="store_true",
                              help="skip simulating the standard swings (Table 8.2 only)")
        simulate.add_argument("--capacity", type=number_arg("--capacity", low=-1e6, high=1e5),
                              default=180.0, metavar="N", help="true holding capacity (thesis: 180 N)")
        simulate.add_argument("--noise", type=number_arg("--noise", low=0, high=1000), default=0.8,
                              metavar="N", help="scale noise, σ")

    def simulate(self, opts, out_dir, *, seed, truth, overrides) -> dict:
        return simulate(out_dir, seed=seed, capacity=truth.get("F_hold_max", opts.capacity),
                        noise=opts.noise)

    def read(self, opts) -> dict:
        return {"log": read(opts.log)}

    def estimate(self, opts, logs, *, overrides, seed, progress) -> Estimate:
        return run_estimate(logs["log"], drop_window=opts.drop_window, overrides=overrides,
                            simulate_swings=not opts.no_swings, progress=progress)

    def summary(self, doc) -> str:
        return format_table(doc)


EXPERIMENT = GripperLoad()
