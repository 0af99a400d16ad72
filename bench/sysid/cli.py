"""`bench sysid <experiment> [simulate|estimate] ...`: the system-identification experiments.

Each experiment either simulates itself on the bench (plant + sensor models, seeded, truth
written beside the log) or estimates from a log (default action). See docs/sysid.md.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from bench.errors import UserError

EXPERIMENTS = {
    "pendulum-release": "single link released from an angle: pivot friction, Coulomb+viscous "
                        "vs viscous-only (thesis §6.1)",
    "double-pendulum-release": "whole robot released, motor off: Fc1, fv1, Fc2, fv2 (thesis §6.2)",
    "motor-step": "0 → 5 V step on the hanging robot: k_m, R_m, eta_gear, current limits (§6.3)",
    "current-limits": "controller's peak/continuous current limits from a current log (§6.3)",
    "gripper-load": "pull test: gripper capacity and margins against swing loads (§8.1.2)",
}


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows a default only where there is one worth showing."""

    def _get_help_string(self, action):
        if action.default in (None, [], False) or "default:" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


def register(subparsers) -> None:
    sysid = subparsers.add_parser(
        "sysid", help="system identification: estimate plant parameters from logs",
        description="System-identification experiments (ROBOT.md §10). Each one can simulate "
                    "itself on the bench (`simulate`) or estimate from a log (`estimate`, the "
                    "default). Logs are CSV: t in seconds, then the columns named in docs/sysid.md.")
    sub = sysid.add_subparsers(dest="experiment", metavar="EXPERIMENT")
    sub.required = True
    for name, help_text in EXPERIMENTS.items():
        p = sub.add_parser(name, help=help_text, description=help_text + ". ACTION is `estimate` "
                           "(default: fit --log) or `simulate` (write a log and its truth to --out).",
                           formatter_class=_HelpFormatter)
        p.add_argument("action", nargs="?", choices=("estimate", "simulate"), default="estimate",
                       help="what to do")
        g = p.add_argument_group("estimate")
        g.add_argument("--log", type=Path, metavar="FILE", help="log to estimate from (CSV)")
        g.add_argument("--json", type=Path, metavar="OUT", help="write the estimates as JSON here")
        g.add_argument("--params", type=Path, metavar="FILE",
                       help="plant parameter file (TOML/JSON) applied before fitting")
        if name not in ("current-limits", "gripper-load"):
            g.add_argument("--starts", type=int, default=3, metavar="N", help="multi-start count")
        c = p.add_argument_group("both")
        c.add_argument("--out", type=Path, metavar="DIR",
                       help="output folder: estimate writes estimates.json, report.md, PNGs and "
                            "params.toml; simulate writes the log and truth.json (required there)")
        c.add_argument("--seed", type=int, default=None, metavar="N",
                       help="random seed (simulate: sensor noise, default 1; estimate: "
                            "multi-start points, default 0)")
        c.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                       help="override a plant parameter (SI; repeatable)")
        c.add_argument("--quiet", action="store_true", help="no progress messages")
        s = p.add_argument_group("simulate")
        s.add_argument("--truth", action="append", default=[], metavar="NAME=VALUE",
                       help="true value of an estimated parameter (repeatable)")
        _experiment_options(name, p, g, s)
        p.set_defaults(func=run)


