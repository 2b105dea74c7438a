"""The stop rule: when a source counts as found.

A source is declared found when its 95 % region has stayed smaller than ``found_area``
(m², default 4) for ``hold_s`` seconds (default 10) of consecutive inputs. The region is
that of the Gaussian with the belief's mean and covariance ``P`` (the mixture's moments,
so a belief with several modes has a large region):

.. math::  A_{95} = \\pi \\, \\chi^2_2(0.95) \\, \\sqrt{\\det P}, \\qquad \\chi^2_2(0.95) = 5.991

(the area of the ellipse ``(s − ŝ)ᵀ P⁻¹ (s − ŝ) ≤ χ²₂(0.95)``). The robot then reports the
estimate of that moment and moves on to the next unfound source.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from gmfloc.errors import GmflocError

__all__ = ["CHI2_95_2D", "FoundRule", "region_area"]

#: ``χ²₂(0.95) = −2 ln 0.05``: the 95 % quantile of a chi-square with 2 degrees of freedom
CHI2_95_2D = -2.0 * math.log(0.05)


def region_area(cov: ArrayLike) -> float:
    """``A₉₅`` (m²) of a 2-D covariance (m²; the leading 2 × 2 block of a larger one)."""
    P = np.asarray(cov, dtype=float)[:2, :2]
    det = float(np.linalg.det(0.5 * (P + P.T)))
    return math.pi * CHI2_95_2D * math.sqrt(max(det, 0.0))


class FoundRule:
    """Declares a source found once ``A₉₅ < found_area`` (m²) has held for ``hold_s`` s.

    :meth:`update` takes each input's time ``t`` (s) and covariance; it returns True from
    the input at which the region has been small for ``hold_s`` s (the first small input
    at ``t₀``, the declaration at the first ``t ≥ t₀ + hold_s``); one input with a large
    region restarts the clock. :attr:`found_at` is the declaration time (or ``None``)."""

    def __init__(self, found_area: float = 4.0, hold_s: float = 10.0) -> None:
        for name, v in (("found_area", found_area), ("hold_s", hold_s)):
            if isinstance(v, bool) or not isinstance(v, int | float) or not (
                    math.isfinite(v) and v >= 0) or (name == "found_area" and v == 0):
                raise GmflocError(f"{name}: expected a positive number, got {v!r}")
        self.found_area, self.hold_s = float(found_area), float(hold_s)
        self.since: float | None = None
        self.found_at: float | None = None
        self.area = math.inf

    def update(self, t: float, cov: ArrayLike) -> bool:
        """One input (module docstring); True once found."""
        if self.found_at is not None:
            return True
        self.area = region_area(cov)
        if self.area < self.found_area:
            if self.since is None:
                self.since = float(t)
            if float(t) - self.since >= self.hold_s - 1e-9:
                self.found_at = float(t)
                return True
        else:
            self.since = None
        return False
