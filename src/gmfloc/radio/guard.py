"""The search area, divergence recovery and tempering around one filter run
(:class:`Guard`, used by :func:`gmfloc.radio.localize.localize_track` and
:class:`gmfloc.radio.tracking.Tracker`; the rules are described in
:mod:`gmfloc.radio.localize`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import GmflocError, check_positive_int
from gmfloc.filters import Filter, filter_step
from gmfloc.filters.fused import radio_predictive_cdf
from gmfloc.numerics.gaussian import logsumexp, mixture_moments
from gmfloc.numerics.kalman import innovation_covariance
from gmfloc.radio.tempering import Tempering, radio_context

__all__ = ["AREA_MARGIN_FRACTION", "AREA_MARGIN_M", "Guard", "Recovery", "WindowPosterior",
           "area_prior", "belief_log_evidence", "default_area", "predictive_score",
           "window_posterior"]

#: the detector's evidence is tempered at most this much (module docstring of
#: :mod:`gmfloc.radio.localize`): a reading at a place visited many times still counts
DETECTOR_MAX_R_SCALE = 2.0

#: the smallest margin (m) :func:`default_area` adds around the walked path
AREA_MARGIN_M = 20.0
#: the margin as a fraction of the path's bounding-box diagonal (the larger one is used)
AREA_MARGIN_FRACTION = 0.5


def default_area(xy: ArrayLike) -> NDArray:
    """The walked path's bounding box ``(xmin, ymin, xmax, ymax)`` grown on every side by
    ``max(AREA_MARGIN_M, AREA_MARGIN_FRACTION · diagonal)`` m (``xy`` (K, 2) m)."""
    p = np.asarray(xy, dtype=float).reshape(-1, 2)
    lo, hi = p.min(axis=0), p.max(axis=0)
    margin = max(AREA_MARGIN_M, AREA_MARGIN_FRACTION * float(np.hypot(*(hi - lo))))
    return np.concatenate([lo - margin, hi + margin])


def area_prior(area: ArrayLike) -> tuple[NDArray, NDArray]:
    """``(centre (2,), diag(half-extents²) (2, 2))`` of the box ``area``."""
    a = np.asarray(area, dtype=float)
    half = 0.5 * (a[2:] - a[:2])
    return 0.5 * (a[:2] + a[2:]), np.diag(half**2)


def _full_prior(filt: Filter, mean2: NDArray, cov2: NDArray) -> tuple[NDArray, NDArray]:
    """A prior for the whole state: ``(mean2, cov2)`` for the position, and the current
    estimate's mean and covariance for the other states (offset, slope)."""
    n = filt.model.n
    if n == 2:
        return mean2, cov2
    m, P = filt.estimate()
    mean, cov = m.copy(), np.zeros((n, n))
    mean[:2], cov[:2, :2], cov[2:, 2:] = mean2, cov2, P[2:, 2:]
    return mean, cov


def _grid(lo: NDArray, hi: NDArray, m: int) -> NDArray:
    """The centres ``(m², 2)`` of an ``m × m`` grid over the box ``[lo, hi]``."""
    ax = [lo[i] + (hi[i] - lo[i]) / m * (np.arange(m) + 0.5) for i in range(2)]
    gx, gy = np.meshgrid(*ax, indexing="ij")
    return np.column_stack([gx.ravel(), gy.ravel()])


def _window_loglik(model: object, readings: Sequence[tuple[int, NDArray, object]],
                   x: NDArray) -> NDArray:
    """``Σ_j log p(z_j | x)`` (M,) of the ``readings`` ``(k, z, context)`` at the states
    ``x`` (M, n)."""
    return sum((model.log_likelihood(z, x, k, ctx) for k, z, ctx in readings),
               np.zeros(x.shape[0]))


class WindowPosterior(NamedTuple):
    """What a window of readings alone says of the source (:func:`window_posterior`)."""

    mean: NDArray  #: (2,) m
    cov: NDArray  #: (2, 2) m²
    log_evidence: float  #: ``log p(readings | s uniform over the area)``


