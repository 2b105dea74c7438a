"""Unknown path-loss slope: the radio model's state augmented with a slope factor.

A radio's path-loss exponent (the radio model's ``p1``, dB per decade of
distance) depends on the building and the antennas, and is not known for an
uncalibrated transmitter. :class:`WithSlope` wraps a
:class:`~gmfloc.models.radio.RadioSNR` and appends a *slope change* ``a``
(dimensionless) to its state, ``x' = (x, a)`` (n + 1), as a slowly varying
random walk:

    x_k = f(x_{k−1}, w_k),      a_k = a_{k−1} + u_k,   u_k ~ N(0, q_slope)

    ẑ'_β(x, a) = (1 + a) · p1_β · log10 d + p2_β = p2_β + (1 + a)(ẑ_β(x) − p2_β)
    H'_β       = [(1 + a) · H_β,  p1_β · log10 d]

for each branch β (LOS / NLOS), so both lines turn about their 1 m intercept by
the same factor ``1 + a`` (``a = 0.3``: 30 % steeper). The LOS prior, ``R`` and the
outlier component are the base model's. Every filter runs on the wrapper as on any
model; the estimates' first ``n`` entries are the base state, entry ``n``
(:attr:`WithSlope.slope_index`) the slope change.

It composes with :class:`~gmfloc.models.offset.WithOffset`:
``WithOffset(WithSlope(RadioSNR()))`` has the state ``(x, y, a, b)`` — a radio of
unknown power and unknown slope.

:meth:`WithSlope.prior` extends a base prior ``N(m, P)`` with ``a ~ N(a0,
slope_std²)``, independent of ``x``. Default ``slope_std`` :data:`DEFAULT_SLOPE_STD`
= 0.3 (the simulator's two calibrated slopes, −22.1 and −25.5 dB/decade, and
free-space's −20 differ by under 30 %; indoor exponents of 1.6–6 span about
±0.5 about the default, so 0.3 puts most of them within 2σ).

Ranges (anything else is a :class:`~gmfloc.errors.GmflocError` naming it):
``0 < q_slope <= 1`` per step, ``|a0| <= 10`` and ``0.001 <= slope_std <= 10``.
"""

from __future__ import annotations

import math
import numbers

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import GmflocError
from gmfloc.models.protocol import AppendedWalk, Branch, block_augment, outlier_terms
from gmfloc.models.radio import RadioSNR
from gmfloc.numerics.gaussian import log_gaussian

__all__ = ["DEFAULT_SLOPE_Q", "DEFAULT_SLOPE_STD", "SLOPE_STD_RANGE", "WithSlope"]

#: default random-walk variance of the slope change per step: slowly varying
DEFAULT_SLOPE_Q = 1e-5
#: default prior standard deviation of the slope change (module docstring)
DEFAULT_SLOPE_STD = 0.3
#: the allowed prior standard deviations of the slope change
SLOPE_STD_RANGE = (1e-3, 10.0)
_MAX_SLOPE_Q = 1.0
_MAX_SLOPE = 10.0


def _real(v: object) -> bool:
    return (isinstance(v, numbers.Real) and not isinstance(v, bool | np.bool_)
            and math.isfinite(float(v)))


