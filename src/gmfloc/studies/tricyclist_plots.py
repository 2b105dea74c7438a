"""Figures of the blind-tricyclist study: ``draw_*`` data in, ``Figure`` out (into given
axes when passed: a panel of a paper figure), ``plot_*`` the same written as a PNG.

Drawn on the one figure factory (:mod:`gmfloc.figures`) and written atomically; each
filter in its colour of every gmfloc figure (:func:`gmfloc.radio.plots.style.filter_color`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from gmfloc.figures import new_axes, save_figure
from gmfloc.radio.plots.style import filter_color

__all__ = ["draw_nees", "draw_rmse", "plot_nees", "plot_rmse"]


def _values(seq: Sequence[float | None]) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in seq], dtype=float)


def plot_rmse(
    rmse_by_filter: Mapping[str, Sequence[float | None]],
    path: str | os.PathLike,
    dt: float = 0.5,
    title: str = "Blind tricyclist: position RMSE",
    bound: Sequence[float | None] | None = None,
) -> Path:
    """Position RMSE (m) against time ``t = dt · k`` (s), one line per filter, log scale
    (:func:`draw_rmse`), written to ``path``.

    ``rmse_by_filter[name][k]`` is the RMSE at step ``k`` (``None``/NaN: gap); ``bound``:
    the posterior Cramér–Rao bound per step, drawn dashed black.
    """
    return save_figure(draw_rmse(rmse_by_filter, dt, title, bound=bound), path)


def draw_rmse(
    rmse_by_filter: Mapping[str, Sequence[float | None]],
    dt: float = 0.5,
    title: str = "Blind tricyclist: position RMSE",
    ax=None,
    bound: Sequence[float | None] | None = None,
):
    """The figure of :func:`plot_rmse`; into ``ax`` when given (returns ``ax.figure``)."""
    if ax is None:
        fig, (ax,) = new_axes()
    else:
        fig = ax.figure
    curves = dict(rmse_by_filter)
    for name, values in curves.items():
        y = _values(values)
        y = np.where(y > 0, y, np.nan)  # log axis
        ax.plot(dt * np.arange(y.size), y, label=name, linewidth=1.4, color=filter_color(name))
    if bound is not None:
        y = _values(bound)
        ax.plot(dt * np.arange(y.size), np.where(y > 0, y, np.nan), "--", color="black",
                linewidth=1.2, label="PCRB")
    ax.set_yscale("log")
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("position RMSE (m)")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best")
    return fig


def plot_nees(
    nees_stats: Mapping[str, Mapping[str, Sequence[float | None]]],
    path: str | os.PathLike,
    bound: float,
    dof: int = 7,
    dt: float = 0.5,
    title: str = "Blind tricyclist: NEES consistency",
) -> Path:
    """Two panels against time ``t = dt · k`` (s), one line per filter.

    ``nees_stats[name]`` has ``"median"`` (the median NEES over runs per step;
    ``None``/NaN/inf: not drawn) and ``"exceed_frac"`` (the fraction of runs
    whose NEES exceeds ``bound`` per step), optionally ``"nan_frac"`` (the
    fraction of (run, step) pairs with a singular covariance, noted in the
    legend). Top: the median NEES on a log axis with the ``bound`` and the
    expected value ``dof``; bottom: the exceedance fraction (a consistent
    filter stays near ``1e-4``). Lines of the bottom panel are dashed in turn
    so that filters stuck at 1 stay visible. :func:`draw_nees` gives the figure.
    """
    return save_figure(draw_nees(nees_stats, bound, dof, dt, title), path)


def draw_nees(
    nees_stats: Mapping[str, Mapping[str, Sequence[float | None]]],
    bound: float,
    dof: int = 7,
    dt: float = 0.5,
    title: str = "Blind tricyclist: NEES consistency",
    axes=None,
):
    """The figure of :func:`plot_nees`; into ``axes = (top, bottom)`` when given (returns
    their figure)."""
    if axes is None:
        fig, (top, bottom) = new_axes(nrows=2, height=7.0)
    else:
        top, bottom = axes
        fig = top.figure
    styles = ("-", "--", "-.", ":")
    for j, (name, stats) in enumerate(nees_stats.items()):
        med = _values(stats["median"])
        med = np.where(np.isfinite(med) & (med > 0), med, np.nan)
        frac = _values(stats["exceed_frac"])
        nan_frac = stats.get("nan_frac") or 0.0
        label = f"{name} (P̂ singular at {100 * nan_frac:.0f}% of steps)" if nan_frac else name
        (line,) = top.plot(dt * np.arange(med.size), med, label=label, linewidth=1.3,
                           color=filter_color(name))
        bottom.plot(dt * np.arange(frac.size), frac, label=name, linewidth=1.3,
                    color=line.get_color(), linestyle=styles[j % len(styles)])
    top.axhline(bound, color="k", linestyle="--", linewidth=1.0,
                label=f"χ² 99.99% bound ({bound:.1f})")
    top.axhline(dof, color="grey", linestyle=":", linewidth=1.0, label=f"E[χ²({dof})] = {dof}")
    top.set_yscale("log")
    top.set_ylabel("median NEES over runs")
    top.set_title(title)
    top.grid(True, which="both", alpha=0.3)
    top.legend(loc="best", fontsize="small")
    bottom.set_ylim(-0.02, 1.02)
    bottom.set_xlabel("time t (s)")
    bottom.set_ylabel("fraction of runs with NEES > bound")
    bottom.grid(True, alpha=0.3)
    return fig
