"""Figures of radio-source localisation: plain arrays in, PNG (or GIF) file out.

A robot measures the SNR of a hidden radio and localises it; SNR gives a range
only (and an ambiguous one: LOS and NLOS give the same SNR at different
distances), so the belief over the 2-D source position is often a *ring*. The
figures below are those of SPEC §4 for the radio application:

* :func:`plot_environment` — §4 item 3, "the test environment": the floor
  plan's walls, the allowed exploration area, the start box, each robot's track,
  each true source (red star) and every filter's final estimate (one marker and
  colour per filter, a thin line to the source it should have found).
* :func:`plot_error_vs_time` — §4 item 3, "position error over time per
  filter": the mean over runs of ``‖ŝ_k − s‖`` (m) against time (s) with the
  25–75 % band of the runs.
* :func:`plot_violins` — §4 item 3, "violin plots of position error and of
  iteration time": the distribution over runs of one number per run (e.g. the
  run's average error in m, or its mean iteration time in ms), with medians.
* :func:`plot_error_time_scatter` — §4 item 3, "error (x) vs iteration time
  (y) with means and 2σ ellipses, per scenario and averaged": one dot per run,
  the mean as a big marker, the 2σ covariance ellipse of the dots; one panel per
  scenario and one with all scenarios pooled.
* :func:`plot_belief_snapshots` — §4 item 1, "PDF approximation by PF, PGM and
  GMF on one ring-shaped belief": a grid (rows: times, columns: filters) that
  shows each belief the way it is represented — the PF as particles, a PGM as
  the 2σ ellipses of its few clustered components, the GMF (thousands of
  components) as its density on a grid, where the ring is visible.
* :func:`animate_belief` — beyond the paper: an animated GIF of one belief
  (typically the GMF density) over a run, with the robot moving.

Helpers: :data:`FILTER_COLORS` / :func:`filter_color` (one colour per filter name
in every figure), :func:`cov_ellipse` (points of a ``k``-σ ellipse),
:func:`density_grid` (a mixture density on a grid, vectorised and chunked).

Every figure is a bare :class:`matplotlib.figure.Figure` (:mod:`gmfloc.figures`)
on the Agg canvas (no ``pyplot``, no display needed) and every file is written
atomically (a temporary file in the same directory, then :func:`os.replace`).
Each ``plot_*`` function is a thin wrapper around a private ``_draw_*`` function
that returns the Figure (the tests inspect it) and writes it with
:func:`gmfloc.figures.save_figure`. Bad input raises :class:`~gmfloc.errors.GmflocError`
(a ``ValueError``) naming the argument.
"""

from __future__ import annotations

import os
import warnings
import zlib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import GmflocError, NotPositiveDefiniteError, ShapeError, check_array
from gmfloc.figures import new_figure, save_figure
from gmfloc.files import atomic_path
from gmfloc.filters.base import Mixture
from gmfloc.numerics.gaussian import logsumexp, mixture_log_pdf

__all__ = [
    "FILTER_COLORS",
    "animate_belief",
    "cov_ellipse",
    "density_grid",
    "filter_color",
    "plot_belief_snapshots",
    "plot_environment",
    "plot_error_time_scatter",
    "plot_error_vs_time",
    "plot_violins",
]

#: One colour per filter, the same in every figure (no red: red marks the true source).
FILTER_COLORS: dict[str, str] = {
    "gmf": "tab:blue",
    "pf": "tab:orange",
    "pgm-ds": "tab:green",
    "pgm-du": "tab:purple",
    "ekf": "tab:brown",
    "ukf": "tab:pink",
}
#: Colours of other filter names, chosen by a stable hash of the name.
FALLBACK_COLORS: tuple[str, ...] = ("tab:olive", "tab:cyan", "tab:gray", "navy", "teal", "gold")
#: One marker per filter (estimates, means).
FILTER_MARKERS: dict[str, str] = {
    "gmf": "o", "pf": "s", "pgm-ds": "^", "pgm-du": "v", "ekf": "D", "ukf": "P",
}
_ROBOT_STYLES = (("0.15", "-"), ("0.45", "--"), ("0.3", "-."), ("0.6", ":"))
_SOURCE = {"marker": "*", "color": "red", "markeredgecolor": "k", "markeredgewidth": 0.6}

#: Largest number of (grid point, component) pairs evaluated at once by
#: :func:`density_grid` (about 100 bytes each in :func:`mixture_log_pdf`: ≈ 100 MB).
PAIR_BUDGET = 1_000_000
#: Mixtures with covariances and at most this many components are drawn as ellipses.
MAX_ELLIPSES = 200
#: At most this many particles are drawn per panel.
MAX_PARTICLES = 3000
#: Side (grid points) of the tiles over which :func:`density_grid` prunes components.
TILE = 8


# --- colours and small geometry -------------------------------------------------------
def filter_color(name: str) -> str:
    """The colour of filter ``name``: :data:`FILTER_COLORS`, else a stable fallback."""
    if name in FILTER_COLORS:
        return FILTER_COLORS[name]
    return FALLBACK_COLORS[zlib.crc32(str(name).encode()) % len(FALLBACK_COLORS)]


def _marker(name: str) -> str:
    return FILTER_MARKERS.get(name, "X")


