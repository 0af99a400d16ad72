"""Plots a person reads: pass/fail against each varied parameter, and the worst runs' θ1/θ2
against the reference trajectory (the dissertation's Figs 7.9-7.10)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from bench.campaign.samples import PASSED

PASS_FAIL_PNG = "pass_fail.png"
WORST_PNG = "worst_cases.png"


def _figure(**kw):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt, plt.subplots(**kw)


def _save(plt, fig, path: Path) -> Path:
    from bench.files import write_by_name
    try:   # the .png suffix tells matplotlib the format
        return write_by_name(path, lambda tmp: fig.savefig(tmp, dpi=110), suffix=".png")
    finally:
        plt.close(fig)


def _shown(key: str, values: np.ndarray) -> tuple[str, np.ndarray]:
    """Start angles in degrees (the thesis's unit for them), the rest in SI."""
    if key.startswith("start.theta"):
        return f"{key} (deg)", np.degrees(values)
    return key, values


def pass_fail(path: Path, rows: list[dict], box, title: str) -> Path:
    """A stacked histogram per varied key: passing samples green, failing red, nominal dashed."""
    dims = box.varied()
    ncols = min(4, max(1, len(dims)))
    nrows = max(1, math.ceil(len(dims) / ncols))
    plt, (fig, axes) = _figure(nrows=nrows, ncols=ncols, figsize=(3.6 * ncols, 2.8 * nrows),
                               squeeze=False)
    ok = np.array([bool(r[PASSED]) for r in rows])
    for ax, d in zip(axes.flat, dims):
        label, vals = _shown(d.key, np.array([r[d.key] for r in rows], dtype=float))
        _, lo_hi = _shown(d.key, np.array([d.low, d.high, d.nominal]))
        bins = np.linspace(lo_hi[0], lo_hi[1], 11)
        ax.hist([vals[ok], vals[~ok]], bins=bins, stacked=True, color=["tab:green", "tab:red"],
                label=[f"pass ({ok.sum()})", f"fail ({(~ok).sum()})"])
        ax.axvline(lo_hi[2], color="k", ls="--", lw=1)
        ax.set_xlabel(label)
        ax.set_ylabel("samples")
    for ax in list(axes.flat)[len(dims):]:
        ax.axis("off")
    if dims:
        axes.flat[0].legend(fontsize=8)
    fig.suptitle(f"{title}: pass/fail against each parameter (dashed: nominal)")
    fig.tight_layout()
    return _save(plt, fig, path)


def reference_trajectory(scn) -> dict[str, np.ndarray] | None:
    """The firmware's reference (bench/trajectory/tables/NAME) for a brachiating scenario."""
    if scn.firmware.get("mode") != "brachiate":
        return None
    from bench.trajectory.export_c import TABLES_DIR
    path = TABLES_DIR / str(scn.firmware.get("trajectory")) / "trajectory.csv"
    if not path.is_file():
        return None
    data = np.genfromtxt(path, delimiter=",", names=True)
    return {n: np.asarray(data[n], dtype=float) for n in data.dtype.names}


def _release_time(rec) -> float:
    """When the firmware opened the gripper (its state machine entered RELEASE): the reference
    trajectory's time 0. 0 when it never did."""
    names = {name: code for code, name in rec.choices("telemetry.fsm_state").items()}
    t, state = rec.channel("telemetry.fsm_state")
    at = np.flatnonzero(np.asarray(state) >= names.get("RELEASE", np.inf))
    return float(t[at[0]]) if len(at) else 0.0


def worst_cases(path: Path, runs: list[tuple[str, Path]], scn, title: str) -> Path:
    """θ1 and θ2 of each worst run (label, run folder) over time against the reference
    trajectory, every run's time counted from its own release (in position mode: bench time,
    against the θ2 set-point)."""
    from bench.record.reader import load_run
    plt, (fig, axes) = _figure(nrows=2, ncols=1, figsize=(9, 6.5), sharex=True)
    ref = reference_trajectory(scn)
    for label, folder in runs:
        rec = load_run(folder)
        t, cols = rec.group("plant")
        t0 = _release_time(rec) if ref is not None else 0.0
        for ax, name in zip(axes, ("theta1", "theta2")):
            ax.plot(t - t0, np.degrees(cols[name]), lw=1.2, label=label)
    if ref is not None:
        for ax, name in zip(axes, ("theta1", "theta2")):
            ax.plot(ref["t"], np.degrees(ref[name]), "k--", lw=1.5, label="reference trajectory")
    setpoint = (scn.firmware.get("config") or {}).get("pos_theta2_ref")
    if scn.firmware.get("mode") == "position" and setpoint is not None:
        axes[1].axhline(math.degrees(setpoint), color="k", ls="--", lw=1.5, label="set-point")
        axes[1].legend(fontsize=8)
    for ax, name in zip(axes, ("θ1 (deg)", "θ2 (deg)")):
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[1].set_xlabel("time since the release (s)" if ref is not None else "bench time (s)")
    fig.suptitle(f"{title}: worst cases")
    fig.tight_layout()
    return _save(plt, fig, path)
