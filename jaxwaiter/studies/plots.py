"""Figures of sweeps: t_e against one parameter, and t_e over a cup's position on the tray."""

from __future__ import annotations

import os

import numpy as np

from ..solver.status import Status
from .sweep import SweepResult

PAPER_T_E = 1.23
"""The paper's optimal point-to-point time on its robot (s)."""


def crossing(x: np.ndarray, y: np.ndarray, level: float) -> float | None:
    """First x at which the piecewise-linear y(x) crosses ``level`` (None if it does not)."""
    order = np.argsort(x)
    x, y = np.asarray(x)[order], np.asarray(y)[order]
    good = np.isfinite(y)
    x, y = x[good], y[good]
    for i in range(len(x) - 1):
        a, b = y[i] - level, y[i + 1] - level
        if a == 0:
            return float(x[i])
        if a * b < 0:
            return float(x[i] + (x[i + 1] - x[i]) * a / (a - b))
    return None


def plot_te_vs(result: SweepResult, name: str, path: str, level: float | None = PAPER_T_E, title: str = "") -> str:
    """t_e against parameter ``name`` (failed cases marked), with the crossing of ``level``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.asarray(result.params[name], dtype=float)
    y = result.t_e
    ok = result.ok
    fig, ax = plt.subplots(figsize=(6, 4))
    order = np.argsort(x)
    ax.plot(x[order], y[order], "-", color="0.6", lw=1)
    ax.plot(x[ok], y[ok], "o", ms=4, label="solved")
    if np.any(~ok):
        bad = ~ok
        ax.plot(x[bad], np.where(np.isfinite(y[bad]), y[bad], np.nanmax(y) if np.any(np.isfinite(y)) else 0), "x", color="r",
                label="not converged: " + ", ".join(sorted({Status(int(s)).name.lower() for s in result.status[bad]})))
    if level is not None:
        xc = crossing(x, y, level)
        ax.axhline(level, color="k", ls=":", lw=1)
        if xc is not None:
            ax.axvline(xc, color="k", ls=":", lw=1)
            ax.annotate(f"t_e = {level:g} s at {name} = {xc:.3f}", (xc, level), textcoords="offset points", xytext=(6, 8))
    ax.set_xlabel(name)
    ax.set_ylabel("optimal t_e [s]")
    ax.set_title(title or f"optimal time against {name}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_position_heatmap(result: SweepResult, cup: str, path: str, tray_extent=None, others=None) -> str:
    """Heat map of t_e over ``x.<cup>`` x ``y.<cup>`` (a product sweep of both)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.asarray(result.params[f"x.{cup}"], dtype=float)
    y = np.asarray(result.params[f"y.{cup}"], dtype=float)
    xs, ys = np.unique(x), np.unique(y)
    grid = np.full((len(ys), len(xs)), np.nan)
    for xi, yi, t, good in zip(x, y, result.t_e, result.ok):
        grid[np.searchsorted(ys, yi), np.searchsorted(xs, xi)] = t if good else np.nan
    fig, ax = plt.subplots(figsize=(6, 4.5))
    dx = (xs[1] - xs[0]) / 2 if len(xs) > 1 else 0.005
    dy = (ys[1] - ys[0]) / 2 if len(ys) > 1 else 0.005
    im = ax.imshow(grid, origin="lower", extent=(xs[0] - dx, xs[-1] + dx, ys[0] - dy, ys[-1] + dy), aspect="equal", cmap="viridis")
    fig.colorbar(im, ax=ax, label="optimal t_e [s]")
    if tray_extent is not None:
        x0, x1, y0, y1 = np.asarray(tray_extent, dtype=float)
        ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], "w-", lw=1)
    if others is not None:
        for nm, p in others.items():
            ax.plot(p[0], p[1], "wo", mfc="none")
            ax.annotate(nm, (p[0], p[1]), color="w", textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax.set_xlabel(f"x of {cup} in the tray frame E [m]")
    ax.set_ylabel(f"y of {cup} in the tray frame E [m]")
    ax.set_title(f"optimal time over the position of {cup}")
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


__all__ = ["PAPER_T_E", "crossing", "plot_position_heatmap", "plot_te_vs"]