def window_posterior(model: object, readings: Sequence[tuple[int, NDArray, object]],
                     area: NDArray, rest: NDArray, cells: int = 48) -> WindowPosterior:
    """The mean and covariance of ``p(s | readings) ∝ Π_j p(z_j | s)`` over the box
    ``area`` (a uniform prior there): what the recent readings alone say of the source
    position, the proposal a recovery re-draws from; and the readings' evidence under
    that prior, ``log (1/|A|) ∫_A Π_j p(z_j | s) ds``. ``readings`` ``(k, z, context)``;
    the other states (offset, slope) at ``rest``. Computed on a ``cells × cells`` grid
    over the area, then on a second one over the box holding the first grid's
    likelihood within 30 nats of its maximum (the finer cell's spread added; outside that
    box the integrand is below ``e⁻³⁰`` of its peak)."""
    def loglik(pts: NDArray) -> NDArray:
        x = np.empty((pts.shape[0], 2 + rest.size))
        x[:, :2], x[:, 2:] = pts, rest
        return _window_loglik(model, readings, x)

    lo, hi = area[:2], area[2:]
    pts = _grid(lo, hi, cells)
    ll = loglik(pts)
    near = pts[ll > ll.max() - 30.0]
    step = (hi - lo) / cells
    lo, hi = np.maximum(near.min(axis=0) - step, lo), np.minimum(near.max(axis=0) + step, hi)
    pts = _grid(lo, hi, cells)
    ll = loglik(pts)
    mean, cov = mixture_moments(ll, pts)  # the grid's weighted moments
    cell = (hi - lo) / cells
    log_ev = float(logsumexp(ll) + np.sum(np.log(cell)) - np.sum(np.log(area[2:] - area[:2])))
    return WindowPosterior(mean, cov + np.diag(cell**2 / 12.0), log_ev)


def belief_log_evidence(filt: Filter, readings: Sequence[tuple[int, NDArray, object]]
                        ) -> float:
    """``log Σ_i w_i Π_j p(z_j | x_i)``: the readings' evidence under the filter's belief
    (components' or particles' states ``x_i``, weights ``w_i``). Taken after the readings'
    updates, so it leans toward the belief (which has already moved to them): the
    conservative side for :meth:`Recovery.change_weight`."""
    b = filt.belief
    return float(logsumexp(b.log_w + _window_loglik(filt.model, readings, b.means))
                 - logsumexp(b.log_w))


def predictive_score(filt: Filter, k: int, z: NDArray, ctx: object) -> float:
    """``q = Φ⁻¹(F(z))``, ``F`` the reading's predictive distribution function under the
    belief before the update: each component ``i`` (weight ``w_i``, mean ``x_i``,
    covariance ``P_i``; particles have none) and each of the model's branches ``b``
    contribute ``w_i π_ib Φ((z − ẑ_ib) / √(H_ib P_i H_ibᵀ + R))``, ``R`` the model's noise
    in ``ctx`` (which the outlier responsibility inflates: a junk reading scores ≈ 0).
    For an honest filter ``q ~ N(0, 1)`` whatever the belief's spread (the probability
    integral transform), so the detector needs no calibration to the belief's sharpness
    (an average of log-likelihoods would: it rises as the belief narrows). On the radio
    model ``F`` comes from one compiled pass
    (:func:`gmfloc.filters.fused.radio_predictive_cdf`)."""
    from scipy.special import ndtr, ndtri

    b = filt.belief
    F = radio_predictive_cdf(filt.model, z, k, ctx, b.log_w, b.means, b.covs)  # compiled
    if F is None:
        w = np.exp(b.log_w - logsumexp(b.log_w))
        R = filt.model.R(k, z, ctx)
        F = 0.0
        for br in filt.model.branches(b.means, k, ctx):
            S = R[0, 0] if b.covs is None else innovation_covariance(br.H, b.covs, R)[:, 0, 0]
            F += float(np.sum(w * np.exp(br.log_prior) * ndtr((z[0] - br.zhat[:, 0])
                                                              / np.sqrt(S))))
    return float(ndtri(min(max(F, 1e-9), 1.0 - 1e-9)))


