"""Figures of autonomous search: robot paths with beliefs, and time-to-find CDFs.

:func:`plot_search_paths` draws one panel per policy: the floor plan, each robot's path
(from its start, a circle, to its stop, a triangle), each true source (red star), the
reported estimate (a cross) and the belief of each robot at its stop as a density
(:func:`~gmfloc.radio.plots.density_grid`, square-root colour scale) — where the readings
led the robot and what it knew when it stopped. :func:`plot_time_to_find_cdf` draws the
empirical CDF of the time to find a source per policy (sources never found stay at the
top as the missing mass).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from gmfloc.errors import GmflocError
from gmfloc.figures import new_figure, save_figure
from gmfloc.radio.plots.beliefs import density_grid
from gmfloc.radio.plots.checks import (
    check_mapping,
    check_mixture,
    check_track,
    check_walls,
    check_xy,
)
from gmfloc.radio.plots.maps import draw_walls
from gmfloc.radio.plots.style import ROBOT_STYLES, SOURCE_STYLE

__all__ = ["draw_search_paths", "draw_time_to_find_cdf", "plot_search_paths",
           "plot_time_to_find_cdf"]


def draw_search_paths(walls: ArrayLike | None, panels: Mapping[str, Mapping[str, Any]],
                      title: str = "Autonomous search: robot paths and beliefs at the stop",
                      grid_n: int = 120):
    W = check_walls(walls)
    panels = check_mapping("panels", panels)
    fig = new_figure(4.6 * len(panels) + 0.4, 4.6)
    axes = fig.subplots(1, len(panels), squeeze=False, sharex=True, sharey=True)[0]
    lo, hi = W.reshape(-1, 2).min(axis=0), W.reshape(-1, 2).max(axis=0)
    if not W.shape[0]:
        lo, hi = np.zeros(2), np.ones(2)
    box = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
    for ax, (name, p) in zip(axes, panels.items(), strict=True):
        p = check_mapping(f"panels[{name!r}]", p)
        total = None
        for rid, b in check_mapping(f"panels[{name!r}]['beliefs']", p.get("beliefs", {}),
                                    allow_empty=True).items():
            _, _, D = density_grid(check_mixture(f"beliefs[{rid!r}]", b), box, grid_n)
            D = D / D.max() if D.max() > 0 else D
            total = D if total is None else np.maximum(total, D)
        if total is not None:
            from matplotlib.colors import PowerNorm

            ax.imshow(total, origin="lower", extent=(box[0], box[2], box[1], box[3]),
                      cmap="Purples", norm=PowerNorm(0.5, vmin=0.0, vmax=1.0), zorder=1)
        draw_walls(ax, W, color="0.35", lw=0.8)
        for j, (rid, tr) in enumerate(check_mapping(f"panels[{name!r}]['tracks']",
                                                    p["tracks"]).items()):
            t = check_track(f"tracks[{rid!r}]", tr)
            color, ls = ROBOT_STYLES[j % len(ROBOT_STYLES)]
            if t.shape[0]:
                ax.plot(t[:, 0], t[:, 1], color=color, linestyle=ls, linewidth=1.0, zorder=3,
                        label=f"robot {rid}")
                ax.plot(*t[0], "o", color=color, markersize=4, zorder=4)
                ax.plot(*t[-1], ">", color=color, markersize=6, zorder=4)
        for rid, s in check_mapping(f"panels[{name!r}]['sources']", p["sources"]).items():
            ax.plot(*check_xy(f"sources[{rid!r}]", s), linestyle="none", markersize=12,
                    zorder=6, **SOURCE_STYLE)
        for rid, e in check_mapping(f"panels[{name!r}]['estimates']", p.get("estimates", {}),
                                    allow_empty=True).items():
            ax.plot(*check_xy(f"estimates[{rid!r}]", e), "x", color="k", markersize=8,
                    markeredgewidth=1.5, zorder=7)
        ax.set_title(f"{name}\n{p.get('note', '')}".rstrip(), fontsize="small")
        ax.set_aspect("equal")
        ax.set_xlim(box[0], box[2])
        ax.set_ylim(box[1], box[3])
        ax.set_xlabel("x (m)")
        ax.tick_params(labelsize="small")
    axes[0].set_ylabel("y (m)")
    axes[0].legend(loc="lower left", fontsize="x-small")
    fig.suptitle(title + " (star: source, x: reported estimate, purple: belief)",
                 fontsize="medium")
    return fig


def plot_search_paths(walls: ArrayLike | None, panels: Mapping[str, Mapping[str, Any]],
                      path: str | os.PathLike, *,
                      title: str = "Autonomous search: robot paths and beliefs at the stop",
                      grid_n: int = 120) -> Path:
    """One panel per policy (module docstring). ``panels`` ``{policy: {"tracks": {robot:
    (K, 2)}, "sources": {robot: (2,)}, "estimates": {robot: (2,)}, "beliefs": {robot:
    Mixture}, "note": str}}`` (m); ``walls`` ``(W, 2, 2)`` m. Returns ``path``."""
    return save_figure(draw_search_paths(walls, panels, title, grid_n), path)


def draw_time_to_find_cdf(times: Mapping[str, Any], max_time_s: float,
                          title: str = "Time to find a source"):
    times = check_mapping("times", times)
    if not (np.isfinite(max_time_s) and max_time_s > 0):
        raise GmflocError(f"max_time_s: expected a positive time, got {max_time_s!r}")
    fig = new_figure(6.5, 4.2)
    ax = fig.add_subplot()
    for name, v in times.items():
        x = np.array([np.inf if t is None else float(t) for t in v], dtype=float)
        if x.size == 0:
            continue
        found = np.sort(x[np.isfinite(x)])
        y = np.arange(1, found.size + 1) / x.size
        ax.step(np.concatenate([[0.0], found, [max_time_s]]),
                np.concatenate([[0.0], y, [y[-1] if y.size else 0.0]]), where="post",
                label=f"{name} ({found.size}/{x.size} found)")
    ax.set_xlim(0, max_time_s)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("fraction of sources found")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right", fontsize="small")
    return fig


def plot_time_to_find_cdf(times: Mapping[str, Any], path: str | os.PathLike, *,
                          max_time_s: float = 600.0,
                          title: str = "Time to find a source") -> Path:
    """The empirical CDF of the time to find (s) per label: ``times`` ``{label: [t or
    None (never found), ...]}``, over ``[0, max_time_s]``. Returns ``path``."""
    return save_figure(draw_time_to_find_cdf(times, max_time_s, title), path)
