"""Figures of the evaluation on real public data sets (:mod:`gmfloc.studies.real`).

Input: the report of :func:`gmfloc.studies.real.evaluate_dataset` run with
``keep_tracks=True`` (its ``"tracks"`` entry holds, per robot id
``"<run>/<source>"``, the :class:`~gmfloc.radio.logs.Track` and every method's
estimate ``(K, 2)`` per step) and, for the map, the
:class:`~gmfloc.radio.datasets.Dataset` itself (walls, platform paths, surveyed
sources). Output: PNG files.

* :func:`plot_map` — the data set seen from above: walls (if any), each run's
  platform path (thin grey), the surveyed sources (red stars with their ids)
  and, for each evaluated source and run, every method's final estimate (one
  marker and colour per method, a thin line from the true source to it).
* :func:`plot_error_vs_time` — ``‖ŝ_k − s‖`` (m) against the fraction of the
  run elapsed (runs differ in length, so each is put on 0…1, by steps by
  default, or by time): one panel
  per method with a thin line per (run, source) track, the bold median over
  tracks and its 25–75 % band; a last panel overlays every method's median.
* :func:`plot_summary_bars` — the time-averaged error of each method
  (``summary[method]["mean_error_m"]``) as bars, each source's value as a dot;
  ``batch-ls`` hatched: an oracle-ish reference, not an online estimator.
* :func:`plot_dataset` — the three figures into one folder.

Filters keep the colours and markers of :mod:`gmfloc.radio.plots`; the two
references get their own (grey crosses for ``baseline-strongest``, black
diamonds for ``batch-ls``). Figures are bare Agg :class:`~matplotlib.figure.Figure`
objects (no ``pyplot``, no display) written atomically by
:func:`gmfloc.figures.save_figure`. A report without ``"tracks"`` raises
:class:`~gmfloc.errors.GmflocError`.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gmfloc.errors import GmflocError
from gmfloc.figures import new_figure, save_figure
from gmfloc.radio.plots import FILTER_MARKERS, filter_color

__all__ = [
    "FIGURES",
    "method_color",
    "method_marker",
    "plot_dataset",
    "plot_error_vs_time",
    "plot_map",
    "plot_summary_bars",
]

#: file names written by :func:`plot_dataset`
FIGURES = ("map.png", "error_vs_time.png", "errors.png")
#: the references' colours and markers (filters: those of :mod:`gmfloc.radio.plots`)
REFERENCE_STYLE: dict[str, tuple[str, str]] = {
    "baseline-strongest": ("0.45", "X"),
    "batch-ls": ("k", "D"),
}
#: points of the normalised time axis of :func:`plot_error_vs_time`
TIME_GRID = 201
_ORACLE_NOTE = "oracle-ish: all readings at once, self-calibrated"


def method_color(name: str) -> str:
    """The colour of a method: a filter's :func:`gmfloc.radio.plots.filter_color`, a
    reference's own."""
    return REFERENCE_STYLE[name][0] if name in REFERENCE_STYLE else filter_color(name)


def method_marker(name: str) -> str:
    """The marker of a method (as :func:`method_color`)."""
    if name in REFERENCE_STYLE:
        return REFERENCE_STYLE[name][1]
    return FILTER_MARKERS.get(name, "P")


# --- input ------------------------------------------------------------------------
def _tracks(report: object) -> dict[str, dict[str, Any]]:
    """The report's ``"tracks"``, checked, in the report's order."""
    if not isinstance(report, Mapping):
        raise GmflocError(f"report: expected the dict of evaluate_dataset, got "
                          f"{type(report).__name__}")
    tracks = report.get("tracks")
    if tracks is None:
        raise GmflocError("report: has no 'tracks' (the estimates per step needed for the "
                          "figures); run evaluate_dataset(..., keep_tracks=True)")
    if not isinstance(tracks, Mapping) or not tracks:
        raise GmflocError("report['tracks']: expected a non-empty dict {robot: {'track', "
                          "'estimates', 'source'}}; no source was evaluated")
    for rid, entry in tracks.items():
        missing = [k for k in ("track", "estimates", "source") if k not in entry]
        if missing:
            raise GmflocError(f"report['tracks'][{rid!r}]: missing key(s) {missing}")
        n = len(entry["track"].t)
        for m, est in entry["estimates"].items():
            if np.shape(est)[0] != n or np.ndim(est) != 2:
                raise GmflocError(f"report['tracks'][{rid!r}]['estimates'][{m!r}]: expected "
                                  f"shape ({n}, 2), got {np.shape(est)}")
    return dict(tracks)


