"""The test environment: the floor plan, each robot's track, the sources and the estimates.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import GmflocError
from gmfloc.figures import new_figure, save_figure
from gmfloc.radio.plots.checks import check_box, check_mapping, check_track, check_walls, check_xy
from gmfloc.radio.plots.style import ROBOT_STYLES, SOURCE_STYLE, filter_color, filter_marker

__all__ = [
    "draw_environment",
    "draw_walls",
    "plot_environment",
]


def draw_walls(ax, walls: NDArray, color: str = "k", lw: float = 1.5, label: str | None = None):
    from matplotlib.collections import LineCollection

    if walls.shape[0]:
        ax.add_collection(LineCollection(walls, colors=color, linewidths=lw, label=label,
                                         zorder=2))


def draw_environment(
    walls: ArrayLike | None,
    tracks: Mapping[Any, ArrayLike],
    sources: Mapping[Any, ArrayLike],
    estimates: Mapping[Any, Mapping[str, ArrayLike]],
    *,
    area: Sequence[float] | None = None,
    start_box: Sequence[float] | None = None,
    title: str = "Radio source localisation: test environment",
    error_lines: bool = True,
):
    from matplotlib.patches import Rectangle

    W = check_walls(walls)
    tr = {rid: check_track(f"tracks[{rid!r}]", t)
          for rid, t in check_mapping("tracks", tracks).items()}
    src = {rid: check_xy(f"sources[{rid!r}]", s)
           for rid, s in check_mapping("sources", sources).items()}
    est: dict[Any, dict[str, NDArray]] = {}
    for rid, per_filter in check_mapping("estimates", estimates, allow_empty=True).items():
        if rid not in src:
            raise GmflocError(f"estimates: robot {rid!r} has no entry in sources "
                              f"(sources has {sorted(map(repr, src))})")
        est[rid] = {str(f): check_xy(f"estimates[{rid!r}][{f!r}]", e)
                    for f, e in check_mapping(f"estimates[{rid!r}]", per_filter).items()}
    area_b = None if area is None else check_box("area", area)
    start_b = None if start_box is None else check_box("start_box", start_box)

    fig = new_figure(8.5, 7.0)
    ax = fig.add_subplot()
    if area_b is not None:
        ax.set_facecolor("0.92")
        ax.add_patch(Rectangle(area_b[:2], area_b[2] - area_b[0], area_b[3] - area_b[1],
                               facecolor="white", edgecolor="0.4", linestyle="--",
                               linewidth=1.2, label="allowed area", zorder=0))
    if start_b is not None:
        ax.add_patch(Rectangle(start_b[:2], start_b[2] - start_b[0], start_b[3] - start_b[1],
                               facecolor="gold", alpha=0.45, edgecolor="goldenrod",
                               linewidth=1.0, label="start box", zorder=1))
    draw_walls(ax, W, label="walls")
    for j, (rid, t) in enumerate(tr.items()):
        color, ls = ROBOT_STYLES[j % len(ROBOT_STYLES)]
        if t.shape[0]:
            ax.plot(t[:, 0], t[:, 1], color=color, linestyle=ls, linewidth=1.0,
                    label=f"robot {rid} track", zorder=3)
            ax.plot(*t[0], "o", color=color, markersize=5, zorder=4)
            ax.plot(*t[-1], ">", color=color, markersize=6, zorder=4)
    seen: set[str] = set()
    for rid, per_filter in est.items():
        s = src[rid]
        for name, e in per_filter.items():
            c = filter_color(name)
            if error_lines:
                ax.plot([e[0], s[0]], [e[1], s[1]], color=c, linewidth=0.8, alpha=0.6, zorder=4)
            ax.plot(*e, filter_marker(name), color=c, markeredgecolor="k", markeredgewidth=0.5,
                    markersize=7, linestyle="none", zorder=6,
                    label=None if name in seen else f"{name} estimate")
            seen.add(name)
    for j, (rid, s) in enumerate(src.items()):
        ax.plot(*s, linestyle="none", markersize=15, zorder=7,
                label="true source" if j == 0 else None, **SOURCE_STYLE)
        ax.annotate(f"source {rid}", s, xytext=(6, 6), textcoords="offset points",
                    fontsize="small", color="darkred", zorder=8)
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.grid(True, alpha=0.25)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    return fig


def plot_environment(
    walls: ArrayLike | None,
    tracks: Mapping[Any, ArrayLike],
    sources: Mapping[Any, ArrayLike],
    estimates: Mapping[Any, Mapping[str, ArrayLike]],
    path: str | os.PathLike,
    *,
    area: Sequence[float] | None = None,
    start_box: Sequence[float] | None = None,
    title: str = "Radio source localisation: test environment",
    error_lines: bool = True,
) -> Path:
    """The test environment: walls, tracks, true sources, final estimates.

    ``walls`` ``(W, 2, 2)`` wall segments ``[[x0, y0], [x1, y1]]`` in m (``None``:
    none); ``tracks`` ``{robot_id: (K, 2)}`` each robot's path in m (solid/dashed
    grey, a circle at the start, a triangle at the end); ``sources``
    ``{robot_id: (2,)}`` the true source of each robot (red stars); ``estimates``
    ``{robot_id: {filter_name: (2,)}}`` the final estimates (one marker and
    :func:`filter_color` per filter, a thin line to the robot's true source when
    ``error_lines``; may be empty). ``area`` and ``start_box`` are
    ``(xmin, ymin, xmax, ymax)`` rectangles in m: the allowed exploration area
    (white with a grey dashed border on a grey background) and the robots' start
    box (yellow). Equal aspect. Returns ``path``.
    """
    fig = draw_environment(walls, tracks, sources, estimates, area=area, start_box=start_box,
                            title=title, error_lines=error_lines)
    return save_figure(fig, path)
