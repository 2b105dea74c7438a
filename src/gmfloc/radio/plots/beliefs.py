"""Beliefs over the 2-D source position: density grids, snapshot grids, an animation.

:func:`density_grid` evaluates a mixture density on a grid (vectorised, chunked,
components pruned per tile); :func:`plot_belief_snapshots` shows each belief the way
it is represented — the PF as particles, a PGM as the 2σ ellipses of its few
clustered components, the GMF (thousands of components) as its density on a grid,
where the ring is visible; :func:`animate_belief` writes an animated GIF of one
belief over a run, with the robot moving.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import GmflocError, check_positive_int
from gmfloc.figures import new_figure, save_figure
from gmfloc.files import atomic_path
from gmfloc.filters.base import Mixture
from gmfloc.numerics.gaussian import logsumexp, mixture_log_pdf
from gmfloc.radio.plots.checks import (
    check_box,
    check_mapping,
    check_mixture,
    check_track,
    check_walls,
    check_xy,
)
from gmfloc.radio.plots.maps import draw_walls
from gmfloc.radio.plots.style import SOURCE_STYLE, ellipse_points, filter_color

__all__ = [
    "MAX_ELLIPSES",
    "MAX_PARTICLES",
    "PAIR_BUDGET",
    "TILE",
    "animate_belief",
    "build_animation",
    "density_grid",
    "draw_belief_snapshots",
    "plot_belief_snapshots",
]


#: Largest number of (grid point, component) pairs evaluated at once by
#: :func:`density_grid` (about 100 bytes each in :func:`mixture_log_pdf`: ≈ 100 MB).
PAIR_BUDGET = 1_000_000


#: Mixtures with covariances and at most this many components are drawn as ellipses.
MAX_ELLIPSES = 200


#: At most this many particles are drawn per panel.
MAX_PARTICLES = 3000


#: Side (grid points) of the tiles over which :func:`density_grid` prunes components.
TILE = 8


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
    mix = check_mixture("mixture", mixture)
    if mix.covs is None:
        raise GmflocError("mixture: point masses (covs=None) have no density; "
                          "draw the particles instead")
    xmin, ymin, xmax, ymax = check_box("box", box)
    n = check_positive_int("n", n, minimum=2)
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
    polys = ellipse_points(mix.means[order], mix.covs[order], nsig, 73)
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
    s = check_mapping(name, snap)
    missing = [k for k in ("time", "robot_xy", "track", "source", belief_key) if k not in s]
    if missing:
        raise GmflocError(f"{name}: missing key(s) {missing}")
    t = float(s["time"])
    if not np.isfinite(t):
        raise GmflocError(f"{name}['time']: expected a finite time in s, got {s['time']!r}")
    out = {"time": t, "robot_xy": check_xy(f"{name}['robot_xy']", s["robot_xy"]),
           "track": check_track(f"{name}['track']", s["track"]),
           "source": check_xy(f"{name}['source']", s["source"])}
    if belief_key == "beliefs":
        out["beliefs"] = {str(f): check_mixture(f"{name}['beliefs'][{f!r}]", b)
                          for f, b in check_mapping(f"{name}['beliefs']", s["beliefs"]).items()}
    else:
        out["belief"] = check_mixture(f"{name}['belief']", s["belief"])
    return out


def _snapshot_list(name: str, value: object, belief_key: str) -> list[dict[str, Any]]:
    if isinstance(value, str | bytes | Mapping) or not isinstance(value, Sequence):
        raise GmflocError(f"{name}: expected a list of dicts, got {type(value).__name__}")
    if len(value) == 0:
        raise GmflocError(f"{name}: expected a non-empty list")
    return [_snapshot(f"{name}[{i}]", s, belief_key) for i, s in enumerate(value)]


def _draw_scene(ax, walls: NDArray, snap: dict[str, Any]) -> None:
    """Walls (thin grey), the track so far, the robot and the true source."""
    draw_walls(ax, walls, color="0.45", lw=0.8)
    tr = snap["track"]
    if tr.shape[0]:
        ax.plot(tr[:, 0], tr[:, 1], color="k", linewidth=0.8, alpha=0.7, zorder=5)
    ax.plot(*snap["robot_xy"], "o", color="white", markeredgecolor="k", markersize=6, zorder=6)
    ax.plot(*snap["source"], markersize=13, zorder=7, **SOURCE_STYLE)


def _legend_handles(kinds: set[str]) -> list:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    h = [Line2D([], [], color="0.45", linewidth=0.8, label="walls"),
         Line2D([], [], color="k", linewidth=0.8, alpha=0.7, label="robot track so far"),
         Line2D([], [], marker="o", color="white", markeredgecolor="k", linestyle="none",
                label="robot"),
         Line2D([], [], linestyle="none", markersize=11, label="true source", **SOURCE_STYLE)]
    if "particles" in kinds:
        h.append(Line2D([], [], marker=".", color="0.3", linestyle="none",
                        label="particles (size ∝ √weight)"))
    if "ellipses" in kinds:
        h.append(Line2D([], [], color="0.3", marker="o", markersize=4,
                        label="components: mean and 2σ ellipse (width ∝ weight)"))
    if "density" in kinds:
        h.append(Patch(color="0.55", label="mixture density (√ colour scale, dark: high)"))
    return h


def draw_belief_snapshots(
    snapshots: Sequence[Mapping[str, Any]],
    *,
    walls: ArrayLike | None = None,
    title: str = "Radio source localisation: belief of each filter over time",
    box: Sequence[float] | None = None,
    grid_n: int = 150,
    max_ellipses: int = MAX_ELLIPSES,
):
    snaps = _snapshot_list("snapshots", snapshots, "beliefs")
    W = check_walls(walls)
    grid_n = check_positive_int("grid_n", grid_n, minimum=2)
    names: list[str] = []
    for s in snaps:
        names += [f for f in s["beliefs"] if f not in names]
    view = check_box("box", box) if box is not None else _view_box(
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
                    im = _draw_density(ax, mix, view, grid_n, color)
                    bar = fig.colorbar(im, ax=ax, fraction=0.046, pad=0.02)
                    bar.set_label("density (1/m²)", fontsize="x-small")
                    bar.ax.tick_params(labelsize="x-small")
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
    """How each filter represents its belief, at a few times.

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
    fig = draw_belief_snapshots(snapshots, walls=walls, title=title, box=box, grid_n=grid_n,
                                 max_ellipses=max_ellipses)
    return save_figure(fig, path)