@dataclass
class Recovery:
    """Divergence detection and recovery (module docstring of
    :mod:`gmfloc.radio.localize`). A CUSUM of the log-likelihood ratio that the readings'
    predictive scores ``q_k`` (:func:`predictive_score`) have variance ``ratio`` rather
    than 1, ``S ← max(0, S + ½ u (1 − 1/ratio) − ½ log ratio)`` with ``u = min(q², cap)``,
    fires at ``S > threshold`` nats (after ``warmup`` readings, at most once every
    ``cooldown``). A firing is a suspicion: ``max_fraction`` of the components are
    re-drawn from the area prior with ``weight`` of the weight between them, doubled for
    each firing that follows the previous one within ``2 · cooldown`` readings (up to
    ``max_fraction``: a belief that stays wrong is given up step by step). A change (the
    tempering's change test) re-draws them from the last ``window`` readings' posterior
    (:func:`window_posterior` on a ``cells × cells`` grid), weighted by their posterior
    probability against the belief with the escalating weight (:meth:`escalate`) as its
    prior (:meth:`change_weight`, at most ``max_weight``). :meth:`observe` takes one score
    and returns the weight to give, or 0."""

    ratio: float = 3.0
    threshold: float = 6.0
    cap: float = 9.0
    max_fraction: float = 0.5
    weight: float = 0.05
    max_weight: float = 0.9
    warmup: int = 10
    cooldown: int = 30
    window: int = 20
    cells: int = 48
    cusum: float = 0.0
    seen: int = 0
    since: int = 0
    fired: int = 0
    streak: int = 0

    def __post_init__(self) -> None:
        for name in ("max_fraction", "weight"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not 0 < v <= 1:
                raise GmflocError(f"Recovery {name}: expected a number in (0, 1], got {v!r}")
        v = self.max_weight
        if isinstance(v, bool) or not isinstance(v, int | float) or not 0 < v < 1:
            raise GmflocError(f"Recovery max_weight: expected a number in (0, 1), got {v!r}")
        for name, lo in (("ratio", 1.0), ("threshold", 0.0), ("cap", 0.0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (
                    math.isfinite(v) and v > lo):
                raise GmflocError(f"Recovery {name}: expected a number > {lo:g}, got {v!r}")
        for name in ("warmup", "cooldown", "window", "cells"):
            check_positive_int(f"Recovery {name}", getattr(self, name))

    def observe(self, q: float) -> float:
        if not math.isfinite(q):
            return 0.0
        u = min(q * q, self.cap)  # one fade is not a divergence
        self.cusum = max(0.0, self.cusum + 0.5 * u * (1.0 - 1.0 / self.ratio)
                         - 0.5 * math.log(self.ratio))
        self.seen += 1
        self.since += 1
        if self.seen < self.warmup or self.since < self.cooldown or self.cusum <= self.threshold:
            return 0.0
        return self.escalate()

    def escalate(self) -> float:
        """A firing (of this detector, or a changed field): the weight to give the
        re-drawn components, doubled if the last firing was within ``2 · cooldown``
        readings; the cooldown and the CUSUM start afresh."""
        self.streak = self.streak + 1 if self.since <= 2 * self.cooldown and self.fired else 0
        self.since = 0
        self.fired += 1
        self.cusum = 0.0
        return min(self.max_fraction, self.weight * 2.0**self.streak)

    def change_weight(self, prior: float, log_bayes: float) -> float:
        """The weight of the alternative after a change: its posterior probability
        ``π B / (π B + 1 − π)`` with the escalated weight ``π = prior`` as its prior
        probability and ``B = exp(log_bayes)`` the Bayes factor of the window's readings
        (what they alone say of the source, :func:`window_posterior`, against the
        belief, :func:`belief_log_evidence`); at least ``π``, at most ``max_weight``
        (the belief keeps a share should the window mislead)."""
        lb = min(max(log_bayes, -700.0), 700.0)
        share = 1.0 / (1.0 + (1.0 - prior) / prior * math.exp(-lb))
        return min(max(share, prior), self.max_weight)


class Guard:
    """One filter run in a search area, with recovery and tempering (module docstring).

    ``area`` ``(4,)`` or ``None`` — then the area follows the path walked so far
    (:func:`default_area` of the positions seen, recomputed as the robot moves: it only
    grows); ``recovery`` a :class:`Recovery` or ``None`` (off); ``tempering`` a
    :class:`~gmfloc.radio.tempering.Tempering` or ``None`` (every ``r_scale = 1``).
    :meth:`step` is one predict / update / (recovery) / estimate.
    """

    def __init__(self, filt: Filter, area: ArrayLike | None = None,
                 recovery: Recovery | None = None, tempering: Tempering | None = None) -> None:
        self.filt = filt
        self.fixed = area is not None
        self.area = None if area is None else np.asarray(area, dtype=float)
        self.recovery = recovery
        self.tempering = tempering
        self._lo = self._hi = None  # the path's bounding box (a growing area)
        self._last: tuple[NDArray, NDArray] | None = None  # the last estimate
        self._prior = (np.zeros(2), np.zeros((2, 2)))  # set by start()
        self._recent: list[tuple[int, NDArray, object]] = []  # recovery's window

    def _bound(self) -> None:
        lo = np.full(self.filt.model.n, -np.inf)
        hi = np.full(self.filt.model.n, np.inf)
        lo[:2], hi[:2] = self.area[:2], self.area[2:]
        self.filt.set_bounds(lo, hi)

    def _see(self, xy: NDArray) -> None:
        if self.fixed:
            return
        if self._lo is None:
            self._lo, self._hi = xy.copy(), xy.copy()
        elif np.all(xy >= self._lo) and np.all(xy <= self._hi):
            return
        self._lo, self._hi = np.minimum(self._lo, xy), np.maximum(self._hi, xy)
        self.area = default_area(np.array([self._lo, self._hi]))
        self._bound()

    def start(self, prior: tuple[NDArray, NDArray], xy: ArrayLike) -> None:
        """Bound the filter and initialise it with ``prior`` (drawn inside the area);
        ``xy`` the robot's first position."""
        if self.fixed:
            self._bound()
        self._see(np.asarray(xy, dtype=float)[:2])
        self.filt.initialize(*prior)
        self._prior = (np.asarray(prior[0], dtype=float), np.asarray(prior[1], dtype=float))

    def belief_range(self, position: ArrayLike) -> float:
        """The belief's root-mean-square range (m) from ``position``,
        ``√(‖p − μ‖² + tr P)`` over the position of the last estimate (before the first
        step, the prior): what sizes the tempering's cell
        (:meth:`gmfloc.radio.tempering.Tempering.level`)."""
        mean, cov = self._last if self._last is not None else self._prior
        d = np.asarray(position, dtype=float)[:2] - mean[:2]
        return float(math.sqrt(d @ d + max(float(np.trace(cov[:2, :2])), 0.0)))

    def step(self, k: int, t: float, z: float | None, position: ArrayLike,
             predict: bool = True) -> tuple[NDArray, NDArray, float, bool, float]:
        """``(mean, cov, seconds, recovered, r_scale)`` after step ``k`` at time ``t`` s
        with the robot at ``position`` (``(x, y)`` or ``(x, y, z)`` m), reading ``z`` dB or
        ``None``. A merged row (``r_scale = inf``, :mod:`gmfloc.radio.tempering`) calls
        no filter method and returns the last estimate again. ``predict=False``: an
        update only (a further reading of the same step, :mod:`gmfloc.radio.fusion`)."""
        filt = self.filt
        p = np.asarray(position, dtype=float)
        t0 = time.perf_counter()
        self._see(p[:2])
        recovered, scale = False, 1.0
        temp = self.tempering
        if temp is not None:
            scale = (temp.scale(t, p, z, self.belief_range(p) if temp.cell_angle else None)
                     if z is not None else (math.inf if temp.hold(t) else 1.0))
        if scale == math.inf and self._last is not None:  # merged: the estimate is held
            mean, cov = self._last
            return mean, cov, time.perf_counter() - t0, False, scale
        if scale == math.inf:  # merged before this filter's first step (a Tempering that
            scale = 1.0        # another run has fed): the first step counts in full
        ctx = radio_context(p, scale)
        zk = None if z is None else np.array([z])
        watch = None
        rec = self.recovery
        if z is not None and rec is not None:
            # the detector's evidence is barely tempered: tempering discounts readings at
            # places already visited, which is right for a static source but would hide a
            # moved one
            dctx = ctx if scale <= DETECTOR_MAX_R_SCALE else radio_context(
                p, DETECTOR_MAX_R_SCALE)
            watch = predictive_score(filt, k, zk, dctx)
            self._recent.append((k, zk, dctx))
            del self._recent[:-rec.window]
        filter_step(filt, k, zk, ctx, estimate=False, predict=predict)
        changed = temp is not None and z is not None and temp.changed()
        if watch is not None:
            suspected = rec.observe(watch)
            if changed and not suspected:
                suspected = rec.escalate()
            if suspected:
                # a low share of the weight: a badly predicted stretch, or readings that
                # differ at a revisited place, also come from shadowing or fading the
                # model gets wrong; the next readings confirm the alternative or drop it.
                # After a change the tempering has forgotten its cells (the readings count
                # afresh) and the alternative is what the recent readings alone say: a
                # belief of its own, so it gets the weight those readings give it against
                # the belief (the escalated share as its prior probability).
                if changed:
                    rest = filt.estimate()[0][2:]
                    win = window_posterior(filt.model, self._recent, self.area, rest,
                                           rec.cells)
                    prop = (win.mean, win.cov)
                    suspected = rec.change_weight(suspected, win.log_evidence
                                                  - belief_log_evidence(filt, self._recent))
                else:
                    prop = area_prior(self.area)
                filt.rejuvenate(rec.max_fraction, *_full_prior(filt, *prop), weight=suspected)
                recovered = True
        mean, cov = filt.estimate()
        self._last = (mean, cov)
        return mean, cov, time.perf_counter() - t0, recovered, scale