def _methods(report: Mapping[str, Any], tracks: Mapping[str, Any]) -> list[str]:
    """Methods in the report's order (filters, then references)."""
    names: list[str] = list(report.get("summary", {}))
    for entry in tracks.values():
        names += [m for m in entry["estimates"] if m not in names]
    return names


def _truth(entry: Mapping[str, Any], report: Mapping[str, Any]) -> NDArray:
    xy = entry["track"].source_xy
    if xy is None:
        raise GmflocError(f"report['tracks']: the track of source {entry['source']!r} has no "
                          "true source position")
    return np.asarray(xy, dtype=float)[:2]


def _label(report: Mapping[str, Any]) -> str:
    """``"<dataset> (protocol loo, N = 500)"``."""
    bits = [f"protocol {report.get('protocol', '?')}"]
    if report.get("estimate_offset"):
        bits.append("offset estimated")
    if "particles" in report:
        bits.append(f"N = {report['particles']}")
    return f"{report.get('dataset', 'data set')} ({', '.join(bits)})"


#: a run's path is broken (not drawn) over a time gap longer than this many median steps
GAP_STEPS = 10.0
#: ... and at least this long (s)
GAP_MIN_S = 30.0


def _run_paths(dataset: Any, tracks: Mapping[str, Any]) -> dict[str, NDArray]:
    """Each run's platform path ``(K, 2)``: all its rows in the log in time order, with a
    NaN row (a break in the line) over each time gap longer than ``GAP_STEPS`` median
    steps and ``GAP_MIN_S`` s (from the report's tracks when ``dataset`` is None)."""
    paths: dict[str, list[tuple[NDArray, NDArray]]] = {}
    if dataset is not None:
        log = dataset.log
        run_of = log.meta.get("run", {})
        robots = np.asarray(log.robot)
        for robot in dict.fromkeys(robots.tolist()):
            sel = robots == robot
            paths.setdefault(run_of.get(robot, robot), []).append((log.t[sel], log.xy[sel]))
    else:
        for rid, entry in tracks.items():
            trk = entry["track"]
            paths.setdefault(rid.rsplit("/", 1)[0], []).append((trk.t, trk.xy))
    out: dict[str, NDArray] = {}
    for run, parts in paths.items():
        t = np.concatenate([p[0] for p in parts]).astype(float)
        xy = np.concatenate([p[1] for p in parts])[:, :2].astype(float)
        order = np.argsort(t, kind="stable")
        t, xy = t[order], xy[order]
        dt = np.diff(t)
        step = float(np.median(dt[dt > 0])) if np.any(dt > 0) else 1.0
        gaps = np.flatnonzero(dt > max(GAP_STEPS * step, GAP_MIN_S)) + 1
        out[run] = np.insert(xy, gaps, np.nan, axis=0)
    return out


def _clamp(s: NDArray, e: NDArray, lo: NDArray, hi: NDArray) -> tuple[NDArray, bool]:
    """``e`` if inside the box ``[lo, hi]``, else where the segment ``s → e`` leaves it
    (``s`` inside); and whether ``e`` was outside."""
    if np.all(e >= lo) and np.all(e <= hi):
        return e, False
    d = e - s
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(d > 0, (hi - s) / d, np.where(d < 0, (lo - s) / d, np.inf))
    return s + float(np.clip(np.min(f), 0.0, 1.0)) * d, True


def _source_labels(sources: Mapping[str, NDArray]) -> list[tuple[NDArray, str]]:
    """One label per surveyed position: co-located sources share it (ids joined)."""
    groups: dict[tuple[float, float], list[str]] = {}
    for sid, s in sources.items():
        groups.setdefault((round(float(s[0]), 1), round(float(s[1]), 1)), []).append(sid)
    return [(np.array(k), " / ".join(v)) for k, v in groups.items()]


def _label_offset(
    p: NDArray, text: str, fsize: float, right: bool,
    placed: list[tuple[float, float, float, float]],
) -> tuple[float, float, str]:
    """A label offset (points) and alignment for a label at ``p`` (points) that
    overlaps none of the boxes ``placed`` (the first candidate if all do); the
    chosen box is added to ``placed``. Greedy, with the text's size estimated."""
    w, h = 0.55 * fsize * len(text), 1.25 * fsize
    sides = (right, not right)
    cands = [(side, dy) for dy in (3.0, -h - 2.0, h + 4.0, -2 * h - 3.0) for side in sides]
    best = None
    for side, dy in cands:
        x0 = p[0] + (5.0 if side else -5.0 - w)
        box = (x0, p[1] + dy, x0 + w, p[1] + dy + h)
        if best is None:
            best = (side, dy, box)
        if not any(box[0] < b[2] and b[0] < box[2] and box[1] < b[3] and b[1] < box[3]
                   for b in placed):
            best = (side, dy, box)
            break
    side, dy, box = best
    placed.append(box)
    return (5.0 if side else -5.0), dy, ("left" if side else "right")