class WithSlope(AppendedWalk):
    """``base`` (a :class:`RadioSNR`) with a slope change ``a`` appended to the state
    (module docstring). ``q_slope`` is the slope change's random-walk variance per step;
    ``slope_std`` the prior deviation :meth:`prior` uses by default (it also sets how
    far ``a`` may move the lines in the base's outlier bound: ``3 · slope_std``)."""

    walk_q = "q_slope"

    def __init__(self, base: RadioSNR, q_slope: float = DEFAULT_SLOPE_Q,
                 slope_std: float = DEFAULT_SLOPE_STD) -> None:
        if not isinstance(base, RadioSNR):
            raise GmflocError(f"base: expected a RadioSNR model (WithSlope turns its lines), "
                              f"got {base!r}")
        if not (_real(q_slope) and 0 < q_slope <= _MAX_SLOPE_Q):
            raise GmflocError(f"q_slope: expected a positive number <= {_MAX_SLOPE_Q:g}, "
                              f"got {q_slope!r}")
        lo, hi = SLOPE_STD_RANGE
        if not (_real(slope_std) and lo <= slope_std <= hi):
            raise GmflocError(f"slope_std: expected a number in [{lo:g}, {hi:g}], "
                              f"got {slope_std!r}")
        self.base = base
        self.q_slope = float(q_slope)
        self.slope_std = float(slope_std)
        self.n = base.n + 1
        self.q = base.q + 1
        self.m = 1

    def __repr__(self) -> str:
        return (f"WithSlope({self.base!r}, q_slope={self.q_slope!r}, "
                f"slope_std={self.slope_std!r})")

    @property
    def slope_index(self) -> int:
        """The slope change's index in the state."""
        return self.base.n

    def prior(self, mean: ArrayLike, cov: ArrayLike, slope: float = 0.0,
              slope_std: float | None = None) -> tuple[NDArray, NDArray]:
        """The base prior ``(mean (n,), cov (n, n))`` extended with ``a ~ N(slope,
        slope_std²)`` (default :attr:`slope_std`): ``(n + 1,)``, ``(n + 1, n + 1)``."""
        std = self.slope_std if slope_std is None else slope_std
        lo, hi = SLOPE_STD_RANGE
        if not (_real(slope) and _real(std) and abs(slope) <= _MAX_SLOPE and lo <= std <= hi):
            raise GmflocError(
                f"slope prior: expected a mean with |mean| <= {_MAX_SLOPE:g} and a std in "
                f"[{lo:g}, {hi:g}], got {slope!r}, {std!r}")
        mean = np.asarray(mean, dtype=float).reshape(-1)
        cov = np.asarray(cov, dtype=float)
        n0 = self.base.n
        if mean.shape != (n0,) or cov.shape != (n0, n0):
            raise GmflocError(
                f"prior: expected mean ({n0},) and cov ({n0}, {n0}), got {mean.shape}, {cov.shape}")
        return np.append(mean, float(slope)), block_augment(cov, None, float(std) ** 2)

    # --- measurement -----------------------------------------------------------
    def channels(self, k: int, context: object = None) -> NDArray:
        return self.base.channels(k, context)

    def _dominant_p2(self, xb: NDArray, context: object) -> NDArray:
        b = self.base
        return np.where(b.distance(xb, context) <= b.d_th, b.p2_los, b.p2_nlos)[:, None]

    def h(self, x: NDArray, k: int, context: object = None) -> NDArray:
        n0 = self.base.n
        xb, a = x[:, :n0], x[:, n0:]
        p2 = self._dominant_p2(xb, context)
        return p2 + (1.0 + a) * (self.base.h(xb, k, context) - p2)

    def H(self, x: NDArray, k: int, context: object = None) -> NDArray:
        n0 = self.base.n
        xb, a = x[:, :n0], x[:, n0:]
        p2 = self._dominant_p2(xb, context)
        slope_part = self.base.h(xb, k, context) - p2  # p1 log10 d (N, 1)
        Hb = self.base.H(xb, k, context) * (1.0 + a)[:, :, None]
        return np.concatenate([Hb, slope_part[:, :, None]], axis=2)

    def branches(self, x: NDArray, k: int, context: object = None) -> list[Branch]:
        """The base branches turned by ``1 + a`` about their intercepts, with
        ``∂ẑ/∂a = p1_β log10 d`` appended."""
        n0 = self.base.n
        xb, a = x[:, :n0], x[:, n0:]
        out = []
        for br, p2 in zip(self.base.branches(xb, k, context),
                          (self.base.p2_los, self.base.p2_nlos), strict=True):
            slope_part = br.zhat - p2
            H = np.concatenate([br.H * (1.0 + a)[:, :, None], slope_part[:, :, None]], axis=2)
            out.append(Branch(br.log_prior, p2 + (1.0 + a) * slope_part, H))
        return out

    def R(self, k: int, z: NDArray, context: object = None) -> NDArray:
        """The base's ``R`` with its outlier bound's lines widened by how far ``a`` may
        turn them (``3 · slope_std`` times the largest ``|p1 log10 d|`` at ``d_min`` and
        ``d_th``)."""
        return self.robust_R(k, z, context, 0.0)

    def robust_R(self, k: int, z: NDArray, context: object = None,
                 slack_db: float = 0.0) -> NDArray:
        b = self.base
        reach = max(abs(b.p1_los), abs(b.p1_nlos)) * max(abs(math.log10(b.d_min)),
                                                          abs(math.log10(b.d_th)))
        return b.robust_R(k, z, context, slack_db + 3.0 * self.slope_std * reach)

    def outlier_terms(self, z: NDArray, k: int, context: object = None
                      ) -> tuple[float, float] | None:
        """The base model's outlier terms (the protocol's optional hook): the
        slope state shifts the clean part only."""
        return outlier_terms(self.base, z, k, context)

    def residual(self, z: NDArray, zhat: NDArray) -> NDArray:
        return self.base.residual(z, zhat)

    def sample_readings(self, x: NDArray, k: int, context: object,
                        rng: np.random.Generator) -> NDArray:
        """One reading (N, 1) per row of ``x`` from the turned branches (the base's
        sampler, :meth:`gmfloc.models.radio.RadioSNR.sample_readings`)."""
        return self.base.readings_of_branches(self.branches(x, k, context), context, rng)

    def score(self, z: NDArray, x: NDArray, k: int, context: object = None) -> NDArray:
        """``∂ log p(z_i | x_i, a_i) / ∂(x_i, a_i)`` (N, n + 1): the base's mixture score
        of the turned branches (``∂ẑ_β/∂a = p1_β log10 d``, ``∂ẑ_β/∂x = (1 + a) H_β``)."""
        return self.base.score_of_branches(self.branches(x, k, context), z, context)

    def shifted_log_likelihood(self, z: NDArray, x: NDArray, k: int, context: object,
                               shift: NDArray) -> NDArray:
        """:meth:`log_likelihood` with every branch's ``ẑ`` shifted by ``shift`` (N,) dB
        (the hook :class:`~gmfloc.models.offset.WithOffset` uses)."""
        b = self.base
        R = np.array([[b.noise_var(z, context)]])
        s = np.asarray(shift, dtype=float).reshape(-1, 1)
        terms = [br.log_prior + log_gaussian(z - (br.zhat + s), R)
                 for br in self.branches(x, k, context)]
        return b.mix_outlier(np.logaddexp.reduce(np.stack(terms), axis=0), z)

    def log_likelihood(self, z: NDArray, x: NDArray, k: int, context: object = None) -> NDArray:
        """``log((1 − ε) Σ_β π_β N(z; ẑ'_β, R) + ε U)`` (N,): the base likelihood with the
        turned lines (outlier component included)."""
        return self.shifted_log_likelihood(z, x, k, context, np.zeros(x.shape[0]))