def _experiment_options(name, p, g, s) -> None:
    if name == "pendulum-release":
        g.add_argument("--validate", type=Path, metavar="FILE",
                       help="a second release log to validate on (default: the second half)")
        s.add_argument("--theta1", type=float, default=30.0, metavar="DEG", help="release angle")
        s.add_argument("--duration", type=float, default=20.0, metavar="S", help="swing time logged")
        s.add_argument("--hold", type=float, default=0.5, metavar="S", help="held still before release")
    elif name == "double-pendulum-release":
        g.add_argument("--validate", type=Path, metavar="FILE",
                       help="a second release log to validate on (default: the second half)")
        s.add_argument("--theta1", type=float, default=25.0, metavar="DEG", help="initial θ1")
        s.add_argument("--theta2", type=float, default=40.0, metavar="DEG", help="initial θ2")
        s.add_argument("--duration", type=float, default=10.0, metavar="S", help="swing time logged")
        s.add_argument("--hold", type=float, default=0.5, metavar="S", help="held still before release")
    elif name == "motor-step":
        p.add_argument("--volts", type=float, default=5.0, metavar="V",
                       help="step voltage (duty = V / V_supply)")
        g.add_argument("--current-log", type=Path, metavar="FILE",
                       help="the current in its own CSV (t, motor_current; e.g. ESCON Studio's "
                            "15.7 ms log on the same clock) instead of a column of --log")
        g.add_argument("--window", type=float, default=1.25, metavar="S",
                       help="transient fitted after the step (thesis: 0–1.25 s)")
        s.add_argument("--duration", type=float, default=3.0, metavar="S", help="logged after the step")
        s.add_argument("--pre", type=float, default=0.5, metavar="S", help="logged before the step")
        s.add_argument("--current-period", type=float, default=None, metavar="S",
                       help="write the current to its own current.csv every S seconds (ESCON "
                            "Studio: 0.0157) instead of a step.csv column")
    elif name == "current-limits":
        g.add_argument("--i-peak", type=float, default=None, metavar="A",
                       help="nominal peak limit used when the log never reaches it (default: the "
                            "plant's I_peak)")
        s.add_argument("--volts", type=float, default=12.0, metavar="V",
                       help="stall-test voltage (elbow locked)")
        s.add_argument("--duration", type=float, default=3.0, metavar="S", help="logged after the step")
    elif name == "gripper-load":
        g.add_argument("--drop-window", type=float, default=0.1, metavar="S",
                       help="the let-go is a fall to half the force within this time")
        g.add_argument("--no-swings", action="store_true",
                       help="skip simulating the standard swings (Table 8.2 only)")
        s.add_argument("--capacity", type=float, default=180.0, metavar="N",
                       help="true holding capacity (thesis: 180 N)")
        s.add_argument("--noise", type=float, default=0.8, metavar="N", help="scale noise, σ")


def run(args) -> int:
    from bench.plant import FmuNotFoundError
    from bench.plant_params import ParameterFileError
    from bench.sysid.errors import SysidError, SysidFailure
    try:
        return _run(args)
    except (SysidError, ParameterFileError, FmuNotFoundError) as exc:
        raise UserError(str(exc)) from None
    except SysidFailure as exc:
        print(f"bench: sysid failed: {exc}", file=sys.stderr)
        return 1


def _say(args):
    if args.quiet:
        return lambda _m: None
    return lambda m: print(m, file=sys.stderr, flush=True)


def _overrides(args) -> dict:
    from bench import plant_params as params_file
    from bench.sysid.common import parse_assignments
    out = {}
    if getattr(args, "params", None):
        out.update(params_file.load(args.params))
    out.update(parse_assignments(args.param, "--param"))
    unknown = sorted(set(out) - params_file.known_parameters())
    if unknown:
        raise UserError(f"unknown plant parameter(s) {', '.join(unknown)} (see `bench plant info`)")
    return out


# Numeric options by what they must be (each present only on some experiments).
_POSITIVE = ("duration", "current_period", "window", "drop_window", "i_peak")
_NON_NEGATIVE = ("hold", "pre", "noise")
_FINITE = ("theta1", "theta2", "volts", "capacity")


def _check_numbers(args) -> None:
    for name in _POSITIVE + _NON_NEGATIVE + _FINITE:
        v = getattr(args, name, None)
        if v is None:
            continue
        flag = "--" + name.replace("_", "-")
        if not math.isfinite(v):
            raise UserError(f"{flag} {v}: must be a finite number")
        if name in _POSITIVE and not v > 0:
            raise UserError(f"{flag} {v:g}: must be > 0")
        if name in _NON_NEGATIVE and v < 0:
            raise UserError(f"{flag} {v:g}: must be >= 0")
    if getattr(args, "starts", 1) < 1:
        raise UserError(f"--starts {args.starts}: must be at least 1")


