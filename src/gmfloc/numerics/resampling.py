"""Log-domain weights and resampling schemes.

Weights are always carried as *log-weights*; :func:`normalize_log_weights`
normalises them with log-sum-exp, so a measurement under which every
likelihood underflows in linear space (e.g. all log-likelihoods ≈ −10⁶) still
gives finite, normalised weights.

Every scheme has the same signature ``A = scheme(W, M, rng)``: normalised
weights ``W`` shaped ``(N,)``, the number of draws ``M`` and an explicit
:class:`numpy.random.Generator`; it returns ``M`` ancestor indices in
``0 … N−1``, sorted. Schemes register themselves in :data:`SCHEMES` and are
chosen by name::

    from gmfloc.numerics.resampling import resample
    ancestors = resample("systematic", log_w, rng)

The four schemes (Douc & Cappé 2005; Chopin & Papaspiliopoulos 2020, ch. 9)
are all unbiased, ``E[#{i : A_i = j}] = M W_j``. Systematic, stratified and
residual keep the offspring count of particle ``j`` close to ``M W_j``
(residual: at least ``⌊M W_j⌋``; systematic: within ``⌊M W_j⌋ … ⌈M W_j⌉``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from gmfloc.errors import GmflocError
from gmfloc.numerics.gaussian import logsumexp

__all__ = [
    "SCHEMES",
    "ess",
    "multinomial",
    "normalize_log_weights",
    "normalize_with_ess",
    "resample",
    "resample_weights",
    "residual",
    "stratified",
    "systematic",
    "weights",
]

Scheme = Callable[[NDArray, int, np.random.Generator], NDArray]
SCHEMES: dict[str, Scheme] = {}


def _register(fn: Scheme) -> Scheme:
    SCHEMES[fn.__name__] = fn
    return fn


def normalize_log_weights(log_w: NDArray) -> NDArray:
    """Return ``log_w − logsumexp(log_w)`` (so that ``Σ exp = 1``).

    Raises :class:`~gmfloc.errors.GmflocError` if every weight is exactly zero
    (all ``−inf``) or any is NaN: the model declared the data impossible,
    which no reweighting can repair.
    """
    log_w = np.asarray(log_w, dtype=float)
    c = logsumexp(log_w)  # NaN or +inf anywhere makes c non-finite: one check for all cases
    if not np.isfinite(c):
        if np.any(np.isnan(log_w)) or np.any(log_w == np.inf):
            raise GmflocError("log-weights contain NaN or +inf (check the model's log_likelihood)")
        raise GmflocError(
            "every log-weight is -inf: the measurement has zero likelihood under all components"
        )
    return log_w - c


def normalize_with_ess(log_w: NDArray) -> tuple[NDArray, NDArray, float]:
    """:func:`normalize_log_weights`, the linear weights ``W = exp(log_w)`` of the result
    and ``N_eff = 1/Σ W²`` at once (what a filter step needs; one exponential pass)."""
    lw = normalize_log_weights(log_w)
    W = np.exp(lw)
    return lw, W, float(1.0 / np.dot(W, W))


def resample_weights(
    scheme: str, W: NDArray, rng: np.random.Generator, M: int | None = None
) -> NDArray:
    """:func:`resample` from normalised linear weights ``W`` (no renormalisation)."""
    try:
        fn = SCHEMES[scheme]
    except KeyError:
        raise GmflocError(
            f"scheme: unknown resampling scheme {scheme!r}; expected one of {sorted(SCHEMES)}"
        ) from None
    return fn(W, W.shape[0] if M is None else int(M), rng)


def weights(log_w: NDArray) -> NDArray:
    """Normalised linear weights ``W = exp(log_w − logsumexp(log_w))``."""
    return np.exp(normalize_log_weights(log_w))


def ess(log_w: NDArray) -> float:
    """Effective sample size ``N_eff = 1 / Σ W²`` of (unnormalised) log-weights."""
    W = weights(log_w)
    return float(1.0 / np.dot(W, W))


def _inverse_cdf(W: NDArray, u: NDArray) -> NDArray:
    """Indices ``A_m = min{j : Σ_{i≤j} W_i > u_m}`` for sorted uniforms ``u``."""
    cdf = np.cumsum(W)
    cdf[-1] = 1.0  # round-off must not push a draw past the last particle
    return np.searchsorted(cdf, u, side="right").clip(max=W.shape[0] - 1)


@_register
def multinomial(W: NDArray, M: int, rng: np.random.Generator) -> NDArray:
    """Independent draws from ``Categorical(W)`` (sorted uniforms, inverse CDF)."""
    return _inverse_cdf(W, np.sort(rng.random(M)))


@_register
def stratified(W: NDArray, M: int, rng: np.random.Generator) -> NDArray:
    """One uniform in each stratum ``[m/M, (m+1)/M)``."""
    return _inverse_cdf(W, (np.arange(M) + rng.random(M)) / M)


@_register
def systematic(W: NDArray, M: int, rng: np.random.Generator) -> NDArray:
    """One shared uniform shifted through the strata: ``u_m = (m + U)/M``."""
    return _inverse_cdf(W, (np.arange(M) + rng.random()) / M)


@_register
def residual(W: NDArray, M: int, rng: np.random.Generator) -> NDArray:
    """``⌊M W_j⌋`` deterministic copies, the rest multinomial on the residuals."""
    counts = np.floor(M * W).astype(np.int64)
    R = M - int(counts.sum())
    det = np.repeat(np.arange(W.shape[0]), counts)
    if R == 0:
        return det
    rest = M * W - counts
    rest_sum = rest.sum()
    extra = multinomial(rest / rest_sum, R, rng)
    return np.sort(np.concatenate([det, extra]))


def resample(
    scheme: str, log_w: NDArray, rng: np.random.Generator, M: int | None = None
) -> NDArray:
    """Ancestor indices drawn by the named scheme from unnormalised log-weights."""
    return resample_weights(scheme, weights(log_w), rng, M)
