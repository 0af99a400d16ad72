"""PNG plots of measured against fitted, with residuals underneath (matplotlib, no display)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def measured_vs_fitted(path: str | Path, t: np.ndarray, channels: list[tuple[str, str, np.ndarray]],
                       fits: dict[str, list[np.ndarray]], title: str, scale: dict[str, float] | None = None,
                       units: dict[str, str] | None = None) -> Path:
    """One row per channel (measured and each fit), then one row of residuals per channel.

    channels: (name, label, measured[, own times]); fits: fit label -> one array per channel.
    """
    scale = scale or {}
    units = units or {}
    n = len(channels)
    fig, axes = plt.subplots(2 * n, 1, figsize=(10, 3.2 * n + 2.4 * n), sharex=True,
                             gridspec_kw={"height_ratios": [3] * n + [2] * n})
    axes = np.atleast_1d(axes)
    for i, (name, label, meas, *own_t) in enumerate(channels):
        tt = own_t[0] if own_t else t          # a channel may have its own time stamps
        k = scale.get(name, 1.0)
        ax = axes[i]
        ax.plot(tt, meas * k, color="black", lw=1.0, label="measured")
        for flabel, sims in fits.items():
            ax.plot(tt, sims[i] * k, lw=1.0, label=flabel)
        ax.set_ylabel(f"{label} [{units.get(name, '')}]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
        rax = axes[n + i]
        for flabel, sims in fits.items():
            rax.plot(tt, (sims[i] - meas) * k, lw=0.8, label=flabel)
        rax.axhline(0, color="black", lw=0.5)
        rax.set_ylabel(f"residual {label} [{units.get(name, '')}]")
        rax.grid(alpha=0.3)
    axes[0].set_title(title)
    axes[-1].set_xlabel("t [s]")
    return _save(fig, path)


def lines(path: str | Path, t_series: list[tuple[str, np.ndarray, np.ndarray]], title: str,
          ylabel: str, hlines: list[tuple[str, float]] = (), vspan: tuple[float, float] | None = None) -> Path:
    fig, ax = plt.subplots(figsize=(10, 4))
    for label, t, y in t_series:
        ax.plot(t, y, lw=1.0, label=label)
    for k, (label, y, *color) in enumerate(hlines):
        ax.axhline(y, ls="--", lw=0.8, color=color[0] if color else "gray")
        # alternate the label sides so that close lines stay readable
        x = ax.get_xlim()[k % 2]
        ax.annotate(label, (x, y), fontsize=8, va="bottom", ha="left" if k % 2 == 0 else "right")
    if vspan:
        ax.axvspan(*vspan, color="yellow", alpha=0.15)
    ax.set_title(title)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def _save(fig, path: str | Path) -> Path:
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