def build_animation(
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
    """``(fig, anim, n_frames)``: the animation of :func:`animate_belief` as a
    :class:`matplotlib.animation.FuncAnimation` (to show or save with any writer)."""
    from matplotlib.animation import FuncAnimation

    fig, update, n = _animation_frames(frames, walls=walls, fps=fps, title=title, box=box,
                                       grid_n=grid_n, max_frames=max_frames,
                                       filter_name=filter_name)
    anim = FuncAnimation(fig, update, frames=n, interval=1000.0 / fps, blit=False,
                         repeat=False, cache_frame_data=False)
    return fig, anim, n


def _animation_frames(
    frames: Sequence[Mapping[str, Any]],
    *,
    walls: ArrayLike | None,
    fps: float,
    title: str,
    box: Sequence[float] | None,
    grid_n: int,
    max_frames: int,
    filter_name: str,
):
    """``(fig, update, n_frames)``: the laid-out figure and ``update(i)``, which draws
    frame ``i``'s belief into it and returns the artists it changed."""
    from matplotlib.colors import PowerNorm
    from matplotlib.ticker import FixedLocator

    if not (np.isfinite(fps) and fps > 0):
        raise GmflocError(f"fps: expected a positive frame rate, got {fps!r}")
    max_frames = check_positive_int("max_frames", max_frames)
    grid_n = check_positive_int("grid_n", grid_n, minimum=2)
    if isinstance(frames, str | bytes | Mapping) or not isinstance(frames, Sequence):
        raise GmflocError(f"frames: expected a list of dicts, got {type(frames).__name__}")
    if len(frames) == 0:
        raise GmflocError("frames: expected a non-empty list")
    idx = np.unique(np.linspace(0, len(frames) - 1, min(len(frames), max_frames)).round())
    snaps = [_snapshot(f"frames[{int(i)}]", frames[int(i)], "belief") for i in idx]
    W = check_walls(walls)
    view = check_box("box", box) if box is not None else _view_box(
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
    draw_walls(ax, W, color="0.45", lw=0.8)
    (track,) = ax.plot([], [], color="k", linewidth=0.8, alpha=0.7, zorder=5,
                       label="robot track")
    (robot,) = ax.plot([], [], "o", color="white", markeredgecolor="k", markersize=6, zorder=6,
                       label="robot")
    (source,) = ax.plot([], [], markersize=13, zorder=7, linestyle="none", label="true source",
                        **SOURCE_STYLE)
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

    return fig, update, len(snaps)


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
    :func:`plot_belief_snapshots`). Drawn on an Agg figure by blitting (the ticks and
    labels are drawn once; each frame redraws the belief, the track, the robot, the source,
    the title and what lies over the belief) and written by Pillow to a temporary file next
    to ``path``, which then replaces ``path``. Returns ``path``.
    """
    from PIL import Image

    fig, update, n = _animation_frames(frames, walls=walls, fps=fps, title=title, box=box,
                                       grid_n=grid_n, max_frames=max_frames,
                                       filter_name=filter_name)
    from matplotlib.axis import Axis

    canvas = fig.canvas
    (ax,) = fig.axes
    dynamic = update(0)
    image = dynamic[0]
    # redrawn per frame: what changes, and what lies over the belief image (walls, spines,
    # legend), in drawing order; everything else is the background, drawn once
    dynamic = sorted((a for a in ax.get_children()
                      if a is not ax.patch and not isinstance(a, Axis)
                      and (a in dynamic or a.get_zorder() > image.get_zorder())),
                     key=lambda a: a.get_zorder())
    for artist in dynamic:
        artist.set_animated(True)  # left out of the background
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    size = canvas.get_width_height()
    images = []
    for i in range(n):
        update(i)
        canvas.restore_region(background)
        for artist in dynamic:
            fig.draw_artist(artist)
        images.append(Image.frombuffer("RGBA", size, bytes(canvas.buffer_rgba()),
                                       "raw", "RGBA", 0, 1).convert("RGB"))
    with atomic_path(path, suffix=".gif") as tmp:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:],
                       duration=round(1000.0 / fps), loop=0)
    return Path(path)
