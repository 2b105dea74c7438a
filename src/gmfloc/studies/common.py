"""What every Monte Carlo study shares: seeds and tables.

(Options and their checks are the filter registry's:
:func:`gmfloc.filters.resolve_options`, :func:`gmfloc.filters.check_setup`.)

- :func:`data_seed` / :func:`filter_seed` — the child seeds of one run: the data
  get ``spawn_key + (0,)``, filter ``name`` gets ``spawn_key + (1, crc32(name))``,
  so a filter's draws do not depend on which other filters run;
- :func:`bound_seed` — the seed of a study's posterior Cramér–Rao bound: ``spawn_key +
  (2³¹ − 1,)``, apart from every run's and filter's;
- :func:`add_bound_ratios` / :func:`bound_cell` — a filter's RMSE over the bound's, and
  the table cell showing it;
- :func:`markdown_table` — an aligned markdown table (first column left-aligned);
- :func:`nees_coverage` — a track's mean NEES and coverage of the 95 % ellipse;
- :func:`study_model` — the filters' radio model of a simulated study from its parameters
  (``"walls": true`` the map-aware model on the scenario's floor plan).
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gmfloc.errors import GmflocError
from gmfloc.files import finite_or_none
from gmfloc.models.radio import RadioSNR
from gmfloc.models.walls import WithWalls

__all__ = ["CHI2_2_95", "add_bound_ratios", "bound_cell", "bound_seed", "data_seed",
           "filter_seed", "markdown_table", "nees_coverage", "study_model"]

#: the spawn key of the bound's seed (no run or filter seed ends with it)
_BOUND_KEY = 2**31 - 1


def filter_seed(seed_seq: np.random.SeedSequence, name: str) -> np.random.SeedSequence:
    """The seed of filter ``name`` within a run: ``spawn_key + (1, crc32(name))``."""
    key = (*seed_seq.spawn_key, 1, zlib.crc32(name.encode()))
    return np.random.SeedSequence(seed_seq.entropy, spawn_key=key)


def data_seed(seed_seq: np.random.SeedSequence) -> np.random.SeedSequence:
    """The seed of a run's simulated data: ``spawn_key + (0,)``."""
    return np.random.SeedSequence(seed_seq.entropy, spawn_key=(*seed_seq.spawn_key, 0))


def bound_seed(seed_seq: np.random.SeedSequence) -> np.random.SeedSequence:
    """The seed of the bound beside the runs of ``seed_seq``: ``spawn_key + (2³¹ − 1,)``."""
    return np.random.SeedSequence(seed_seq.entropy, spawn_key=(*seed_seq.spawn_key, _BOUND_KEY))


def add_bound_ratios(m: dict, terminal_m: float, time_avg_m: float) -> dict:
    """``m`` (one filter's metrics, with ``terminal_rmse_m`` and ``armse_m``) with
    ``terminal_x_bound`` / ``armse_x_bound``: each over the bound's (``None`` if not finite)."""
    for key, ref, out in (("terminal_rmse_m", terminal_m, "terminal_x_bound"),
                          ("armse_m", time_avg_m, "armse_x_bound")):
        m[out] = None if m[key] is None else finite_or_none(m[key] / ref)
    return m


def bound_cell(m: dict) -> str:
    """The "× bound" table cell of one filter's metrics: ``terminal / ARMSE`` ratios."""
    return " / ".join("nan" if m.get(k) is None else f"{m[k]:.2f}"
                      for k in ("terminal_x_bound", "armse_x_bound"))


def markdown_table(rows: Sequence[Sequence[str]]) -> str:
    """``rows[0]`` is the header; the first column is left-aligned, the rest right."""
    ncol = len(rows[0])
    widths = [max(len(r[j]) for r in rows) for j in range(ncol)]

    def line(cells: Sequence[str]) -> str:
        parts = [
            c.ljust(w) if j == 0 else c.rjust(w)
            for j, (c, w) in enumerate(zip(cells, widths, strict=True))
        ]
        return "| " + " | ".join(parts) + " |"

    sep = "|" + "|".join(
        ("-" * (w + 2)) if j == 0 else ("-" * (w + 1) + ":") for j, w in enumerate(widths)
    ) + "|"
    return "\n".join([line(rows[0]), sep, *(line(r) for r in rows[1:])])


#: χ²₂(0.95): the squared Mahalanobis radius of the 2-D 95 % ellipse, ``−2 ln 0.05``
CHI2_2_95 = -2.0 * math.log(0.05)


def nees_coverage(est: NDArray, cov: NDArray, truth: NDArray) -> tuple[float, float]:
    """``(mean_nees, coverage95)`` of estimates ``est`` (K, 2) with covariances ``cov``
    (K, 2, 2) against ``truth`` (2,) or per step (K, 2), metres: ``ε_k = e_kᵀ P_k⁻¹ e_k``,
    ``e_k = est_k − truth_k``; ``mean_nees`` the mean of ``ε_k`` (a singular or
    non-finite ``P_k`` counts as ``ε_k = inf``: the mean is then ``inf``), ``coverage95``
    the fraction of steps with ``ε_k ≤`` :data:`CHI2_2_95`."""
    est = np.asarray(est, dtype=float)
    e = est - np.broadcast_to(np.asarray(truth, dtype=float)[..., :2], est.shape)
    P = np.asarray(cov, dtype=float)
    a, b, d = P[:, 0, 0], 0.5 * (P[:, 0, 1] + P[:, 1, 0]), P[:, 1, 1]
    det = a * d - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        nees = (d * e[:, 0] ** 2 - 2 * b * e[:, 0] * e[:, 1] + a * e[:, 1] ** 2) / det
    bad = ~(np.isfinite(nees) & (det > 0) & (a > 0))
    nees = np.where(bad, np.inf, np.maximum(nees, 0.0))
    return float(nees.mean()), float(np.mean(nees <= CHI2_2_95))


def study_model(model_params: Mapping[str, Any] | None, floorplan: Any,
                defaults: Mapping[str, Any] | None = None) -> RadioSNR:
    """The filters' model of a simulated study: :class:`~gmfloc.models.radio.RadioSNR` of
    ``defaults`` under ``model_params``, or, with ``"walls": true`` among them (and
    optionally ``"unmapped_prob"``), the map-aware
    :class:`~gmfloc.models.walls.WithWalls` on the scenario's ``floorplan``."""
    params = {**dict(defaults or {}), **dict(model_params or {})}
    walls = params.pop("walls", False)
    if not isinstance(walls, bool):
        raise GmflocError(f"walls: expected true or false, got {walls!r}")
    if not walls:
        return RadioSNR(**params)
    if floorplan is None:
        raise GmflocError("walls: the map-aware model needs the scenario's floor plan")
    return WithWalls(floorplan, **params)
