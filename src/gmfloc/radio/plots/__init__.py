"""Figures of radio-source localisation: plain arrays in, PNG (or GIF) file out.

A robot measures the SNR of a hidden radio and localises it; SNR gives a range
only (and an ambiguous one: LOS and NLOS give the same SNR at different
distances), so the belief over the 2-D source position is often a *ring*. The
figures of the radio application:

* :func:`plot_environment` (:mod:`.maps`) — the test environment: the floor
  plan's walls, the allowed exploration area, the start box, each robot's track,
  each true source (red star) and every filter's final estimate (one marker and
  colour per filter, a thin line to the source it should have found).
* :func:`plot_error_vs_time`, :func:`plot_violins`, :func:`plot_error_time_scatter`
  (:mod:`.stats`) — across runs: the position error over time per filter, violins
  of the per-run average error and iteration time, error vs iteration time with
  means and 2σ ellipses per scenario and pooled.
* :func:`plot_belief_snapshots` (:mod:`.beliefs`) — the PDF approximation by PF,
  PGM and GMF on one ring-shaped belief: a grid (rows: times, columns: filters)
  that shows each belief the way it is represented.
* :func:`animate_belief` (:mod:`.beliefs`) — beyond the paper: an animated GIF of
  one belief (typically the GMF density) over a run, with the robot moving.

Helpers: :data:`FILTER_COLORS` / :func:`filter_color` (one colour per filter name
in every figure), :func:`cov_ellipse` (points of a ``k``-σ ellipse) in
:mod:`.style`; :func:`density_grid` (a mixture density on a grid, vectorised and
chunked) in :mod:`.beliefs`; the input checks in :mod:`.checks`.

Every figure is a bare :class:`matplotlib.figure.Figure` (:mod:`gmfloc.figures`)
on the Agg canvas (no ``pyplot``, no display needed) and every file is written
atomically (a temporary file in the same directory, then :func:`os.replace`).
Each ``plot_*`` function is a thin wrapper around a ``draw_*`` function that
returns the Figure (the tests inspect it) and writes it with
:func:`gmfloc.figures.save_figure`. Bad input raises :class:`~gmfloc.errors.GmflocError`
(a ``ValueError``) naming the argument.
"""

from __future__ import annotations

from gmfloc.radio.plots.beliefs import (
    MAX_ELLIPSES,
    MAX_PARTICLES,
    PAIR_BUDGET,
    TILE,
    animate_belief,
    build_animation,
    density_grid,
    draw_belief_snapshots,
    plot_belief_snapshots,
)
from gmfloc.radio.plots.maps import draw_environment, plot_environment
from gmfloc.radio.plots.stats import (
    draw_error_time_scatter,
    draw_error_vs_time,
    draw_violins,
    plot_error_time_scatter,
    plot_error_vs_time,
    plot_violins,
)
from gmfloc.radio.plots.style import (
    FALLBACK_COLORS,
    FILTER_COLORS,
    FILTER_MARKERS,
    cov_ellipse,
    filter_color,
)

__all__ = [
    "FALLBACK_COLORS",
    "FILTER_COLORS",
    "FILTER_MARKERS",
    "MAX_ELLIPSES",
    "MAX_PARTICLES",
    "PAIR_BUDGET",
    "TILE",
    "animate_belief",
    "build_animation",
    "cov_ellipse",
    "density_grid",
    "draw_belief_snapshots",
    "draw_environment",
    "draw_error_time_scatter",
    "draw_error_vs_time",
    "draw_violins",
    "filter_color",
    "plot_belief_snapshots",
    "plot_environment",
    "plot_error_time_scatter",
    "plot_error_vs_time",
    "plot_violins",
]