# --- the map ----------------------------------------------------------------------
def _draw_map(report: Mapping[str, Any], dataset: Any):
    from matplotlib.lines import Line2D

    tracks = _tracks(report)
    methods = _methods(report, tracks)
    walls = None if dataset is None else getattr(dataset, "walls", None)
    W = None if walls is None or not np.size(walls) else np.asarray(walls, float)[:, :2]
    paths = _run_paths(dataset, tracks)

    # surveyed sources: every source of the data set, the evaluated ones filled
    sources: dict[str, NDArray] = {}
    if dataset is not None:
        sources = {str(k): np.asarray(v, dtype=float)[:2]
                   for k, v in dataset.log.meta["sources"].items()}
    for entry in tracks.values():
        sources.setdefault(str(entry["source"]), _truth(entry, report))
    evaluated = {str(e["source"]) for e in tracks.values()}
    finals = [(entry, m, np.asarray(entry["estimates"][m], dtype=float)[-1, :2])
              for entry in tracks.values() for m in methods if m in entry["estimates"]]
    finals = [(entry, m, e) for entry, m, e in finals if np.all(np.isfinite(e))]

    # view: the paths, sources and walls; estimates far off widen it by ≤ half the extent
    base = [np.array(list(sources.values())), *paths.values()]
    if W is not None:
        base.append(W)
    B = np.concatenate(base)
    B = B[np.all(np.isfinite(B), axis=1)]
    lo, hi = B.min(axis=0), B.max(axis=0)
    span = max(float(np.max(hi - lo)), 1.0)
    if finals:
        E = np.array([e for _, _, e in finals])
        lo = np.maximum(np.minimum(lo, E.min(axis=0)), lo - 0.5 * span)
        hi = np.minimum(np.maximum(hi, E.max(axis=0)), hi + 0.5 * span)
    pad = 0.03 * max(float(np.max(hi - lo)), 1.0)
    lo, hi = lo - pad, hi + pad
    big = len(sources) > 15 or span > 200.0

    aspect = float((hi[1] - lo[1]) / (hi[0] - lo[0]))
    ax_w = 8.8 if big else 6.6
    fig = new_figure(ax_w + 3.2, float(np.clip(ax_w * aspect, 3.5, 9.0)) + 1.0)
    ax, lax = fig.subplots(1, 2, width_ratios=[ax_w, 3.0])  # map | legend
    lax.set_axis_off()
    handles: list = []
    if W is not None:
        ax.plot(W[:, 0], W[:, 1], color="k", linewidth=1.4, zorder=2)  # NaN rows: breaks
        handles.append(Line2D([], [], color="k", linewidth=1.4, label="walls"))
    styles = ("-", "--", ":", "-.")
    for j, (run, xy) in enumerate(paths.items()):
        ls = styles[j % len(styles)]
        ax.plot(xy[:, 0], xy[:, 1], color="0.35", linewidth=0.8, linestyle=ls, alpha=0.75,
                marker=".", markersize=1.5, zorder=4)  # dots: isolated rows stay visible
        handles.append(Line2D([], [], color="0.35", linewidth=0.9, linestyle=ls,
                              label=f"platform path, run {run}"))

    ms = 3.8 if big else 6.5
    clipped = False
    for entry, m, e in finals:
        s = _truth(entry, report)
        e, out = _clamp(s, e, lo, hi)
        clipped |= out
        c = method_color(m)
        if m != "baseline-strongest":  # on the path by construction: a marker is enough
            ax.plot([s[0], e[0]], [s[1], e[1]], color=c, linewidth=0.5 if big else 0.6,
                    alpha=0.45 if big else 0.6, zorder=3)
        ax.plot(*e, method_marker(m), color="white" if out else c, markeredgecolor=c if out
                else "k", markeredgewidth=1.0 if out else 0.3,
                markersize=ms * (0.8 if m == "baseline-strongest" else 1.0), alpha=0.9,
                zorder=5)
    for m in methods:
        lab = f"{m} final estimate" + (" (oracle-ish)" if m == "batch-ls" else "")
        handles.append(Line2D([], [], marker=method_marker(m), color=method_color(m),
                              markeredgecolor="k", markeredgewidth=0.3,
                              linestyle="none" if m == "baseline-strongest" else "-",
                              linewidth=0.6, label=lab))
    if clipped:
        handles.append(Line2D([], [], marker="o", color="white", markeredgecolor="0.3",
                              linestyle="none", label="hollow: estimate beyond the frame,\n"
                              "drawn at the edge on its line"))

    star = 9.0 if big else 14.0
    centre = B.mean(axis=0)
    for sid, s in sources.items():
        ax.plot(*s, marker="*", color="red" if sid in evaluated else "white",
                markeredgecolor="darkred", markeredgewidth=0.6, markersize=star,
                linestyle="none", zorder=6)
    fsize = 5.5 if big else 8.0
    pts_per_m = ax_w * 72.0 / float(hi[0] - lo[0])  # ≈ the final scale (equal aspect)
    placed: list[tuple[float, float, float, float]] = []
    for s, text in _source_labels(sources):
        right = s[0] >= centre[0]  # labels point away from the middle of the map
        dx, dy, ha = _label_offset(s * pts_per_m, text, fsize, right, placed)
        ax.annotate(text, s, xytext=(dx, dy), textcoords="offset points", ha=ha,
                    va="bottom", zorder=7, color="darkred", fontsize=fsize)
    handles.append(Line2D([], [], marker="*", color="red", markeredgecolor="darkred",
                          linestyle="none", markersize=10, label="true source (surveyed)"))
    if len(evaluated) < len(sources):
        handles.append(Line2D([], [], marker="*", color="white", markeredgecolor="darkred",
                              linestyle="none", markersize=10, label="source not evaluated"))

    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m, local frame)")
    ax.set_ylabel("y (m, local frame)")
    ax.grid(True, alpha=0.25)
    n_runs = len({rid.rsplit("/", 1)[0] for rid in tracks})
    fig.suptitle(f"{_label(report)}: sources and final estimates", fontsize="medium")
    ax.set_title(f"{len(sources)} surveyed sources, {len(evaluated)} evaluated in {n_runs} "
                 "run(s); a line joins a true source to each estimate of it",
                 fontsize="small")
    lax.legend(handles=handles, loc="upper left", fontsize="small", frameon=False,
               borderaxespad=0.0)
    return fig