def _ellipses(means: NDArray, covs: NDArray, nsig: float, n: int) -> NDArray:
    """``(C, n, 2)`` closed polygons of the ``nsig``-σ ellipses of ``N(means_c, covs_c)``."""
    covs = 0.5 * (covs + np.swapaxes(covs, -1, -2))
    lam, V = np.linalg.eigh(covs)  # ascending eigenvalues, eigenvectors in columns
    scale = np.maximum(np.abs(lam).max(axis=-1, keepdims=True), np.finfo(float).tiny)
    if np.any(lam < -1e-9 * scale):
        raise NotPositiveDefiniteError("cov: expected positive semi-definite covariance(s)")
    t = np.linspace(0.0, 2.0 * np.pi, n)
    circle = np.stack([np.cos(t), np.sin(t)], axis=-1)  # (n, 2)
    A = V * (nsig * np.sqrt(np.maximum(lam, 0.0)))[:, None, :]  # (C, 2, 2): columns scaled
    return means[:, None, :] + circle[None] @ np.swapaxes(A, -1, -2)


def cov_ellipse(mean: ArrayLike, cov: ArrayLike, nsig: float = 2.0, n: int = 101) -> NDArray:
    """Points ``(n, 2)`` of the closed ``nsig``-σ ellipse ``{x : (x−μ)ᵀ Σ⁻¹ (x−μ) = nsig²}``.

    Its semi-axes are ``nsig · √λ`` along the eigenvectors of ``cov`` (so
    ``diag(4, 1)`` at 2σ has semi-axes 4 and 2). A singular ``cov`` gives a flat
    ellipse (a segment, or the point ``mean``); a clearly indefinite one raises.
    """
    mean = _finite("mean", mean, (2,))
    cov = _finite("cov", cov, (2, 2))
    if not (np.isfinite(nsig) and nsig > 0):
        raise GmflocError(f"nsig: expected a positive number, got {nsig!r}")
    if int(n) < 3:
        raise GmflocError(f"n: expected at least 3 points, got {n!r}")
    return _ellipses(mean[None], cov[None], float(nsig), int(n))[0]


# --- input checks -------------------------------------------------------------------
_finite = check_array  # one definition of "finite numbers of this shape" (gmfloc.errors)


def _mapping(name: str, value: object, allow_empty: bool = False) -> Mapping:
    if not isinstance(value, Mapping):
        raise GmflocError(f"{name}: expected a dict, got {type(value).__name__}")
    if not value and not allow_empty:
        raise GmflocError(f"{name}: expected a non-empty dict")
    return value


def _xy(name: str, value: object) -> NDArray:
    """A position ``(2,)`` (a 3-D ``(3,)`` one is projected on x, y)."""
    arr = np.asarray(value, dtype=float) if _numeric(value) else None
    if arr is None or arr.shape not in ((2,), (3,)):
        shape = None if arr is None else arr.shape
        raise ShapeError(f"{name}: expected a position of shape (2,), got {shape or value!r}")
    if not np.all(np.isfinite(arr)):
        raise ShapeError(f"{name}: contains NaN or inf")
    return arr[:2]


def _numeric(value: object) -> bool:
    try:
        np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return True


def _track(name: str, value: object) -> NDArray:
    """A path ``(K, 2)`` (``(K, 3)`` projected on x, y; ``K`` may be 0)."""
    arr = np.asarray(value, dtype=float) if _numeric(value) else None
    if arr is not None and arr.size == 0:
        return np.zeros((0, 2))
    if arr is None or arr.ndim != 2 or arr.shape[1] not in (2, 3):
        shape = None if arr is None else arr.shape
        raise ShapeError(f"{name}: expected an array of shape (K, 2), got {shape or value!r}")
    if not np.all(np.isfinite(arr)):
        raise ShapeError(f"{name}: contains NaN or inf")
    return arr[:, :2]


def _walls(walls: object) -> NDArray:
    """Wall segments ``(W, 2, 2)`` (``None``: no walls)."""
    if walls is None:
        return np.zeros((0, 2, 2))
    arr = np.asarray(walls, dtype=float) if _numeric(walls) else None
    if arr is not None and arr.size == 0:
        return np.zeros((0, 2, 2))
    if arr is None or arr.ndim != 3 or arr.shape[1:] != (2, 2):
        shape = None if arr is None else arr.shape
        raise ShapeError(f"walls: expected segments of shape (W, 2, 2), got {shape or walls!r}")
    if not np.all(np.isfinite(arr)):
        raise ShapeError("walls: contains NaN or inf")
    return arr


def _box(name: str, value: object) -> tuple[float, float, float, float]:
    """A rectangle ``(xmin, ymin, xmax, ymax)`` with positive width and height."""
    arr = _finite(name, value, (4,))
    if not (arr[2] > arr[0] and arr[3] > arr[1]):
        raise GmflocError(f"{name}: expected (xmin, ymin, xmax, ymax) with xmax > xmin, "
                          f"ymax > ymin, got {tuple(arr)}")
    return (float(arr[0]), float(arr[1]), float(arr[2]), float(arr[3]))


def _mixture(name: str, value: object) -> Mixture:
    """The x, y marginal of a :class:`Mixture` (exact for a Gaussian mixture), checked."""
    if not all(hasattr(value, a) for a in ("log_w", "means", "covs")):
        raise GmflocError(f"{name}: expected a Mixture(log_w, means, covs), "
                          f"got {type(value).__name__}")
    means = np.asarray(value.means, dtype=float)
    log_w = np.asarray(value.log_w, dtype=float)
    if means.ndim != 2 or means.shape[0] < 1 or means.shape[1] < 2:
        raise ShapeError(f"{name}.means: expected shape (N, 2) with N >= 1, got {means.shape}")
    N, n = means.shape
    if log_w.shape != (N,):
        raise ShapeError(f"{name}.log_w: expected shape ({N},), got {log_w.shape}")
    if not np.all(np.isfinite(means)):
        raise ShapeError(f"{name}.means: contains NaN or inf")
    if np.any(np.isnan(log_w)) or not np.any(np.isfinite(log_w)) or np.any(log_w == np.inf):
        raise GmflocError(f"{name}.log_w: expected finite log-weights (-inf allowed)")
    covs = None
    if value.covs is not None:
        covs = np.asarray(value.covs, dtype=float)
        if covs.shape != (N, n, n):
            raise ShapeError(f"{name}.covs: expected shape ({N}, {n}, {n}), got {covs.shape}")
        if not np.all(np.isfinite(covs)):
            raise ShapeError(f"{name}.covs: contains NaN or inf")
        covs = covs[:, :2, :2]
    return Mixture(log_w - logsumexp(log_w), means[:, :2], covs)


