"""Figures of the comparison: paths over the scenario, curvature along the path, convergence.

All figures use matplotlib's Agg canvas (no display) and are written as PNG.
"""

from __future__ import annotations

import io
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from uav_spline_env.bspline import Spline
from uav_spline_env.cost import menger_curvature
from uav_spline_env.io import write_bytes_atomic
from uav_spline_env.metrics import curvature
from uav_spline_env.plotting import plot_scenario, series_style
from uav_spline_env.solution import Solution
from uav_spline_env.world import Scenario

__all__ = ["convergence_figure", "curvature_figure", "curvature_profile", "paths_figure"]

#: Parameter samples per curve in the figures.
FIGURE_SAMPLES = 2000


def _sample(spline: Spline, n: int = FIGURE_SAMPLES) -> np.ndarray:
    """Points along a spline, ``(N, 3)``; a polyline's own vertices."""
    if spline.degree == 1:
        return np.asarray(spline.control_points)
    return spline(np.linspace(0.0, 1.0, n))


def curvature_profile(spline: Spline, n: int = FIGURE_SAMPLES) -> tuple[np.ndarray, np.ndarray]:
    """Curvature along arc length, for plotting.

    Parameters
    ----------
    spline : Spline
    n : int
        Parameter samples (a polyline uses its vertices and their Menger curvature).

    Returns
    -------
    s : ndarray, shape (N,)
        Arc length, m.
    kappa : ndarray, shape (N,)
        Curvature, 1/m.
    """
    if spline.degree == 1:
        pts = np.asarray(spline.control_points)
        kappa = menger_curvature(pts)
    else:
        u = np.linspace(0.0, 1.0, n)
        pts = spline(u)
        kappa = curvature(spline(u, 1), spline(u, 2))
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))]
    return s, kappa


def _save(fig, path: str | os.PathLike) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format=Path(path).suffix.lstrip(".") or "png")
    write_bytes_atomic(path, buf.getvalue())


def paths_figure(
    scenario: Scenario,
    waypoints: np.ndarray,
    solutions: Mapping[str, Solution],
    path: str | os.PathLike,
) -> None:
    """Top and side view of the scenario, the raw polyline and every method's path."""
    paths = {m: _sample(sol.spline) for m, sol in solutions.items()}
    fig = plot_scenario(scenario, paths=paths, raw=waypoints, title=scenario.name)
    _save(fig, path)


def curvature_figure(
    scenario_name: str,
    solutions: Mapping[str, Solution],
    kappa_max_per_m: float,
    path: str | os.PathLike,
) -> None:
    """Curvature along arc length of every method's path against the limit ``kappa_max``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 3.6), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    floor = 1e-5
    for i, (method, sol) in enumerate(solutions.items()):
        s, kappa = curvature_profile(sol.spline)
        style = series_style(i)
        if sol.spline.degree == 1:
            style.update(marker=".", ls="none", ms=4)
        ax.plot(s, np.maximum(kappa, floor), label=method, lw=1.2, **style)
    ax.axhline(kappa_max_per_m, color="k", ls="--", lw=1.0, label="κ_max")
    ax.set_yscale("log")
    ax.set_xlabel("arc length (m)")
    ax.set_ylabel("curvature (1/m)")
    ax.set_title(f"{scenario_name}: curvature along the path", fontsize=10)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    _save(fig, path)


def convergence_figure(
    histories: Mapping[str, Mapping[str, tuple[Solution, ...]]],
    path: str | os.PathLike,
) -> None:
    """Best J against J evaluations, one panel per scenario, one line per search method.

    Parameters
    ----------
    histories : mapping
        ``{scenario: {method: (solution, ...)}}``; each solution's ``history`` is spread
        evenly over its ``evaluations``.
    path : path-like
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    names = list(histories)
    cols = min(4, max(1, len(names)))
    rows = max(1, -(-len(names) // cols))
    fig = Figure(figsize=(3.2 * cols, 2.6 * rows), dpi=100)
    FigureCanvasAgg(fig)
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    for ax, name in zip(axes, names, strict=False):
        for j, (method, sols) in enumerate(histories[name].items()):
            for i, sol in enumerate(sols):
                h = np.asarray(sol.history, dtype=float)
                if len(h) < 2:
                    continue
                x = np.linspace(sol.evaluations / len(h), sol.evaluations, len(h))
                ax.plot(x, h, lw=1.1, label=method if i == 0 else None, **series_style(j))
        ax.set_yscale("log")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("J evaluations", fontsize=8)
        ax.set_ylabel("best J", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=7)
    for ax in axes[len(names):]:
        ax.set_visible(False)
    fig.tight_layout()
    _save(fig, path)