def plot_map(report: Mapping[str, Any], dataset: Any, path: str | os.PathLike) -> Path:
    """The data set from above, with every method's final estimate of each source.

    ``report`` from :func:`gmfloc.studies.real.evaluate_dataset` with
    ``keep_tracks=True``; ``dataset`` the :class:`~gmfloc.radio.datasets.Dataset` it was
    run on (walls, each run's platform path — broken over long time gaps — and
    every surveyed source; ``None``: only the evaluated tracks are drawn). Each
    evaluated (run, source) pair gives one final estimate per method, joined to
    the true source by a thin line of the method's colour (``baseline-strongest``,
    on the path by construction, gets a marker only). Co-located sources share a
    label; sources not evaluated are hollow stars. Equal aspect; estimates far
    off widen the view by at most half the data set's extent per side, beyond
    that they are drawn hollow at the frame's edge. Returns ``path``.
    """
    return save_figure(_draw_map(report, dataset), path)


# --- error over time ---------------------------------------------------------------
AXES = ("steps", "time")


def _normalised_errors(
    tracks: Mapping[str, Any], report: Mapping[str, Any], method: str, grid: NDArray,
    axis: str,
) -> tuple[NDArray, list[float]]:
    """``(T, G)`` errors of ``method`` on the normalised grid (fraction of the track's
    steps or of its duration), one row per track, and each track's duration (s)."""
    rows, durations = [], []
    for entry in tracks.values():
        if method not in entry["estimates"]:
            continue
        trk = entry["track"]
        err = np.linalg.norm(np.asarray(entry["estimates"][method], dtype=float)[:, :2]
                             - _truth(entry, report)[None], axis=1)
        t = np.asarray(trk.t, dtype=float) - float(trk.t[0])
        durations.append(float(t[-1]) if len(t) else 0.0)
        u = np.arange(len(t), dtype=float) if axis == "steps" else t
        if len(u) < 2 or u[-1] <= 0:
            rows.append(np.full(grid.shape, err[-1] if len(err) else np.nan))
        else:
            rows.append(np.interp(grid, u / u[-1], err))
    return (np.array(rows) if rows else np.zeros((0, grid.size))), durations


