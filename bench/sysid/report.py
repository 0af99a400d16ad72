"""The files an estimate leaves in its output folder: estimates.json, plots, report.md, params.toml."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from bench import files
from bench.sysid import plots


def _fmt(v: float, s: float | None = None, digits: int = 4) -> str:
    if s is None or not math.isfinite(s):
        return f"{v:.{digits}g}"
    return f"{v:.{digits}g} ± {s:.2g}"


def _corr_table(fit_json: dict) -> list[str]:
    names = fit_json["correlation"]["names"]
    m = fit_json["correlation"]["matrix"]
    out = ["| | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for n, row in zip(names, m):
        out.append(f"| {n} | " + " | ".join(f"{c:+.2f}" for c in row) + " |")
    return out


def whiteness_note(fit_json: dict) -> str:
    """How far to trust the ± values: they assume white residuals."""
    rho = fit_json["residual_lag1_autocorrelation"]
    wide = ", ".join(f"{k} ± {v:.2g}" for k, v in fit_json["stderr_ar1"].items()
                     if not k.endswith(("_0", "_offset")))
    return (f"Standard errors assume white residuals; the residuals' lag-1 autocorrelation is "
            f"{rho:.2f} ({'white enough' if abs(rho) < 0.3 else 'coloured: model error or a filtered sensor'}). "
            f"Widened for AR(1) residuals: {wide}.")


def quality_lines(doc: dict) -> list[str]:
    """The fit's own quality verdict, for the top of a report."""
    q = doc.get("quality")
    if not q:
        return []
    if q["passed"]:
        return ["Quality check: passed.", ""]
    head = ("**Quality check FAILED** (accepted with --accept-poor-fit):" if q.get("accepted_anyway")
            else "**Quality check FAILED**: no params.toml was written.")
    return [head, "", *(f"- {p}" for p in q["problems"]), ""]


def write_report(out: Path, doc: dict, title: str, body: list[str]) -> None:
    """report.md; estimates.json and params.toml are written by bench.sysid.run.write_outputs."""
    ignored = doc.get("columns_ignored")
    text = [f"# {title}", "", f"Log: `{doc.get('log', '')}`", "", *quality_lines(doc)] + (
        [f"Columns not used: {', '.join(ignored)}.", ""] if ignored else []) + body + [
        "", "Files: `estimates.json` (all numbers), `params.toml` (load into the plant: "
        "`--params params.toml`, see docs/sysid.md), PNG plots.", ""]
    files.write_text(out / "report.md", "\n".join(text))


def pendulum_release_outputs(out: Path, doc: dict, t: np.ndarray, theta: np.ndarray,
                             fitted: dict[str, np.ndarray]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    labels = {"coulomb_viscous": "Coulomb + viscous", "viscous_only": "viscous only"}
    plots.measured_vs_fitted(out / "release_fit.png", t, [("theta1", "θ1", theta)],
                             {labels[k]: [v] for k, v in fitted.items()},
                             "Single-pendulum release: measured vs fitted", {"theta1": 180 / math.pi},
                             {"theta1": "deg"})
    cv, vo = doc["coulomb_viscous"], doc["viscous_only"]
    body = [
        f"Release at t = {doc['release_time']:.2f} s; {doc['samples']} samples fitted "
        f"({doc['duration_fitted']:.1f} s), simulator: {doc['simulator']}.", "",
        "| model | Fc [N m] | fv [N m s/rad] | RMS [deg] | fit [%] | validation RMS [deg] |",
        "|---|---|---|---|---|---|",
        f"| Coulomb + viscous | {_fmt(cv['Fc'], cv['Fc_stderr'])} | {_fmt(cv['fv'], cv['fv_stderr'])} | "
        f"{cv['rms_deg']:.3f} | {cv['fit_percent']:.2f} | {cv['validation'].get('rms_deg', float('nan')):.3f} |",
        f"| viscous only | – | {_fmt(vo['fv'], vo['fv_stderr'])} | {vo['rms_deg']:.3f} | "
        f"{vo['fit_percent']:.2f} | {vo['validation'].get('rms_deg', float('nan')):.3f} |",
        "| *thesis Table 6.1: Coulomb + viscous* | *0.105* | *0.05* | *3.5* | | |",
        "| *thesis Table 6.1: viscous only* | – | *0.1* | *13.6* | | |",
        "", f"RMS ratio viscous-only / Coulomb+viscous: {doc['rms_ratio_viscous_over_coulomb']:.2f} "
        "(thesis Table 6.1: 13.6° / 3.5° = 3.9).", "",
        f"Validation: {cv['validation'].get('kind')} (friction fixed from the fit, initial state "
        "refitted or carried over).", "",
        "Settling (last time outside ±0.5° of the hanging position): " + ", ".join(
            f"{k.replace('_', ' ')} " + (f"{v:.1f} s" if v is not None else "still swinging at the end")
            for k, v in doc["settling_time_s"].items()) + ".", "",
        whiteness_note(cv["fit"]), "",
        "Correlations (Coulomb + viscous):", "", *_corr_table(cv["fit"]),
        "", "![fit](release_fit.png)",
    ]
    write_report(out, doc, "Pendulum release: pivot friction", body)


def generic_fit_outputs(out: Path, doc: dict, title: str, png: str, t: np.ndarray,
                        channels: list[tuple[str, str, np.ndarray]], fitted: list[np.ndarray],
                        scale: dict, units: dict, table: list[str], extra: list[str] = ()) -> None:
    out.mkdir(parents=True, exist_ok=True)
    plots.measured_vs_fitted(out / png, t, channels, {"fitted": fitted}, title, scale, units)
    body = [*table, "", whiteness_note(doc["fit"]["fit"]), "", "Correlations:", "",
            *_corr_table(doc["fit"]["fit"]), "", *extra, "",
            f"![fit]({png})"]
    write_report(out, doc, title, body)