def _run(args) -> int:
    from bench.sysid.common import parse_assignments
    _check_numbers(args)
    if args.action == "simulate":
        if args.out is None:
            raise UserError("simulate needs --out DIR")
        if args.log is not None:
            raise UserError("simulate writes a log; --log is for estimate")
        truth = parse_assignments(args.truth, "--truth")
        info = _simulate(args, truth, _overrides(args))
        extra = f", {info['current_log']}" if info.get("current_log") else ""
        print(f"wrote {info['log']}{extra} and {info['truth_file']}")
        print("truth: " + ", ".join(f"{k} = {v:.6g}" for k, v in info["truth"].items()))
        return 0
    if args.log is None:
        raise UserError(f"estimate needs --log FILE (or use `bench sysid {args.experiment} simulate`)")
    if args.truth:
        raise UserError("--truth is for simulate")
    t0 = time.perf_counter()
    doc = _estimate(args, _overrides(args))
    doc["seconds"] = round(time.perf_counter() - t0, 2)
    check = _truth_check(args.log, doc)
    if check:
        doc["truth_check"] = check
        print("against the simulation's truth.json: " + ", ".join(
            f"{k} {c['estimate']:.4g} vs {c['truth']:.4g}"
            + (f" ({c['z']:+.1f}σ)" if c.get("z") is not None else "") for k, c in check.items()))
    from bench.sysid.common import write_json
    if args.json:
        write_json(args.json, doc)
        print(f"wrote {args.json}")
    if args.out:
        write_json(args.out / "estimates.json", doc)       # again, with the CLI's additions
        print(f"wrote {args.out}/ (estimates.json, report.md, params.toml, plots)")
    return 0


# What `simulate --truth NAME=VALUE` may set: the parameters each experiment estimates.
TRUTH_NAMES = {
    "pendulum-release": ("Fc1", "fv1"),
    "double-pendulum-release": ("Fc1", "fv1", "Fc2", "fv2"),
    "motor-step": ("k_m", "R_m", "eta_gear", "I_peak", "I_cont", "t_peak"),
    "current-limits": ("I_peak", "I_cont", "t_peak"),
    "gripper-load": ("F_hold_max",),
}


def _simulate(args, truth: dict, overrides: dict) -> dict:
    seed = 1 if args.seed is None else args.seed
    exp = args.experiment
    unknown = sorted(set(truth) - set(TRUTH_NAMES[exp]))
    if unknown:
        raise UserError(f"--truth {', '.join(unknown)}: not estimated by {exp} (estimated: "
                        f"{', '.join(TRUTH_NAMES[exp])}; other plant parameters go in --param)")
    if exp == "pendulum-release":
        from bench.sysid import pendulum_release as m
        info = m.simulate(args.out, seed=seed, theta0_deg=args.theta1, duration=args.duration,
                          hold=args.hold, truth=truth, link=overrides)
    elif exp == "double-pendulum-release":
        from bench.sysid import double_pendulum as m
        info = m.simulate(args.out, seed=seed, theta1_deg=args.theta1, theta2_deg=args.theta2,
                          duration=args.duration, hold=args.hold, truth=truth, overrides=overrides)
    elif exp == "motor-step":
        from bench.sysid import motor_step as m
        info = m.simulate(args.out, seed=seed, volts=args.volts, duration=args.duration,
                          pre=args.pre, truth=truth, overrides=overrides,
                          current_period=args.current_period)
    elif exp == "current-limits":
        from bench.sysid import current_limits as m
        info = m.simulate(args.out, seed=seed, volts=args.volts, duration=args.duration,
                          truth={**overrides, **truth})
    else:
        from bench.sysid import gripper_load as m
        info = m.simulate(args.out, seed=seed, capacity=truth.get("F_hold_max", args.capacity),
                          noise=args.noise)
    return info


def _estimate(args, overrides: dict) -> dict:
    say = _say(args)
    seed = 0 if args.seed is None else args.seed
    exp = args.experiment
    if exp == "pendulum-release":
        from bench.sysid import pendulum_release as m
        log = m.read(args.log)
        val = m.read(args.validate) if args.validate else None
        doc = m.estimate(log, link=overrides, n_starts=args.starts, seed=seed, validate=val,
                         out_dir=args.out, progress=say)
        _print_pendulum(doc)
    elif exp == "double-pendulum-release":
        from bench.sysid import double_pendulum as m
        log = m.read(args.log)
        val = m.read(args.validate) if args.validate else None
        doc = m.estimate(log, overrides=overrides, n_starts=args.starts, seed=seed,
                         validate=val, out_dir=args.out, progress=say)
        _print_estimates(doc["estimates"], doc["rms_deg"])
        v = doc["validation"]
        if "rms_deg" in v:
            print(f"validation ({v['kind']}): RMS " + ", ".join(f"{c} {r:.3f}°"
                                                             for c, r in v["rms_deg"].items()))
    elif exp == "motor-step":
        from bench.sysid import motor_step as m
        log = m.read(args.log, args.current_log)
        doc = m.estimate(log, volts=args.volts, window=args.window, overrides=overrides,
                         n_starts=args.starts, seed=seed, out_dir=args.out, progress=say)
        _print_estimates({**doc["estimates"], "k_m*eta": doc["k_m_eta"]}, doc["fit"]["rms_deg"])
        _print_limits(doc["current_limits"])
    elif exp == "current-limits":
        from bench.sysid import current_limits as m
        from bench.sysid.simulators import plant_defaults
        log = m.read(args.log)
        i_peak = args.i_peak if args.i_peak is not None else overrides.get(
            "I_peak", plant_defaults()["I_peak"])
        doc = m.estimate(log.t, log["motor_current"], I_peak_nominal=i_peak, source=log.source)
        doc["experiment"] = m.NAME
        doc["parameters"] = m.parameters_from(doc)
        _print_limits(doc)
        if args.out:
            m.outputs(args.out, doc, log.t, log["motor_current"])
    else:
        from bench.sysid import gripper_load as m
        log = m.read(args.log)
        doc = m.estimate(log, drop_window=args.drop_window, overrides=overrides,
                         simulate_swings=not args.no_swings, out_dir=args.out, progress=say)
        print(m.format_table(doc))
    return doc


