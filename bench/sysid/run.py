"""Running one sysid experiment end to end, the same way for all of them (bench sysid ... uses it).

Output paths are checked before any work (and never name an input); the estimate's own quality
check decides the outcome: a fit that fails it still leaves its report and plots for diagnosis
but no params.toml, and raises PoorFit (exit 1) unless the caller accepts poor fits.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

from bench import files
from bench.sysid.errors import PoorFit, SysidError
from bench.sysid.experiment import Experiment, Progress
from bench.values import parse_assignments, parse_number

OUT_FILES = ("estimates.json", "report.md", "params.toml")
SLOW_SECONDS = 60.0         # say so up front when an estimate is predicted to take longer
MAX_STARTS = 50             # --starts beyond this is refused: each start is a full fit


@dataclass
class Outcome:
    """What a run produced: the lines to print, the document, and a failure to raise after
    printing (a fit that failed its quality check)."""

    lines: list[str] = field(default_factory=list)
    doc: dict | None = None
    failure: Exception | None = None


def overrides(params_file: Path | None, assignments: list[str]) -> dict:
    """Plant parameters from a parameter file and NAME=VALUE flags (the flags win)."""
    from bench import plant_params
    out = {}
    try:
        if params_file is not None:
            out.update(plant_params.load(params_file))
        out.update(parse_assignments(assignments, "--param", convert=parse_number))
        unknown = sorted(set(out) - plant_params.known_parameters())
    except plant_params.ParameterFileError as exc:
        raise SysidError(str(exc)) from None
    if unknown:
        raise SysidError(f"--param: unknown plant parameter(s) {', '.join(unknown)} "
                         "(see `bench plant info`)")
    return out


def _inputs(exp: Experiment, opts) -> list[Path]:
    extra = [getattr(opts, "params", None)]
    return [*exp.input_files(opts), *(Path(p) for p in extra if p is not None)]


def check_outputs(exp: Experiment, opts, action: str) -> None:
    """Every output path usable and none of them an input: before any work."""
    inputs = _inputs(exp, opts)
    if action == "simulate":
        files.check_output_dir(opts.out, flag="--out", inputs=inputs)
        for name in exp.simulated_files:
            files.check_output_file(Path(opts.out) / name, flag="--out", inputs=inputs)
            if name.endswith(".csv"):    # and its metadata sidecar (bench.sysid.logs.write_csv)
                files.check_output_file(files.csv_metadata_path(Path(opts.out) / name),
                                        flag="--out", inputs=inputs)
        return
    if opts.json_out is not None:
        files.check_output_file(opts.json_out, flag="--json-out", inputs=inputs)
    if opts.out is not None:
        files.check_output_dir(opts.out, flag="--out", inputs=inputs)
        for name in OUT_FILES:
            files.check_output_file(Path(opts.out) / name, flag="--out", inputs=inputs)


def simulate(exp: Experiment, opts, *, seed: int) -> Outcome:
    truth = parse_assignments(getattr(opts, "truth", []), "--truth", convert=parse_number)
    unknown = sorted(set(truth) - set(exp.truth_names))
    if unknown:
        raise SysidError(f"--truth {', '.join(unknown)}: not estimated by {exp.name} (estimated: "
                         f"{', '.join(exp.truth_names)}; other plant parameters go in --param)")
    check_outputs(exp, opts, "simulate")
    ov = overrides(getattr(opts, "params", None), getattr(opts, "param", []))
    info = exp.simulate(opts, Path(opts.out), seed=seed, truth=truth, overrides=ov)
    extra = f", {info['current_log']}" if info.get("current_log") else ""
    return Outcome([f"wrote {info['log']}{extra} and {info['truth_file']}",
                    "truth: " + ", ".join(f"{k} = {v:.6g}" for k, v in info["truth"].items())],
                   info)


def check_archives(exp: Experiment, opts, progress: Progress) -> None:
    """A run archive (.mcap) among the logs that holds only part of its run is refused
    (bench.record PartialDataError, exit 1) unless opts.allow_partial."""
    from bench.record import open_archive
    for path in exp.input_files(opts):
        if path.suffix.lower() == ".mcap" and path.is_file():
            note = open_archive(path).require_whole(getattr(opts, "allow_partial", False))
            if note:
                progress(f"warning: {note}; fitting what there is")


def estimate(exp: Experiment, opts, *, seed: int, progress: Progress,
             accept_poor_fit: bool = False) -> Outcome:
    check_outputs(exp, opts, "estimate")
    check_archives(exp, opts, progress)
    ov = overrides(getattr(opts, "params", None), getattr(opts, "param", []))
    logs = exp.read(opts)
    secs = exp.predicted_seconds(opts, logs)
    if secs > SLOW_SECONDS:
        log = logs["log"]
        progress(f"{exp.name}: {len(log)} samples ({log.duration:.0f} s of log) with "
                 f"{getattr(opts, 'starts', 1)} start(s): this will take about "
                 f"{_duration(secs)} (a shorter log or fewer --starts is faster)")
    t0 = time.perf_counter()
    est = exp.estimate(opts, logs, overrides=ov, seed=seed, progress=progress)
    doc = est.doc
    doc["seconds"] = round(time.perf_counter() - t0, 2)
    ignored = sorted({c for lg in logs.values() if lg is not None
                      for c in getattr(lg, "columns_ignored", [])})
    if ignored:
        doc["columns_ignored"] = ignored
    problems = exp.quality(doc)
    doc["quality"] = {"passed": not problems, "problems": problems,
                      "accepted_anyway": bool(problems and accept_poor_fit)}
    out = Outcome(doc=doc)
    summary = exp.summary(doc)
    if summary:
        out.lines.append(summary)
    if ignored:
        out.lines.append(f"columns not used: {', '.join(ignored)}")
    check = truth_check(Path(opts.log), doc)
    if check:
        doc["truth_check"] = check
        out.lines.append("against the simulation's truth.json: " + ", ".join(
            f"{k} {c['estimate']:.4g} vs {c['truth']:.4g}"
            + (f" ({c['z']:+.1f}σ)" if c.get("z") is not None else "") for k, c in check.items()))
    usable = not problems or accept_poor_fit
    if opts.json_out is not None:
        files.write_json(opts.json_out, doc)
        out.lines.append(f"wrote {opts.json_out}")
    if opts.out is not None:
        write_outputs(Path(opts.out), est, with_parameters=usable)
        out.lines.append(f"wrote {opts.out}/ (estimates.json, report.md, "
                         f"{'params.toml, ' if usable and doc.get('parameters') else ''}plots)")
    if problems:
        if accept_poor_fit:
            out.lines.append("quality check FAILED (accepted by --accept-poor-fit): "
                             + "; ".join(problems))
        else:
            out.failure = PoorFit(
                "the fit fails its quality check: " + "; ".join(problems)
                + (f" (report and plots in {opts.out}, no params.toml)" if opts.out else "")
                + "; check the log's units and columns, or pass --accept-poor-fit to use it")
    return out


def write_outputs(out: Path, est, *, with_parameters: bool = True) -> None:
    """The experiment's plots and report.md, then estimates.json and (when the fit is usable)
    params.toml, the plant parameter file."""
    from bench import plant_params
    files.make_dir(out)
    doc = est.doc
    if est.write is not None:
        est.write(out)
    files.write_json(out / "estimates.json", doc)
    params = doc.get("parameters") or {}
    target = out / "params.toml"
    if with_parameters and params:
        unc = {k: v for k, v in (doc.get("uncertainty") or {}).items()
               if v is not None and math.isfinite(v)}
        plant_params.save(target, params, uncertainty=unc,
                          meta={"source": f"bench sysid {doc.get('experiment', '')}",
                                "log": str(doc.get("log", ""))})
    elif target.exists():
        target.unlink()          # a stale file from an earlier run must not pass for this one


def truth_check(log: Path, doc: dict) -> dict:
    """When the log is a bench simulation with its truth.json beside it: estimate vs truth."""
    from bench.textfiles import InputFileError, read_json
    path = log.parent / "truth.json"
    if not path.is_file():
        return {}
    try:
        truth_doc = read_json(path, "truth file")
        if Path(truth_doc["log"]).name != log.name:
            return {}
        truth = dict(truth_doc["truth"])
    except (InputFileError, KeyError, TypeError, ValueError):
        return {}
    out = {}
    for k, v in (doc.get("parameters") or {}).items():
        if k in truth and isinstance(truth[k], (int, float)):
            se = (doc.get("uncertainty") or {}).get(k)
            ok = se is not None and math.isfinite(se) and se > 0
            out[k] = {"truth": truth[k], "estimate": v, "stderr": se,
                      "z": (v - truth[k]) / se if ok else None}
    return out


def _duration(secs: float) -> str:
    return f"{secs / 60:.0f} min" if secs >= 120 else f"{secs:.0f} s"