def _draw_error_vs_time(report: Mapping[str, Any], axis: str = "steps"):
    if axis not in AXES:
        raise GmflocError(f"axis: expected one of {list(AXES)}, got {axis!r}")
    tracks = _tracks(report)
    methods = _methods(report, tracks)
    grid = np.linspace(0.0, 1.0, TIME_GRID)
    data = {m: _normalised_errors(tracks, report, m, grid, axis) for m in methods}
    data = {m: v for m, v in data.items() if v[0].shape[0]}
    if not data:
        raise GmflocError("report['tracks']: no method has estimates to plot")
    durations = next(iter(data.values()))[1]
    panels = [m for m in data if m != "batch-ls"]  # batch-ls: a constant, overlay only
    n = len(panels) + 1
    ncols = n if n <= 2 else (2 if n == 4 else 3)
    nrows = -(-n // ncols)
    fig = new_figure(4.0 * ncols + 0.5, 3.1 * nrows + 1.0)
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=True, sharey=True).ravel()
    stats = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns
        for m, (E, _) in data.items():
            stats[m] = (np.nanmedian(E, axis=0), *np.nanpercentile(E, [25.0, 75.0], axis=0))
        # error axis: twice the highest upper quartile (≤ the 99th percentile of all errors)
        allE = np.concatenate([E.ravel() for E, _ in data.values()])
        q3 = max(float(np.nanmax(v[2])) for v in stats.values())
        top = min(2.0 * q3, float(np.nanpercentile(allE, 99.0))) * 1.05
        top = top if np.isfinite(top) and top > 0 else 1.0
        for ax, m in zip(axes, panels, strict=False):
            E, c = data[m][0], method_color(m)
            med, lo, hi = stats[m]
            alpha = float(np.clip(6.0 / E.shape[0], 0.12, 0.5))
            for row in E:
                ax.plot(grid, row, color=c, linewidth=0.6, alpha=alpha, zorder=2)
            ax.fill_between(grid, lo, hi, color=c, alpha=0.18, linewidth=0, zorder=1)
            ax.plot(grid, med, color="k", linewidth=3.2, zorder=3)
            ax.plot(grid, med, color=c, linewidth=2.0, zorder=4)
            mean = (report.get("summary") or {}).get(m, {}).get("mean_error_m")
            extra = "" if mean is None else f", mean {mean:.2f} m"
            ax.set_title(f"{m}: {E.shape[0]} tracks{extra}", fontsize="small")
    ax = axes[len(panels)]
    for m, (med, _lo, _hi) in stats.items():
        lab = f"{m} (oracle-ish)" if m == "batch-ls" else m
        ax.plot(grid, med, color=method_color(m), linewidth=2.0,
                linestyle="--" if m in REFERENCE_STYLE else "-", label=lab)
    ax.set_title("medians over tracks, all methods", fontsize="small")
    ax.legend(fontsize="x-small", loc="best")
    for a in axes[n:]:
        a.set_visible(False)
    xlabel = ("fraction of the run's steps, k / K" if axis == "steps"
              else "fraction of the run's duration, t / T")
    for i, a in enumerate(axes[:n]):
        a.grid(True, alpha=0.3)
        a.set_xlim(0.0, 1.0)
        a.set_ylim(0.0, top)
        if i % ncols == 0:
            a.set_ylabel("error ‖ŝ − s‖ (m)")
        if i >= n - ncols:
            a.set_xlabel(xlabel)
            a.xaxis.set_tick_params(labelbottom=True)
    d = np.array(durations)
    fig.suptitle(f"{_label(report)}: position error over each run\n"
                 f"thin: one (run, source) track; bold: median over tracks, band 25–75 %; "
                 f"runs last {_duration(d.min())} to {_duration(d.max())}", fontsize="medium")
    return fig


def _duration(s: float) -> str:
    """``"45 s"``, ``"12 min"``, ``"3.2 h"``, ``"77 days"``."""
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    if s < 172800:
        return f"{s / 3600:.1f} h"
    return f"{s / 86400:.0f} days"