def _positive_int(name: str, value: object, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise GmflocError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    return int(value)


# --- figures ------------------------------------------------------------------------
def _draw_walls(ax, walls: NDArray, color: str = "k", lw: float = 1.5, label: str | None = None):
    from matplotlib.collections import LineCollection

    if walls.shape[0]:
        ax.add_collection(LineCollection(walls, colors=color, linewidths=lw, label=label,
                                         zorder=2))


def _draw_environment(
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

    W = _walls(walls)
    tr = {rid: _track(f"tracks[{rid!r}]", t) for rid, t in _mapping("tracks", tracks).items()}
    src = {rid: _xy(f"sources[{rid!r}]", s) for rid, s in _mapping("sources", sources).items()}
    est: dict[Any, dict[str, NDArray]] = {}
    for rid, per_filter in _mapping("estimates", estimates, allow_empty=True).items():
        if rid not in src:
            raise GmflocError(f"estimates: robot {rid!r} has no entry in sources "
                              f"(sources has {sorted(map(repr, src))})")
        est[rid] = {str(f): _xy(f"estimates[{rid!r}][{f!r}]", e)
                    for f, e in _mapping(f"estimates[{rid!r}]", per_filter).items()}
    area_b = None if area is None else _box("area", area)
    start_b = None if start_box is None else _box("start_box", start_box)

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
    _draw_walls(ax, W, label="walls")
    for j, (rid, t) in enumerate(tr.items()):
        color, ls = _ROBOT_STYLES[j % len(_ROBOT_STYLES)]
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
            ax.plot(*e, _marker(name), color=c, markeredgecolor="k", markeredgewidth=0.5,
                    markersize=7, linestyle="none", zorder=6,
                    label=None if name in seen else f"{name} estimate")
            seen.add(name)
    for j, (rid, s) in enumerate(src.items()):
        ax.plot(*s, linestyle="none", markersize=15, zorder=7,
                label="true source" if j == 0 else None, **_SOURCE)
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
    """The test environment (SPEC §4.3): walls, tracks, true sources, final estimates.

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
    fig = _draw_environment(walls, tracks, sources, estimates, area=area, start_box=start_box,
                            title=title, error_lines=error_lines)
    return save_figure(fig, path)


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
            a = np.asarray(row, dtype=float) if _numeric(row) else None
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


def _draw_error_vs_time(
    errors: Mapping[str, ArrayLike | Sequence[ArrayLike]],
    *,
    dt: float = 1.0,
    t0: float = 0.0,
    title: str = "Radio source localisation: position error over time",
    log: bool = False,
):
    if not (np.isfinite(dt) and dt > 0):
        raise GmflocError(f"dt: expected a positive time step in s, got {dt!r}")
    data = {str(f): _runs_matrix(f"errors[{f!r}]", e)
            for f, e in _mapping("errors", errors).items()}
    fig = new_figure(8.5, 4.8)
    ax = fig.add_subplot()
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
                    label=f"{name} (mean {avg:.1f} m, {_runs(E.shape[0])})")
    if log:
        ax.set_yscale("log")
    else:
        ax.set_ylim(bottom=0.0)
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("position error ‖ŝ − s‖ (m)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small", title="mean over runs, band: 25–75 %",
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
) -> Path:
    """Position error (m) against time (s) per filter (SPEC §4.3).

    ``errors[filter]`` is a ``(R, K)`` array (runs × steps) of ``‖ŝ_k − s‖`` in
    m, or a list of ``R`` 1-D arrays of different lengths (padded with NaN; NaN is
    "no value" throughout). Column ``k`` is at time ``t0 + dt · k`` (s). Per
    filter: the mean over runs (line) and the 25–75 % band of the runs; the
    legend gives each filter's overall mean and number of runs. ``log``: log
    error axis. Returns ``path``.
    """
    return save_figure(_draw_error_vs_time(errors, dt=dt, t0=t0, title=title, log=log), path)


def _draw_violins(
    values: Mapping[str, ArrayLike],
    *,
    ylabel: str,
    title: str,
    log: bool = False,
):
    from matplotlib.patches import Patch

    data: dict[str, NDArray] = {}
    for f, v in _mapping("values", values).items():
        arr = np.asarray(v, dtype=float) if _numeric(v) else None
        if arr is None or arr.ndim != 1:
            shape = None if arr is None else arr.shape
            raise ShapeError(f"values[{f!r}]: expected a 1-D array, got {shape or v!r}")
        arr = arr[np.isfinite(arr) & (arr > 0)] if log else arr[np.isfinite(arr)]
        if arr.size == 0:
            what = "positive finite" if log else "finite"
            raise GmflocError(f"values[{f!r}]: has no {what} value to plot")
        data[str(f)] = arr
    names = list(data)
    fig = new_figure(max(5.0, 1.3 * len(names) + 3.0), 4.8)
    ax = fig.add_subplot()
    rng = np.random.default_rng(0)  # jitter of the dots only
    handles = []
    for i, name in enumerate(names, start=1):
        v, c = data[name], filter_color(name)
        y = np.log10(v) if log else v
        if np.unique(y).size >= 2:
            parts = ax.violinplot([y], positions=[i], widths=0.8, showmedians=True,
                                  showextrema=True)
            for body in parts["bodies"]:
                body.set_facecolor(c)
                body.set_edgecolor("k")
                body.set_alpha(0.55)
            for key in ("cmedians", "cmins", "cmaxes", "cbars"):
                if key in parts:
                    parts[key].set_color("k" if key == "cmedians" else c)
        else:  # a single value (or all equal): no density to draw, only the median
            ax.plot([i - 0.3, i + 0.3], [y[0], y[0]], color="k", linewidth=1.5)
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
    ax.legend(handles=handles, loc="best", fontsize="small", title="black line: median",
              title_fontsize="small")
    return fig


def plot_violins(
    values: Mapping[str, ArrayLike],
    path: str | os.PathLike,
    *,
    ylabel: str,
    title: str,
    log: bool = False,
) -> Path:
    """Violin plot of one number per run, one violin per filter (SPEC §4.3).

    ``values[filter]`` is a 1-D array, e.g. each run's average position error (m)
    or mean iteration time (ms) — say which in ``ylabel`` with its unit.
    Non-finite entries are dropped. Each violin is the kernel density of the
    runs with its median (black) and extremes, the runs themselves as jittered
    dots; a filter with a single distinct value gets its median line only. With
    ``log`` the densities are those of ``log10(value)`` (non-positive values
    dropped) and the axis is labelled in values. Returns ``path``.
    """
    return save_figure(_draw_violins(values, ylabel=ylabel, title=title, log=log), path)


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


def _runs(R: int) -> str:
    return f"{R} run" if R == 1 else f"{R} runs"


def _point_cloud(name: str, value: object) -> NDArray:
    arr = np.asarray(value, dtype=float) if _numeric(value) else None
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


def _draw_error_time_scatter(
    points: Mapping[str, Mapping[str, ArrayLike]],
    *,
    title: str = "Radio source localisation: error vs iteration time",
    log_time: bool | None = None,
    nsig: float = 2.0,
):
    panels: dict[str, dict[str, NDArray]] = {}
    for scen, per_filter in _mapping("points", points).items():
        panels[str(scen)] = {
            str(f): _point_cloud(f"points[{scen!r}][{f!r}]", p)
            for f, p in _mapping(f"points[{scen!r}]", per_filter).items()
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
    fig = new_figure(4.3 * ncols + 0.5, 4.6)
    axes = fig.subplots(1, ncols, sharey=True, squeeze=False)[0]
    for ax, (panel, per_filter) in zip(axes, panels.items(), strict=True):
        for name, p in per_filter.items():
            c, mk = filter_color(name), _marker(name)
            # statistics of (error, time), or of (error, log10 time) on a log axis
            q = np.column_stack([p[:, 0], np.log10(p[:, 1])]) if log_time else p
            m = q.mean(axis=0)
            back = (lambda e: np.column_stack([e[:, 0], 10.0 ** e[:, 1]])) if log_time else None
            ax.plot(p[:, 0], p[:, 1], mk, color=c, markersize=3.5, alpha=0.35,
                    markeredgecolor="none", linestyle="none")
            mean_xy = (m[0], 10.0 ** m[1]) if log_time else (m[0], m[1])
            ax.plot(*mean_xy, mk, color=c, markersize=11, markeredgecolor="k",
                    linestyle="none", label=f"{name} ({_runs(p.shape[0])})", zorder=5)
            if q.shape[0] >= 2:
                C = np.cov(q.T)
                if np.all(np.isfinite(C)) and np.max(np.diag(C)) > 0:
                    e = _ellipses(m[None], C[None], nsig, 121)[0]
                    e = back(e) if back else e
                    ax.plot(e[:, 0], e[:, 1], color=c, linewidth=1.3, zorder=4)
        ax.set_title(panel)
        ax.set_xlabel("average position error (m)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    if log_time:
        axes[0].set_yscale("log")
    what = "geometric mean, ellipse in log time" if log_time else "mean"
    axes[0].set_ylabel("average iteration time (ms)")
    fig.suptitle(f"{title}\n(dots: runs; big marker: {what}; line: {nsig:g}σ ellipse)")
    return fig


def plot_error_time_scatter(
    points: Mapping[str, Mapping[str, ArrayLike]],
    path: str | os.PathLike,
    *,
    title: str = "Radio source localisation: error vs iteration time",
    log_time: bool | None = None,
    nsig: float = 2.0,
) -> Path:
    """Average error (x, m) against average iteration time (y, ms) (SPEC §4.3).

    ``points[scenario][filter]`` is an ``(R, 2)`` array of (average position
    error m, average iteration time ms), one row per run (a ``(2,)`` row is one
    run; rows with NaN are dropped). One panel per scenario, plus — with more
    than one scenario — a panel of all scenarios pooled. Per filter: the runs as
    small transparent markers, their mean as a big marker and the ``nsig``-σ
    covariance ellipse of the points (none for a single run; a flat one for a
    degenerate covariance). ``log_time`` (``None``: when the times span more
    than a factor 30) draws the time axis in log scale; then the mean and the
    ellipse are computed on ``(error, log10 time)`` (a geometric mean of the
    times, an ellipse that stays positive). Returns ``path``.
    """
    fig = _draw_error_time_scatter(points, title=title, log_time=log_time, nsig=nsig)
    return save_figure(fig, path)


# --- beliefs ------------------------------------------------------------------------
def density_grid(
    mixture: Mixture,
    box: Sequence[float],
    n: int = 150,
    *,
    cutoff_nsig: float | None = 5.0,
) -> tuple[NDArray, NDArray, NDArray]:
    """The density (1/m²) of a Gaussian mixture's x, y marginal on an ``n × n`` grid.

    ``box`` ``(xmin, ymin, xmax, ymax)`` in m is cut into ``n × n`` cells and the
    density is evaluated at the cell centres: returns ``X, Y, D`` of shape
    ``(n, n)`` (row ``i`` at ``y = Y[i, 0]``, column ``j`` at ``x = X[0, j]``, so
    ``imshow(D, origin="lower", extent=(xmin, xmax, ymin, ymax))`` shows it).

    Vectorised and bounded in memory: the grid is cut into tiles of
    :data:`TILE` × :data:`TILE` points; each tile is evaluated with
    :func:`gmfloc.numerics.gaussian.mixture_log_pdf` (the one copy of the formula) in
    chunks of at most :data:`PAIR_BUDGET` (point, component) pairs (≈ 100 MB),
    on the components whose mean lies within ``cutoff_nsig`` standard
    deviations (along the component's widest axis) of the tile only. A dropped
    component ``c`` is at Mahalanobis distance above ``cutoff_nsig`` from every
    point of the tile, so it adds less than ``exp(−cutoff_nsig²/2)`` (3.7e-6 at
    5σ) times its peak ``w_c / (2π √det Σ_c)``: the absolute error of ``D`` is
    below that fraction of the weighted mean peak ``Σ_c w_c / (2π √det Σ_c)``,
    invisible in a figure. ``cutoff_nsig=None`` evaluates every component at
    every point (exact, and slower by the fraction of pruned pairs).
    """
    mix = _mixture("mixture", mixture)
    if mix.covs is None:
        raise GmflocError("mixture: point masses (covs=None) have no density; "
                          "draw the particles instead")
    xmin, ymin, xmax, ymax = _box("box", box)
    n = _positive_int("n", n, minimum=2)
    if cutoff_nsig is not None and not (np.isfinite(cutoff_nsig) and cutoff_nsig > 0):
        raise GmflocError(f"cutoff_nsig: expected a positive number or None, got {cutoff_nsig!r}")
    xs = xmin + (np.arange(n) + 0.5) * ((xmax - xmin) / n)
    ys = ymin + (np.arange(n) + 0.5) * ((ymax - ymin) / n)
    X, Y = np.meshgrid(xs, ys)
    alive = np.isfinite(mix.log_w)
    log_w, means = mix.log_w[alive], mix.means[alive]
    covs = 0.5 * (mix.covs[alive] + np.swapaxes(mix.covs[alive], -1, -2))
    if cutoff_nsig is None:
        reach = np.full(means.shape[0], np.inf)
        tile = n
    else:
        lam_max = np.linalg.eigvalsh(covs)[:, -1]
        reach = cutoff_nsig * np.sqrt(np.maximum(lam_max, 0.0))
        tile = TILE
    log_d = np.full((n, n), -np.inf)
    for i0 in range(0, n, tile):
        ty = ys[i0:i0 + tile]
        gap_y = np.maximum(np.maximum(ty[0] - means[:, 1], means[:, 1] - ty[-1]), 0.0)
        for j0 in range(0, n, tile):
            tx = xs[j0:j0 + tile]
            gap_x = np.maximum(np.maximum(tx[0] - means[:, 0], means[:, 0] - tx[-1]), 0.0)
            keep = np.hypot(gap_x, gap_y) <= reach
            if not keep.any():
                continue
            lw = log_w[keep]
            offset = logsumexp(lw)  # mixture_log_pdf renormalises the weights it is given
            pts = np.column_stack([X[i0:i0 + tile, j0:j0 + tile].ravel(),
                                   Y[i0:i0 + tile, j0:j0 + tile].ravel()])
            chunk = max(1, PAIR_BUDGET // int(keep.sum()))
            out = np.concatenate([
                mixture_log_pdf(pts[a:a + chunk], lw, means[keep], covs[keep])
                for a in range(0, pts.shape[0], chunk)
            ])
            log_d[i0:i0 + tile, j0:j0 + tile] = (out + offset).reshape(ty.size, tx.size)
    return X, Y, np.exp(log_d)


def _belief_kind(name: str, mix: Mixture, max_ellipses: int) -> str:
    """``"particles"`` (PF), ``"ellipses"`` (few components: PGM, EKF, UKF) or ``"density"``."""
    if mix.covs is None or name == "pf":
        return "particles"
    return "ellipses" if len(mix) <= max_ellipses else "density"


def _subsample(mix: Mixture, k: int) -> tuple[NDArray, NDArray]:
    """At most ``k`` of the particles (a fixed random subset), with their linear weights."""
    w = np.exp(mix.log_w)
    idx = np.arange(len(mix))
    if idx.size > k:
        idx = np.sort(np.random.default_rng(0).choice(idx.size, size=k, replace=False))
    return mix.means[idx], w[idx]


def _particle_sizes(w: NDArray, N: int) -> NDArray:
    """Marker areas that grow with the weight (``√(N w)``: 1 for uniform weights)."""
    return np.clip(2.0 * np.sqrt(N * w), 0.3, 30.0)


def _draw_particles(ax, mix: Mixture, color: str):
    pts, w = _subsample(mix, MAX_PARTICLES)
    return ax.scatter(pts[:, 0], pts[:, 1], s=_particle_sizes(w, len(mix)), color=color,
                      alpha=0.5, linewidths=0, zorder=3)


def _draw_component_ellipses(ax, mix: Mixture, color: str, nsig: float = 2.0):
    from matplotlib.collections import LineCollection

    w = np.exp(mix.log_w)
    rel = w / w.max()
    order = np.argsort(rel)  # the heaviest on top
    polys = _ellipses(mix.means[order], mix.covs[order], nsig, 73)
    rgba = np.zeros((order.size, 4))
    from matplotlib.colors import to_rgba

    rgba[:] = to_rgba(color)
    rgba[:, 3] = 0.2 + 0.7 * rel[order]
    ax.add_collection(LineCollection(polys, colors=rgba, linewidths=0.4 + 1.4 * rel[order],
                                     zorder=3))
    ax.scatter(mix.means[order, 0], mix.means[order, 1], s=4.0 + 40.0 * rel[order],
               color=color, edgecolors="k", linewidths=0.3, zorder=4)


def _density_cmap(color: str):
    """White (zero density) to the filter's colour to a dark shade of it (the peak)."""
    from matplotlib.colors import LinearSegmentedColormap, to_rgb

    rgb = np.array(to_rgb(color))
    return LinearSegmentedColormap.from_list(f"density-{color}", [(1.0, 1.0, 1.0), rgb,
                                                                    0.45 * rgb])


def _draw_density(ax, mix: Mixture, box: tuple[float, float, float, float], n: int,
                  color: str):
    from matplotlib.colors import PowerNorm

    _, _, D = density_grid(mix, box, n)
    vmax = float(D.max()) if D.max() > 0 else 1.0
    return ax.imshow(D, origin="lower", extent=(box[0], box[2], box[1], box[3]),
                     cmap=_density_cmap(color),
                     norm=PowerNorm(0.5, vmin=0.0, vmax=vmax), interpolation="bilinear",
                     zorder=1)


def _view_box(
    walls: NDArray,
    paths: Sequence[NDArray],
    beliefs: Sequence[Mixture],
    margin: float = 0.05,
) -> tuple[float, float, float, float]:
    """One view box for every panel: the walls' extent (with the tracks and sources),
    else the tracks, sources and the bulk (0.5–99.5 %) of every belief's points."""
    pts = [p for p in paths if p.size]
    if walls.shape[0]:
        pts.append(walls.reshape(-1, 2))
    else:
        for b in beliefs:
            lo, hi = np.percentile(b.means, [0.5, 99.5], axis=0)
            pts.append(np.stack([lo, hi]))
    P = np.concatenate(pts) if pts else np.zeros((1, 2))
    lo, hi = P.min(axis=0), P.max(axis=0)
    pad = margin * max(float(np.max(hi - lo)), 1.0) + 0.5
    return (lo[0] - pad, lo[1] - pad, hi[0] + pad, hi[1] + pad)


def _snapshot(name: str, snap: object, belief_key: str) -> dict[str, Any]:
    s = _mapping(name, snap)
    missing = [k for k in ("time", "robot_xy", "track", "source", belief_key) if k not in s]
    if missing:
        raise GmflocError(f"{name}: missing key(s) {missing}")
    t = float(s["time"])
    if not np.isfinite(t):
        raise GmflocError(f"{name}['time']: expected a finite time in s, got {s['time']!r}")
    out = {"time": t, "robot_xy": _xy(f"{name}['robot_xy']", s["robot_xy"]),
           "track": _track(f"{name}['track']", s["track"]),
           "source": _xy(f"{name}['source']", s["source"])}
    if belief_key == "beliefs":
        out["beliefs"] = {str(f): _mixture(f"{name}['beliefs'][{f!r}]", b)
                          for f, b in _mapping(f"{name}['beliefs']", s["beliefs"]).items()}
    else:
        out["belief"] = _mixture(f"{name}['belief']", s["belief"])
    return out


def _snapshot_list(name: str, value: object, belief_key: str) -> list[dict[str, Any]]:
    if isinstance(value, str | bytes | Mapping) or not isinstance(value, Sequence):
        raise GmflocError(f"{name}: expected a list of dicts, got {type(value).__name__}")
    if len(value) == 0:
        raise GmflocError(f"{name}: expected a non-empty list")
    return [_snapshot(f"{name}[{i}]", s, belief_key) for i, s in enumerate(value)]


def _draw_scene(ax, walls: NDArray, snap: dict[str, Any]) -> None:
    """Walls (thin grey), the track so far, the robot and the true source."""
    _draw_walls(ax, walls, color="0.45", lw=0.8)
    tr = snap["track"]
    if tr.shape[0]:
        ax.plot(tr[:, 0], tr[:, 1], color="k", linewidth=0.8, alpha=0.7, zorder=5)
    ax.plot(*snap["robot_xy"], "o", color="white", markeredgecolor="k", markersize=6, zorder=6)
    ax.plot(*snap["source"], markersize=13, zorder=7, **_SOURCE)


def _legend_handles(kinds: set[str]) -> list:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    h = [Line2D([], [], color="0.45", linewidth=0.8, label="walls"),
         Line2D([], [], color="k", linewidth=0.8, alpha=0.7, label="robot track so far"),
         Line2D([], [], marker="o", color="white", markeredgecolor="k", linestyle="none",
                label="robot"),
         Line2D([], [], linestyle="none", markersize=11, label="true source", **_SOURCE)]
    if "particles" in kinds:
        h.append(Line2D([], [], marker=".", color="0.3", linestyle="none",
                        label="particles (size ∝ √weight)"))
    if "ellipses" in kinds:
        h.append(Line2D([], [], color="0.3", marker="o", markersize=4,
                        label="components: mean and 2σ ellipse (width ∝ weight)"))
    if "density" in kinds:
        h.append(Patch(color="0.55", label="mixture density (√ colour scale, dark: high)"))
    return h


def _draw_belief_snapshots(
    snapshots: Sequence[Mapping[str, Any]],
    *,
    walls: ArrayLike | None = None,
    title: str = "Radio source localisation: belief of each filter over time",
    box: Sequence[float] | None = None,
    grid_n: int = 150,
    max_ellipses: int = MAX_ELLIPSES,
):
    snaps = _snapshot_list("snapshots", snapshots, "beliefs")
    W = _walls(walls)
    grid_n = _positive_int("grid_n", grid_n, minimum=2)
    names: list[str] = []
    for s in snaps:
        names += [f for f in s["beliefs"] if f not in names]
    view = _box("box", box) if box is not None else _view_box(
        W, [p for s in snaps for p in (s["track"], s["robot_xy"][None], s["source"][None])],
        [b for s in snaps for b in s["beliefs"].values()])
    nrows, ncols = len(snaps), len(names)
    aspect = (view[3] - view[1]) / (view[2] - view[0])
    w = min(3.3, 18.0 / ncols)
    fig = new_figure(w * ncols + 0.3, min(w * aspect, 3.6) * nrows + 1.3)
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=True, sharey=True)
    kinds: set[str] = set()
    for r, s in enumerate(snaps):
        for c, name in enumerate(names):
            ax = axes[r, c]
            mix = s["beliefs"].get(name)
            if mix is None:
                ax.text(0.5, 0.5, "no belief", transform=ax.transAxes, ha="center",
                        va="center", color="0.5")
                what = "no belief"
            else:
                kind = _belief_kind(name, mix, max_ellipses)
                kinds.add(kind)
                color = filter_color(name)
                if kind == "particles":
                    _draw_particles(ax, mix, color)
                    what = f"{len(mix)} particles"
                elif kind == "ellipses":
                    _draw_component_ellipses(ax, mix, color)
                    what = f"{len(mix)} component{'s' if len(mix) > 1 else ''}"
                else:
                    _draw_density(ax, mix, view, grid_n, color)
                    what = f"density of {len(mix)} components"
            _draw_scene(ax, W, s)
            ax.set_xlim(view[0], view[2])
            ax.set_ylim(view[1], view[3])
            ax.set_aspect("equal")
            ax.set_title(f"{name}, t = {s['time']:g} s\n{what}", fontsize="small")
            ax.tick_params(labelsize="small")
            if r == nrows - 1:
                ax.set_xlabel("x (m)")
            if c == 0:
                ax.set_ylabel("y (m)")
    fig.suptitle(title)
    fig.legend(handles=_legend_handles(kinds), loc="outside lower center", ncols=4,
               fontsize="small")
    return fig


def plot_belief_snapshots(
    snapshots: Sequence[Mapping[str, Any]],
    path: str | os.PathLike,
    *,
    walls: ArrayLike | None = None,
    title: str = "Radio source localisation: belief of each filter over time",
    box: Sequence[float] | None = None,
    grid_n: int = 150,
    max_ellipses: int = MAX_ELLIPSES,
) -> Path:
    """How each filter represents its belief, at a few times (SPEC §4.1).

    ``snapshots`` is a list of dicts, one per time, each with ``"time"`` (s),
    ``"robot_xy"`` ``(2,)`` and ``"track"`` ``(k, 2)`` (the robot's position and
    its path so far, m), ``"source"`` ``(2,)`` (the true source, m) and
    ``"beliefs"`` ``{filter_name: Mixture}``. One row per snapshot, one column
    per filter (a filter missing at a time gets an empty panel). Each belief is
    drawn as it is represented:

    * particles (``covs`` None, or the filter ``"pf"``): a scatter of at most
      :data:`MAX_PARTICLES` particles, marker area growing with the weight;
    * few components (``covs`` given and at most ``max_ellipses`` of them:
      PGM, EKF, UKF): each component's 2σ ellipse and mean, line width and
      opacity growing with its weight;
    * many components (the GMF): the mixture density on a ``grid_n × grid_n``
      grid over the view box (:func:`density_grid`), square-root colour scale
      from white (zero) through the filter's colour to a dark shade of it.
      A ring-shaped belief shows as a ring.

    Every panel shows the walls ``(W, 2, 2)`` (thin grey), the track so far, the
    robot (white circle) and the true source (red star), all in the same view
    box: ``box`` ``(xmin, ymin, xmax, ymax)``, else the walls' extent, else the
    bulk of all beliefs, tracks and sources, with a margin. Returns ``path``.
    """
    fig = _draw_belief_snapshots(snapshots, walls=walls, title=title, box=box, grid_n=grid_n,
                                 max_ellipses=max_ellipses)
    return save_figure(fig, path)


def _build_animation(
    frames: Sequence[Mapping[str, Any]],
    *,
    walls: ArrayLike | None = None,
    fps: float = 4.0,
    title: str = "Radio source localisation: GMF belief over a run",
    box: Sequence[float] | None = None,
    grid_n: int = 90,
    max_frames: int = 60,
    filter_name: str = "gmf",
):
    from matplotlib.animation import FuncAnimation
    from matplotlib.colors import PowerNorm
    from matplotlib.ticker import FixedLocator

    if not (np.isfinite(fps) and fps > 0):
        raise GmflocError(f"fps: expected a positive frame rate, got {fps!r}")
    max_frames = _positive_int("max_frames", max_frames)
    grid_n = _positive_int("grid_n", grid_n, minimum=2)
    if isinstance(frames, str | bytes | Mapping) or not isinstance(frames, Sequence):
        raise GmflocError(f"frames: expected a list of dicts, got {type(frames).__name__}")
    if len(frames) == 0:
        raise GmflocError("frames: expected a non-empty list")
    idx = np.unique(np.linspace(0, len(frames) - 1, min(len(frames), max_frames)).round())
    snaps = [_snapshot(f"frames[{int(i)}]", frames[int(i)], "belief") for i in idx]
    W = _walls(walls)
    view = _box("box", box) if box is not None else _view_box(
        W, [p for s in snaps for p in (s["track"], s["robot_xy"][None], s["source"][None])],
        [s["belief"] for s in snaps])

    aspect = (view[3] - view[1]) / (view[2] - view[0])
    fig = new_figure(5.5, min(max(5.5 * aspect, 3.0), 7.0) + 0.6, dpi=80)
    ax = fig.add_subplot()
    im = ax.imshow(np.zeros((grid_n, grid_n)), origin="lower",
                   extent=(view[0], view[2], view[1], view[3]),
                   cmap=_density_cmap(filter_color(filter_name)),
                   norm=PowerNorm(0.5, vmin=0.0, vmax=1.0), interpolation="bilinear", zorder=1)
    scat = ax.scatter(np.zeros(0), np.zeros(0), s=2.0, color=filter_color(filter_name),
                      alpha=0.5, linewidths=0, zorder=3)
    _draw_walls(ax, W, color="0.45", lw=0.8)
    (track,) = ax.plot([], [], color="k", linewidth=0.8, alpha=0.7, zorder=5,
                       label="robot track")
    (robot,) = ax.plot([], [], "o", color="white", markeredgecolor="k", markersize=6, zorder=6,
                       label="robot")
    (source,) = ax.plot([], [], markersize=13, zorder=7, linestyle="none", label="true source",
                        **_SOURCE)
    ax.set_xlim(view[0], view[2])
    ax.set_ylim(view[1], view[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper right", fontsize="x-small")
    heading = ax.set_title(f"{title}\nt = 0 s", fontsize="small")
    fig.canvas.draw()  # lay out once (two-line title included), then keep that layout:
    fig.set_layout_engine("none")  # re-running constrained layout per frame is slow
    for axis in (ax.xaxis, ax.yaxis):  # and so is re-computing the ticks
        axis.set_major_locator(FixedLocator(axis.get_majorticklocs()))

    def update(i: int):
        s = snaps[i]
        mix = s["belief"]
        if mix.covs is None:
            im.set_visible(False)
            pts, w = _subsample(mix, MAX_PARTICLES)
            scat.set_offsets(pts)
            scat.set_sizes(_particle_sizes(w, len(mix)))
            what = f"{len(mix)} particles"
        else:
            _, _, D = density_grid(mix, view, grid_n)
            im.set_data(D)
            im.set_clim(0.0, float(D.max()) if D.max() > 0 else 1.0)
            im.set_visible(True)
            scat.set_offsets(np.zeros((0, 2)))
            what = f"density of {len(mix)} components"
        tr = s["track"]
        track.set_data(tr[:, 0], tr[:, 1])
        robot.set_data([s["robot_xy"][0]], [s["robot_xy"][1]])
        source.set_data([s["source"][0]], [s["source"][1]])
        heading.set_text(f"{title}\nt = {s['time']:g} s, {what}")
        return im, scat, track, robot, source, heading

    anim = FuncAnimation(fig, update, frames=len(snaps), interval=1000.0 / fps, blit=False,
                         repeat=False, cache_frame_data=False)
    return fig, anim, len(snaps)


def animate_belief(
    frames: Sequence[Mapping[str, Any]],
    path: str | os.PathLike,
    *,
    walls: ArrayLike | None = None,
    fps: float = 4.0,
    title: str = "Radio source localisation: GMF belief over a run",
    box: Sequence[float] | None = None,
    grid_n: int = 90,
    max_frames: int = 60,
    filter_name: str = "gmf",
) -> Path:
    """An animated GIF of one filter's belief over a run (typically the GMF).

    ``frames`` is a list of dicts, one per time, each with ``"time"`` (s),
    ``"robot_xy"`` ``(2,)``, ``"track"`` ``(k, 2)`` (path so far), ``"source"``
    ``(2,)`` (true source; all in m) and ``"belief"`` (a :class:`Mixture`). A
    belief with covariances is drawn as its density on a ``grid_n × grid_n``
    grid (:func:`density_grid`, square-root colour scale, rescaled per frame),
    particles (``covs`` None) as a scatter, in the colour of ``filter_name``.
    At most ``max_frames`` frames are drawn (evenly subsampled, first and last
    kept), at ``fps`` frames per second, in one fixed view box (as in
    :func:`plot_belief_snapshots`). Drawn with
    :class:`matplotlib.animation.FuncAnimation` on an Agg Figure and written by
    :class:`~matplotlib.animation.PillowWriter` to a temporary file
    next to ``path``, which then replaces ``path``. Returns ``path``.
    """
    from matplotlib.animation import PillowWriter

    _fig, anim, _ = _build_animation(frames, walls=walls, fps=fps, title=title, box=box,
                                     grid_n=grid_n, max_frames=max_frames,
                                     filter_name=filter_name)
    with atomic_path(path, suffix=".gif") as tmp:
        anim.save(str(tmp), writer=PillowWriter(fps=fps))
    return Path(path)