def _truth_check(log: Path, doc: dict) -> dict:
    """When the log is a bench simulation with its truth.json beside it: estimate vs truth."""
    import json
    path = log.parent / "truth.json"
    try:
        truth_doc = json.loads(path.read_text())
        if Path(truth_doc["log"]).name != log.name:
            return {}
        truth = truth_doc["truth"]
    except (OSError, ValueError, KeyError, TypeError):
        return {}
    out = {}
    for k, v in (doc.get("parameters") or {}).items():
        if k in truth:
            se = (doc.get("uncertainty") or {}).get(k)
            out[k] = {"truth": truth[k], "estimate": v, "stderr": se,
                      "z": (v - truth[k]) / se if se else None}
    return out


def _print_pendulum(doc: dict) -> None:
    cv, vo = doc["coulomb_viscous"], doc["viscous_only"]
    print(f"{'model':<20} {'Fc [N m]':>20} {'fv [N m s/rad]':>20} {'RMS [deg]':>10} {'fit [%]':>8} "
          f"{'valid. RMS':>10}")
    print(f"{'Coulomb + viscous':<20} {_pm(cv['Fc'], cv['Fc_stderr']):>20} "
          f"{_pm(cv['fv'], cv['fv_stderr']):>20} {cv['rms_deg']:>10.3f} {cv['fit_percent']:>8.2f} "
          f"{cv['validation'].get('rms_deg', math.nan):>10.3f}")
    print(f"{'viscous only':<20} {'-':>20} {_pm(vo['fv'], vo['fv_stderr']):>20} "
          f"{vo['rms_deg']:>10.3f} {vo['fit_percent']:>8.2f} "
          f"{vo['validation'].get('rms_deg', math.nan):>10.3f}")
    print(f"RMS ratio viscous-only / Coulomb+viscous: {doc['rms_ratio_viscous_over_coulomb']:.2f} "
          "(thesis: 13.6 / 3.5 = 3.9)")
    st = doc["settling_time_s"]
    print("settles within ±0.5°: " + ", ".join(
        f"{k.replace('_', ' ')} {'at %.1f s' % v if v is not None else 'not in the log'}"
        for k, v in st.items()))


def _pm(v: float, s: float) -> str:
    return f"{v:.4g} ± {s:.2g}"


def _print_estimates(est: dict, rms_deg: float) -> None:
    for k, e in est.items():
        print(f"{k:<10} {_pm(e['value'], e['stderr'])}")
    print(f"RMS angle error {rms_deg:.3f}°")


def _print_limits(doc: dict) -> None:
    if not doc.get("limited"):
        print(f"current limits: none reached ({doc.get('reason')}); max {doc['max_current']:.2f} A")
        return
    pk = doc["I_peak"]
    peak = (f"{pk['value']:.2f} A for {doc['peak_duration']['value']:.2f} s" if pk.get("observed")
            else f"not reached (log max {pk['lower_bound']:.2f} A; nominal {pk['value']:.1f} A)")
    print(f"current limits: continuous {_pm(doc['I_cont']['value'], doc['I_cont']['stderr'])} A, "
          f"peak {peak}, t_peak (I²t) {doc['t_peak']['value']:.3f} s, drop at "
          f"{doc['drop_time']:.2f} s")
