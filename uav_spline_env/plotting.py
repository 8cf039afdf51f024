"""Figures of a scenario and paths: a top view and a side view (matplotlib, imported lazily).

Shared by the environments' ``render()`` and the comparison harness's figures. The side view
plots altitude against the distance along the start-goal direction; obstacles appear as their
extent along that direction.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from uav_spline_env.world import Box, Cylinder, Scenario

__all__ = ["figure_to_rgb", "plot_scenario", "series_style"]


def series_style(i: int) -> dict[str, str]:
    """Colour and line style of the ``i``-th curve of a figure: matplotlib's ten colours, then
    the same colours dashed, dotted and dash-dotted, so up to 40 curves stay distinct."""
    return {"color": f"C{i % 10}", "ls": ("-", "--", ":", "-.")[(i // 10) % 4]}


def _along(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    s = np.asarray(scenario.start, dtype=float)
    d = np.asarray(scenario.goal, dtype=float)[:2] - s[:2]
    n = np.linalg.norm(d)
    return s, (d / n if n > 0 else np.array([1.0, 0.0]))


def plot_scenario(
    scenario: Scenario,
    paths: Mapping[str, np.ndarray] | None = None,
    raw: np.ndarray | None = None,
    *,
    figsize: tuple[float, float] = (10.0, 4.2),
    dpi: int = 100,
    title: str | None = None,
):
    """Top and side view of a scenario with its raw track and any number of paths.

    Parameters
    ----------
    scenario : Scenario
    paths : mapping of str to ndarray, shape (N, 3)
        Sampled curves by label, m.
    raw : ndarray, shape (W, 3), optional
        The raw waypoints (drawn dashed with markers).
    figsize, dpi : figure size in inches and resolution.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
        Built on the Agg canvas (no display needed).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle, Rectangle

    fig = Figure(figsize=figsize, dpi=dpi)
    FigureCanvasAgg(fig)
    top, side = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1, 1.4]})
    s0, e = _along(scenario)
    b = scenario.bounds_array
    for o in scenario.obstacles:
        if isinstance(o, Cylinder):
            top.add_patch(Circle(o.center, o.radius, color="0.55", alpha=0.8, lw=0))
            c = (np.asarray(o.center) - s0[:2]) @ e
            lo, hi = c - o.radius, c + o.radius
            z0, z1 = o.z
        elif isinstance(o, Box):
            top.add_patch(
                Rectangle(
                    o.min[:2],
                    o.max[0] - o.min[0],
                    o.max[1] - o.min[1],
                    color="0.4",
                    alpha=0.8,
                    lw=0,
                )
            )
            corners = np.array(
                [
                    [o.min[0], o.min[1]],
                    [o.min[0], o.max[1]],
                    [o.max[0], o.min[1]],
                    [o.max[0], o.max[1]],
                ]
            )
            proj = (corners - s0[:2]) @ e
            lo, hi = proj.min(), proj.max()
            z0, z1 = o.min[2], o.max[2]
        else:  # pragma: no cover - the world has two shapes
            continue
        side.add_patch(Rectangle((lo, z0), hi - lo, z1 - z0, color="0.55", alpha=0.35, lw=0))
    if raw is not None:
        raw = np.asarray(raw)
        top.plot(raw[:, 0], raw[:, 1], "k--", lw=0.8, marker=".", ms=3, label="raw")
        side.plot((raw[:, :2] - s0[:2]) @ e, raw[:, 2], "k--", lw=0.8, marker=".", ms=3)
    for i, (label, pts) in enumerate((paths or {}).items()):
        pts = np.asarray(pts)
        top.plot(pts[:, 0], pts[:, 1], lw=1.4, label=label, **series_style(i))
        side.plot((pts[:, :2] - s0[:2]) @ e, pts[:, 2], lw=1.4, **series_style(i))
    top.plot(*scenario.start[:2], "go", ms=6)
    top.plot(*scenario.goal[:2], "r*", ms=9)
    top.set_xlim(b[0])
    top.set_ylim(b[1])
    top.set_aspect("equal")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.set_title("top view", fontsize=9)
    span = (np.asarray(scenario.goal)[:2] - s0[:2]) @ e
    side.set_xlim(-50, span + 50)
    side.set_ylim(b[2])
    side.set_xlabel("distance along start-goal (m)")
    side.set_ylabel("z (m)")
    side.set_title("side view", fontsize=9)
    if paths or raw is not None:
        top.legend(fontsize=7, loc="lower right")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def figure_to_rgb(fig) -> np.ndarray:
    """Rasterise an Agg figure to a ``uint8`` array of shape ``(H, W, 3)``."""
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
