"""The one interface every sysid experiment implements, and what an estimate hands back.

`bench sysid <name>` knows experiments only through this interface (bench/sysid/registry.py lists
them), so adding one is a module with an `Experiment` subclass, not another branch in the CLI:

    add_arguments(p, estimate, simulate)   its own flags (argparse parser and groups)
    input_files(opts)                      the files the estimate reads (never written over)
    simulate(opts, out_dir, seed, truth, overrides) -> info {"log", "truth_file", "truth", ...}
    read(opts) -> {"log": Log, ...}        the logs, validated (SysidError names the problem)
    estimate(opts, logs, overrides, seed, progress) -> Estimate
    summary(doc) -> str                    the text the CLI prints
    quality(doc) -> [problem, ...]         its own check of the fit (empty: passed)

`opts` is any object with the experiment's option attributes (the CLI passes its argparse
namespace). Writing the output folder is common to all (bench/sysid/run.py): the experiment's
`Estimate.write` adds its plots and report.md, then estimates.json and params.toml follow.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

Progress = Callable[[str], None]

# A trajectory fit must explain at least this much of each angle channel's variation
# (NRMSE fit %, 100 = perfect) to pass its quality check. The thesis's own Coulomb + viscous fit
# (3.5° RMS on a 30° release) explains about 70 %; a model that explains nothing scores <= 0.
MIN_FIT_PERCENT = 50.0


@dataclass
class Estimate:
    """An experiment's result: the JSON document, and how to draw its plots and report."""

    doc: dict
    write: Callable[[Path], None] | None = None     # plots + report.md into a folder


class Experiment:
    name: str = ""
    help: str = ""
    truth_names: tuple[str, ...] = ()     # what `simulate --truth NAME=VALUE` may set
    simulated_files: tuple[str, ...] = ("truth.json",)   # what simulate writes into --out
    multistart: bool = True               # takes --starts
    # Rough cost of an estimate, seconds of fitting per second of log and per start, measured
    # on the bench machine (2 cores): the CLI warns up front when a request will be slow.
    seconds_per_log_second: float = 0.0

    def add_arguments(self, p, estimate, simulate) -> None:
        """Add the experiment's own flags to its sub-parser ``p`` / its option groups."""

    def input_files(self, opts) -> list[Path]:
        return [Path(f) for f in (getattr(opts, "log", None),) if f is not None]

    def simulate(self, opts, out_dir: Path, *, seed: int, truth: dict, overrides: dict) -> dict:
        raise NotImplementedError

    def read(self, opts) -> dict:
        raise NotImplementedError

    def estimate(self, opts, logs: dict, *, overrides: dict, seed: int,
                 progress: Progress) -> Estimate:
        raise NotImplementedError

    def summary(self, doc: dict) -> str:
        return ""

    def quality(self, doc: dict) -> list[str]:
        return []

    def predicted_seconds(self, opts, logs: dict) -> float:
        log = logs.get("log")
        if log is None or not self.seconds_per_log_second:
            return 0.0
        starts = getattr(opts, "starts", 1) or 1
        return self.seconds_per_log_second * log.duration * starts


def fit_quality(metrics: dict, what: str, angle_channels=("theta1", "theta2"),
                min_fit: float = MIN_FIT_PERCENT) -> list[str]:
    """The common check of a trajectory fit: each angle channel explains >= min_fit percent."""
    problems = []
    for ch, m in metrics.items():
        if ch not in angle_channels:
            continue
        f = m.get("fit_percent")
        if f is None or not math.isfinite(f) or f < min_fit:
            err = (f"{m['rms_deg']:.3g}°" if "rms_deg" in m else f"{m.get('rms', math.nan):.3g}")
            problems.append(f"{what}: the model explains {f:.1f} % of {ch} (RMS {err}), below "
                            f"the {min_fit:g} % a fit must reach")
    return problems


def stderr_quality(uncertainty: dict, what: str) -> list[str]:
    bad = [k for k, v in uncertainty.items() if v is None or not math.isfinite(v)]
    if bad:
        return [f"{what}: {', '.join(bad)} not identifiable from this log (infinite standard "
                "error)"]
    return []


def pm(v: float, s: float | None) -> str:
    if s is None or not math.isfinite(s):
        return f"{v:.4g} ± inf"
    return f"{v:.4g} ± {s:.2g}"