def plot_error_vs_time(
    report: Mapping[str, Any], path: str | os.PathLike, *, axis: str = "steps"
) -> Path:
    """Position error ``‖ŝ_k − s‖`` (m) of each method over each run.

    Runs differ in length, so each track is put on a common axis from 0 (start)
    to 1 (end): ``axis="steps"`` (default) the fraction ``k / K`` of its steps,
    ``"time"`` the fraction ``t / T`` of its duration (the same for regularly
    sampled runs; steps keep runs with long pauses — days, in the POWDER log —
    readable). The title gives the range of durations. One panel per method: a
    thin line per (run, source) track, the bold median over tracks and its
    25–75 % band; a last panel overlays every method's median (references
    dashed; ``batch-ls``, a constant per source, appears only there). The error
    axis stops at twice the highest upper quartile. Returns ``path``.
    """
    return save_figure(_draw_error_vs_time(report, axis), path)


# --- summary bars -----------------------------------------------------------------
def _draw_summary_bars(report: Mapping[str, Any]):
    _tracks(report)
    summary = report.get("summary") or {}
    methods = list(summary)
    if not methods:
        raise GmflocError("report: has no 'summary' of methods to plot")
    per_source = report.get("sources") or {}
    fig = new_figure(max(5.5, 1.25 * len(methods) + 3.0), 4.8)
    ax = fig.add_subplot()
    rng = np.random.default_rng(0)  # jitter of the dots only
    x = np.arange(len(methods))
    top = 0.0
    for i, m in enumerate(methods):
        v = summary[m].get("mean_error_m")
        c = method_color(m)
        oracle = m == "batch-ls"
        if v is not None:
            ax.bar(i, v, width=0.65, color="white" if oracle else c, edgecolor=c if not oracle
                   else "k", hatch="///" if oracle else None, alpha=1.0 if oracle else 0.75,
                   linewidth=1.0, zorder=2)
            ax.annotate(f"{v:.2f} m", (i, v), xytext=(0, 3), textcoords="offset points",
                        ha="center", va="bottom", fontsize="small", zorder=5,
                        bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none",
                              "alpha": 0.8})
            top = max(top, v)
        else:
            ax.annotate("n/a", (i, 0), xytext=(0, 3), textcoords="offset points",
                        ha="center", fontsize="small", color="0.4")
        pts = np.array([r[m]["mean_error_m"] for r in per_source.values()
                        if m in r and r[m].get("mean_error_m") is not None], dtype=float)
        if pts.size:
            ax.plot(i + rng.uniform(-0.2, 0.2, pts.size), pts, "o", color="k",
                    markersize=3, alpha=0.55, markeredgecolor="none", zorder=4)
            top = max(top, float(pts.max()))
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    ax.set_xticks(x, [f"{m}\n(oracle-ish)" if m == "batch-ls" else m for m in methods])
    ax.set_xlim(-0.6, len(methods) - 0.4)
    ax.set_ylim(0.0, 1.1 * top if top > 0 else 1.0)
    ax.set_ylabel("time-averaged position error (m)")
    ax.grid(True, axis="y", alpha=0.3)
    handles = [Patch(facecolor="0.6", alpha=0.75, label="mean over sources"),
               Line2D([], [], marker="o", color="k", alpha=0.55, linestyle="none",
                      markersize=4, label=f"one source ({len(per_source)})")]
    if "batch-ls" in methods:
        handles.append(Patch(facecolor="white", edgecolor="k", hatch="///",
                             label=f"batch-ls: {_ORACLE_NOTE}"))
    fig.legend(handles=handles, fontsize="small", loc="outside lower center",
               ncols=len(handles), frameon=False)
    ax.set_title(f"{_label(report)}: error per method", fontsize="medium")
    return fig


def plot_summary_bars(report: Mapping[str, Any], path: str | os.PathLike) -> Path:
    """Bars of each method's time-averaged error (``report["summary"][m]["mean_error_m"]``,
    m), the value written on each bar, each source's own value as a dot
    (``report["sources"][sid][m]["mean_error_m"]``). The ``batch-ls`` bar is hatched
    and labelled oracle-ish: it fits all readings of the source at once and
    calibrates itself on them. Returns ``path``."""
    return save_figure(_draw_summary_bars(report), path)


def plot_dataset(
    report: Mapping[str, Any], dataset: Any, out_dir: str | os.PathLike
) -> list[Path]:
    """Write :data:`FIGURES` (``map.png``, ``error_vs_time.png``, ``errors.png``) of one
    evaluated data set into ``out_dir`` (created if missing); return their paths."""
    _tracks(report)  # fail before creating anything
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [plot_map(report, dataset, out / FIGURES[0]),
            plot_error_vs_time(report, out / FIGURES[1]),
            plot_summary_bars(report, out / FIGURES[2])]
