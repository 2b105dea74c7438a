"""The search area, divergence recovery and tempering around one filter run
(:class:`Guard`, used by :func:`gmfloc.radio.localize.localize_track` and
:class:`gmfloc.radio.tracking.Tracker`; the rules are described in
:mod:`gmfloc.radio.localize`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.filters import Filter, filter_step
from gmfloc.numerics.gaussian import logsumexp
from gmfloc.radio.tempering import Tempering, radio_context

__all__ = ["AREA_MARGIN_FRACTION", "AREA_MARGIN_M", "Guard", "Recovery", "area_prior",
           "default_area"]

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


def _full_prior(filt: Filter, area: NDArray) -> tuple[NDArray, NDArray]:
    """The area prior for the whole state: the area's (2-D) position prior, and the
    current estimate's mean and covariance for the other states (offset, slope)."""
    mean2, cov2 = area_prior(area)
    n = filt.model.n
    if n == 2:
        return mean2, cov2
    m, P = filt.estimate()
    mean, cov = m.copy(), np.zeros((n, n))
    mean[:2], cov[:2, :2], cov[2:, 2:] = mean2, cov2, P[2:, 2:]
    return mean, cov


def _untempered_evidence(filt: Filter, k: int, z: NDArray, ctx: object) -> tuple[float, float]:
    """``(log Σ_i w_i p(z | x_i), R)``: the reading's predictive log-likelihood at the
    belief's component means (before the update) and its untempered noise ``R`` (dB²)."""
    b = filt.belief
    lw = b.log_w - logsumexp(b.log_w)
    ell = float(logsumexp(lw + filt.model.log_likelihood(z, b.means, k, ctx)))
    return ell, float(filt.model.R(k, z, ctx)[0, 0])


@dataclass
class Recovery:
    """Divergence detection and recovery (module docstring): ``a_fast``, ``a_slow`` the
    averaging rates per reading, ``threshold`` (nats), ``max_fraction`` of the components
    re-drawn at most, ``warmup`` readings before the first test, ``cooldown`` readings
    between firings. :meth:`observe` takes one reading's ``(ℓ_k, R_k)`` and returns the
    fraction to re-draw (0: none)."""

    a_fast: float = 0.1
    a_slow: float = 0.005
    threshold: float = 1.0
    max_fraction: float = 0.5
    warmup: int = 30
    cooldown: int = 30
    fast: float = math.nan
    slow: float = math.nan
    seen: int = 0
    since: int = 0
    fired: int = 0

    def observe(self, log_evidence: float, R: float) -> float:
        if not (math.isfinite(log_evidence) and R > 0):
            return 0.0
        u = log_evidence + 0.5 * math.log(2 * math.pi * R)
        if self.seen == 0:
            self.fast = self.slow = u
        else:
            self.fast += self.a_fast * (u - self.fast)
            self.slow += self.a_slow * (u - self.slow)
        self.seen += 1
        self.since += 1
        gap = self.fast - self.slow
        if self.seen < self.warmup or self.since < self.cooldown or gap >= -self.threshold:
            return 0.0
        self.since = 0
        self.fired += 1
        self.fast = self.slow  # a fresh start for the short average
        return min(self.max_fraction, 1.0 - math.exp(gap))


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
            scale = temp.scale(t, p) if z is not None else (math.inf if temp.hold(t) else 1.0)
        if scale == math.inf and self._last is not None:  # merged: the estimate is held
            mean, cov = self._last
            return mean, cov, time.perf_counter() - t0, False, scale
        ctx = radio_context(p, scale)
        watch = None
        if z is not None and self.recovery is not None:
            # the detector's evidence is untempered: tempering discounts readings at places
            # already visited, which is right for a static source but would hide a moved one
            watch = _untempered_evidence(filt, k, np.array([z]),
                                         radio_context(p, min(scale, DETECTOR_MAX_R_SCALE)))
        filter_step(filt, k, None if z is None else np.array([z]), ctx, estimate=False,
                    predict=predict)
        if watch is not None:
            frac = self.recovery.observe(*watch)
            if frac > 0:
                filt.rejuvenate(frac, *_full_prior(filt, self.area))
                if temp is not None:
                    temp.forget()
                recovered = True
        mean, cov = filt.estimate()
        self._last = (mean, cov)
        return mean, cov, time.perf_counter() - t0, recovered, scale
