"""Figures across runs: error over time, violins of per-run numbers, error vs iteration time.

* :func:`plot_error_vs_time` — the mean over runs of ``‖ŝ_k − s‖`` (m) against time
  (s) with the 25–75 % band of the runs.
* :func:`plot_violins` — the distribution over runs of one number per run (e.g. the
  run's average error in m, or its mean iteration time in ms), with medians.
* :func:`plot_error_time_scatter` — error (x) vs iteration time (y): one dot per run,
  the mean as a big marker, the 2σ covariance ellipse of the dots; one panel per
  scenario and one with all scenarios pooled.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import GmflocError, ShapeError
from gmfloc.figures import new_figure, save_figure
from gmfloc.radio.plots.checks import check_mapping, is_numeric
from gmfloc.radio.plots.style import ellipse_points, filter_color, filter_marker

#: :func:`draw_violins` draws a density only from at least this many values (a box below)
MIN_VIOLIN = 10

__all__ = [
    "MIN_VIOLIN",
    "draw_error_time_scatter",
    "draw_error_vs_time",
    "draw_violins",
    "plot_error_time_scatter",
    "plot_error_vs_time",
    "plot_violins",
]


def _runs_matrix(name: str, value: object) -> NDArray:
    """``(R, K)`` float array from a 2-D array or a list of 1-D arrays (padded with NaN)."""
    if isinstance(value, np.ndarray) and value.dtype != object:
        arr = np.asarray(value, dtype=float)
        if arr.ndim == 1:
            arr = arr[None]
        if arr.ndim != 2:
            raise ShapeError(f"{name}: expected shape (runs, steps), got {arr.shape}")
    else:
        if isinstance(value, str | bytes | Mapping) or not isinstance(value, Sequence):
            raise GmflocError(f"{name}: expected a (runs, steps) array or a list of 1-D arrays, "
                              f"got {type(value).__name__}")
        rows = []
        for r, row in enumerate(value):
            a = np.asarray(row, dtype=float) if is_numeric(row) else None
            if a is None or a.ndim != 1:
                shape = None if a is None else a.shape
                raise ShapeError(f"{name}[{r}]: expected a 1-D array, got {shape or row!r}")
            rows.append(a)
        K = max((a.size for a in rows), default=0)
        arr = np.full((len(rows), K), np.nan)
        for r, a in enumerate(rows):
            arr[r, : a.size] = a
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ShapeError(f"{name}: expected at least one run with one step, got {arr.shape}")
    return arr


def draw_error_vs_time(
    errors: Mapping[str, ArrayLike | Sequence[ArrayLike]],
    *,
    dt: float = 1.0,
    t0: float = 0.0,
    title: str = "Radio source localisation: position error over time",
    log: bool = False,
    unit: str = "run",
    ax=None,
    bound: ArrayLike | None = None,
):
    """The figure of :func:`plot_error_vs_time`, drawn into ``ax`` when given (a panel of
    a larger figure: returns ``ax.figure``) or into a new figure (returned). ``unit``
    names what one row of ``errors`` is in the legend's counts ("run", "track", …);
    ``bound`` (K,): the posterior Cramér–Rao bound on the RMSE per column, dashed black."""
    if not (np.isfinite(dt) and dt > 0):
        raise GmflocError(f"dt: expected a positive time step in s, got {dt!r}")
    data = {str(f): _runs_matrix(f"errors[{f!r}]", e)
            for f, e in check_mapping("errors", errors).items()}
    if ax is None:
        fig = new_figure(8.5, 4.8)
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN steps: a gap
        for name, E in data.items():
            t = t0 + dt * np.arange(E.shape[1])
            mean = np.nanmean(E, axis=0)
            lo, hi = np.nanpercentile(E, [25.0, 75.0], axis=0)
            c = filter_color(name)
            avg = np.nanmean(E)
            ax.fill_between(t, lo, hi, color=c, alpha=0.2, linewidth=0)
            ax.plot(t, mean, color=c, linewidth=1.5,
                    label=f"{name} (mean {avg:.1f} m, {_runs(E.shape[0], unit)})")
    if bound is not None:
        b = np.asarray([np.nan if v is None else v for v in bound], dtype=float)
        ax.plot(t0 + dt * np.arange(b.size), b, "--", color="black", linewidth=1.2,
                label="PCRB (bound on the RMSE)")
    if log:
        ax.set_yscale("log")
    else:
        ax.set_ylim(bottom=0.0)
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("position error ‖ŝ − s‖ (m)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small", title=f"mean over {unit}s, band: 25–75 %",
              title_fontsize="small")
    return fig


def plot_error_vs_time(
    errors: Mapping[str, ArrayLike | Sequence[ArrayLike]],
    path: str | os.PathLike,
    *,
    dt: float = 1.0,
    t0: float = 0.0,
    title: str = "Radio source localisation: position error over time",
    log: bool = False,
    unit: str = "run",
    bound: ArrayLike | None = None,
) -> Path:
    """Position error (m) against time (s) per filter.

    ``errors[filter]`` is a ``(R, K)`` array (runs × steps) of ``‖ŝ_k − s‖`` in
    m, or a list of ``R`` 1-D arrays of different lengths (padded with NaN; NaN is
    "no value" throughout). Column ``k`` is at time ``t0 + dt · k`` (s). Per
    filter: the mean over runs (line) and the 25–75 % band of the runs; the
    legend gives each filter's overall mean and number of runs. ``log``: log
    error axis; ``unit`` what a row is ("run", "track"); ``bound``: the posterior
    Cramér–Rao bound per column (dashed). Returns ``path``
    (:func:`draw_error_vs_time` gives the figure, or draws into a given ``ax``).
    """
    return save_figure(draw_error_vs_time(errors, dt=dt, t0=t0, title=title, log=log,
                                          unit=unit, bound=bound), path)


def draw_violins(
    values: Mapping[str, ArrayLike],
    *,
    ylabel: str,
    title: str,
    log: bool = False,
    ax=None,
):
    """The figure of :func:`plot_violins`, into ``ax`` when given (returns ``ax.figure``)."""
    from matplotlib.patches import Patch, Rectangle

    data: dict[str, NDArray] = {}
    for f, v in check_mapping("values", values).items():
        arr = np.asarray(v, dtype=float) if is_numeric(v) else None
        if arr is None or arr.ndim != 1:
            shape = None if arr is None else arr.shape
            raise ShapeError(f"values[{f!r}]: expected a 1-D array, got {shape or v!r}")
        arr = arr[np.isfinite(arr) & (arr > 0)] if log else arr[np.isfinite(arr)]
        if arr.size == 0:
            what = "positive finite" if log else "finite"
            raise GmflocError(f"values[{f!r}]: has no {what} value to plot")
        data[str(f)] = arr
    names = list(data)
    if ax is None:
        fig = new_figure(max(5.0, 1.3 * len(names) + 3.0), 4.8)
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    rng = np.random.default_rng(0)  # jitter of the dots only
    handles = []
    for i, name in enumerate(names, start=1):
        v, c = data[name], filter_color(name)
        y = np.log10(v) if log else v
        if y.size >= MIN_VIOLIN and np.unique(y).size >= 2:
            parts = ax.violinplot([y], positions=[i], widths=0.8, showmedians=True,
                                  showextrema=True)
            for body in parts["bodies"]:
                body.set_facecolor(c)
                body.set_edgecolor("k")
                body.set_alpha(0.55)
            for key in ("cmedians", "cmins", "cmaxes", "cbars"):
                if key in parts:
                    parts[key].set_color("k" if key == "cmedians" else c)
        else:  # too few values for a density: the 25–75 % box and the median
            q25, q50, q75 = np.percentile(y, [25.0, 50.0, 75.0])
            ax.add_patch(Rectangle((i - 0.25, q25), 0.5, q75 - q25, facecolor=c, alpha=0.55,
                                   edgecolor="k"))
            ax.plot([i - 0.3, i + 0.3], [q50, q50], color="k", linewidth=1.5)
        ax.plot(i + rng.uniform(-0.08, 0.08, v.size), y, ".", color=c, markersize=3,
                alpha=0.5, markeredgecolor="none")
        handles.append(Patch(facecolor=c, edgecolor="k", alpha=0.55,
                             label=f"{name}: median {np.median(v):.3g} (n = {v.size})"))
    if log:  # the violins are densities of log10(value); ticks show the values
        _log_ticks(ax)
        ylabel = f"{ylabel}, log scale"
    ax.set_xticks(range(1, len(names) + 1), names)
    ax.set_xlim(0.4, len(names) + 0.6)
    ax.set_xlabel("filter")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, axis="y", alpha=0.3)
    few = any(v.size < MIN_VIOLIN for v in data.values())
    note = f"; box: 25–75 %, fewer than {MIN_VIOLIN} values" if few else ""
    ax.legend(handles=handles, loc="best", fontsize="small",
              title=f"black line: median{note}", title_fontsize="small")
    return fig


def plot_violins(
    values: Mapping[str, ArrayLike],
    path: str | os.PathLike,
    *,
    ylabel: str,
    title: str,
    log: bool = False,
) -> Path:
    """Violin plot of one number per run, one violin per filter.

    ``values[filter]`` is a 1-D array, e.g. each run's average position error (m)
    or mean iteration time (ms) — say which in ``ylabel`` with its unit.
    Non-finite entries are dropped. Each violin is the kernel density of the
    runs with its median (black) and extremes, the runs themselves as jittered
    dots; a filter with fewer than :data:`MIN_VIOLIN` values (or all equal) gets a box of
    its 25–75 % range and its median line instead of a density. With
    ``log`` the densities are those of ``log10(value)`` (non-positive values
    dropped) and the axis is labelled in values. Returns ``path``.
    """
    return save_figure(draw_violins(values, ylabel=ylabel, title=title, log=log), path)


def _log_ticks(ax) -> None:
    """Ticks at 1, 2, 5 × 10^e (or 1…9 × 10^e on a short range) of an axis in log10 units."""
    from matplotlib.ticker import FixedFormatter, FixedLocator

    lo, hi = ax.get_ylim()
    decades = range(int(np.floor(lo)) - 1, int(np.ceil(hi)) + 1)
    for mantissas in ((1.0,), (1.0, 2.0, 5.0), tuple(range(1, 10))):
        ticks = [m * 10.0**e for e in decades for m in mantissas]
        ticks = [t for t in ticks if lo <= np.log10(t) <= hi]
        if len(ticks) >= 3:
            break
    ax.yaxis.set_major_locator(FixedLocator(np.log10(ticks)))
    ax.yaxis.set_major_formatter(FixedFormatter([f"{t:g}" for t in ticks]))


def _runs(R: int, unit: str = "run") -> str:
    return f"{R} {unit}" if R == 1 else f"{R} {unit}s"


def _point_cloud(name: str, value: object) -> NDArray:
    arr = np.asarray(value, dtype=float) if is_numeric(value) else None
    if arr is not None and arr.shape == (2,):
        arr = arr[None]
    if arr is None or arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] == 0:
        shape = None if arr is None else arr.shape
        raise ShapeError(f"{name}: expected an (R, 2) array of (error m, time ms) per run "
                         f"with R >= 1, got {shape or value!r}")
    arr = arr[np.all(np.isfinite(arr), axis=1)]
    if arr.shape[0] == 0:
        raise GmflocError(f"{name}: has no finite (error, time) point")
    return arr


def draw_error_time_scatter(
    points: Mapping[str, Mapping[str, ArrayLike]],
    *,
    title: str = "Radio source localisation: error vs iteration time",
    log_time: bool | None = None,
    nsig: float = 2.0,
):
    panels: dict[str, dict[str, NDArray]] = {}
    for scen, per_filter in check_mapping("points", points).items():
        panels[str(scen)] = {
            str(f): _point_cloud(f"points[{scen!r}][{f!r}]", p)
            for f, p in check_mapping(f"points[{scen!r}]", per_filter).items()
        }
    if len(panels) > 1:  # all scenarios pooled, per filter
        pooled: dict[str, list[NDArray]] = {}
        for per_filter in panels.values():
            for f, p in per_filter.items():
                pooled.setdefault(f, []).append(p)
        panels["averaged over scenarios"] = {f: np.concatenate(p) for f, p in pooled.items()}
    all_t = np.concatenate([p[:, 1] for pf in panels.values() for p in pf.values()])
    if log_time is None:  # a log time axis when times differ by orders of magnitude
        pos = all_t[all_t > 0]
        log_time = bool(pos.size == all_t.size and pos.max() > 30.0 * pos.min())
    elif log_time and np.any(all_t <= 0):
        raise GmflocError("points: a log time axis needs positive iteration times")

    ncols = len(panels)
    fig = new_figure(max(4.3 * ncols + 0.5, 8.0), 4.8)  # wide enough for the 2-line title
    axes = fig.subplots(1, ncols, sharey=True, squeeze=False)[0]
    for ax, (panel, per_filter) in zip(axes, panels.items(), strict=True):
        for name, p in per_filter.items():
            c, mk = filter_color(name), filter_marker(name)
            # the mean marker: the arithmetic mean of (error, time) (geometric in time on a
            # log axis); the ellipse: of (log10 error, time | log10 time), so that it stays
            # at positive errors (and times)
            q = np.column_stack([np.log10(np.maximum(p[:, 0], 1e-12)),
                                 np.log10(p[:, 1]) if log_time else p[:, 1]])
            m = np.array([p[:, 0].mean(), q[:, 1].mean()])
            mq = q.mean(axis=0)

            def back(e):
                return np.column_stack([10.0 ** e[:, 0],
                                        10.0 ** e[:, 1] if log_time else e[:, 1]])
            ax.plot(p[:, 0], p[:, 1], mk, color=c, markersize=3.5, alpha=0.35,
                    markeredgecolor="none", linestyle="none")
            mean_xy = (m[0], 10.0 ** m[1]) if log_time else (m[0], m[1])
            ax.plot(*mean_xy, mk, color=c, markersize=11, markeredgecolor="k",
                    linestyle="none", label=f"{name} ({_runs(p.shape[0])})", zorder=5)
            if q.shape[0] >= 2:
                C = np.cov(q.T)
                if np.all(np.isfinite(C)) and np.max(np.diag(C)) > 0:
                    e = back(ellipse_points(mq[None], C[None], nsig, 121)[0])
                    ax.plot(e[:, 0], e[:, 1], color=c, linewidth=1.3, zorder=4)
        ax.set_title(panel)
        ax.set_xlabel("average position error (m)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    if log_time:
        axes[0].set_yscale("log")
    what = "mean (geometric in time)" if log_time else "mean"
    axes[0].set_ylabel("average iteration time (ms)")
    fig.suptitle(f"{title}\n(dots: runs; big marker: {what}; line: {nsig:g}σ ellipse "
                 "of log error)")
    return fig


def plot_error_time_scatter(
    points: Mapping[str, Mapping[str, ArrayLike]],
    path: str | os.PathLike,
    *,
    title: str = "Radio source localisation: error vs iteration time",
    log_time: bool | None = None,
    nsig: float = 2.0,
) -> Path:
    """Average error (x, m) against average iteration time (y, ms).

    ``points[scenario][filter]`` is an ``(R, 2)`` array of (average position
    error m, average iteration time ms), one row per run (a ``(2,)`` row is one
    run; rows with NaN are dropped). One panel per scenario, plus — with more
    than one scenario — a panel of all scenarios pooled. Per filter: the runs as
    small transparent markers, their mean as a big marker and the ``nsig``-σ
    covariance ellipse of the points (none for a single run; a flat one for a
    degenerate covariance). ``log_time`` (``None``: when the times span more
    than a factor 30) draws the time axis in log scale (the mean of the times is then
    geometric). The ellipse is that of ``(log10 error, time)`` (``log10 time`` on a log
    axis), drawn back in error and time: it stays at positive errors, where an ellipse of
    the errors themselves reaches below 0 m for a spread-out filter. Returns ``path``.
    """
    fig = draw_error_time_scatter(points, title=title, log_time=log_time, nsig=nsig)
    return save_figure(fig, path)
