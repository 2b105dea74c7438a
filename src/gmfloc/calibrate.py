"""Fitting the bimodal log-linear SNR model to readings with a known source (SPEC §3.6).

Data: distances ``d_j = max(‖s − p_j‖, d_min)`` (m) between the source and the
robot at each reading, the readings ``z_j`` (dB) and, when known (a
simulator), whether each reading was in line of sight.

- :func:`fit_log_distance` — least squares of ``z = p1 · log10 d + p2``:
  ``[p1, p2] = argmin Σ (z_j − p1 log10 d_j − p2)²``, with the residual
  standard deviation.
- :func:`fit_threshold` — ``d_th`` maximising the bimodal likelihood
  ``Σ_j log(π_LOS(d_j) N(z_j; ẑ_LOS, σ²) + π_NLOS(d_j) N(z_j; ẑ_NLOS, σ²))``
  over a grid of candidate distances, the branch lines held fixed.
- :func:`fit_radio_model` — both: per-branch least squares when LOS labels are
  given, else EM on the two-branch mixture regression (E-step: responsibilities
  ``γ_j ∝ π_b N(z_j; ẑ_b, σ_b²)``; M-step: weighted least squares per branch),
  then ``d_th``. Returns the :class:`~gmfloc.models.RadioSNR` parameters.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import GmflocError
from gmfloc.models.radio import DEFAULTS

__all__ = ["fit_log_distance", "fit_radio_model", "fit_threshold"]


def _data(d: ArrayLike, z: ArrayLike, d_min: float) -> tuple[NDArray, NDArray]:
    d = np.asarray(d, dtype=float).reshape(-1)
    z = np.asarray(z, dtype=float).reshape(-1)
    if d.shape != z.shape:
        raise GmflocError(f"d and z: expected the same length, got {d.shape} and {z.shape}")
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(z))):
        raise GmflocError("d and z: expected finite numbers (drop the missing readings first)")
    return np.log10(np.maximum(d, d_min)), z


def fit_log_distance(
    d: ArrayLike, z: ArrayLike, weights: ArrayLike | None = None, d_min: float = 0.5
) -> tuple[float, float, float]:
    """Weighted least squares ``z ≈ p1 log10 d + p2``; returns ``(p1, p2, σ)`` (dB/decade,
    dB, dB), ``σ`` the weighted residual standard deviation."""
    x, z = _data(d, z, d_min)
    w = np.ones_like(z) if weights is None else np.asarray(weights, dtype=float).reshape(-1)
    if w.shape != z.shape or w.sum() <= 0:
        raise GmflocError("weights: expected non-negative weights, one per reading, not all 0")
    if np.count_nonzero(w > 0) < 3 or np.ptp(x[w > 0]) <= 0:
        raise GmflocError("fit_log_distance: need ≥ 3 readings at different distances")
    sw = np.sqrt(w)
    A = np.column_stack([x, np.ones_like(x)]) * sw[:, None]
    (p1, p2), *_ = np.linalg.lstsq(A, z * sw, rcond=None)
    r = z - (p1 * x + p2)
    sigma = math.sqrt(float(np.sum(w * r * r) / np.sum(w)))
    return float(p1), float(p2), sigma


def _branch_loglik(x: NDArray, z: NDArray, p: tuple[float, float], sigma: float) -> NDArray:
    r = z - (p[0] * x + p[1])
    return -0.5 * (r * r / sigma**2 + math.log(2 * math.pi * sigma**2))


def fit_threshold(
    d: ArrayLike,
    z: ArrayLike,
    los_line: tuple[float, float],
    nlos_line: tuple[float, float],
    sigma: float,
    pi_near: float = DEFAULTS["pi_los_near"],
    pi_far: float = DEFAULTS["pi_los_far"],
    candidates: ArrayLike | None = None,
    d_min: float = 0.5,
) -> float:
    """``d_th`` (m) maximising the bimodal log-likelihood (module docstring) over ``candidates``
    (default: 1 … 60 m in 0.5 m steps)."""
    x, z = _data(d, z, d_min)
    dd = 10.0**x
    cand = np.arange(1.0, 60.01, 0.5) if candidates is None else np.asarray(candidates, float)
    l_los = _branch_loglik(x, z, los_line, sigma)
    l_nlos = _branch_loglik(x, z, nlos_line, sigma)
    near = dd[None, :] <= cand[:, None]  # (C, J)
    pi = np.where(near, pi_near, pi_far)
    ll = np.logaddexp(np.log(pi) + l_los[None], np.log1p(-pi) + l_nlos[None]).sum(axis=1)
    return float(cand[int(np.argmax(ll))])


def fit_radio_model(
    d: ArrayLike,
    z: ArrayLike,
    los: ArrayLike | None = None,
    d_min: float = 0.5,
    em_iterations: int = 100,
) -> dict[str, Any]:
    """Fit ``p1_los, p2_los, p1_nlos, p2_nlos, d_th`` (see the module docstring).

    Returns ``{"params": {...RadioSNR keyword arguments...}, "sigma_los",
    "sigma_nlos", "n_los", "n_nlos", "method"}``.
    """
    x, zz = _data(d, z, d_min)
    if los is not None:
        lab = np.asarray(los, dtype=bool).reshape(-1)
        if lab.shape != zz.shape:
            raise GmflocError(f"los: expected one label per reading, got {lab.shape}")
        g = lab.astype(float)
        method = "least squares per branch (known LOS labels)"
    else:  # EM on the two-line mixture regression, started from a split at the median
        g = (x <= np.median(x)).astype(float)
        method = "EM on the two-branch mixture regression"
    dd = 10.0**x
    fits = [fit_log_distance(dd, zz, g + 1e-12, d_min), fit_log_distance(dd, zz, 1 - g + 1e-12,
                                                                          d_min)]
    if los is None:
        for _ in range(em_iterations):
            pi = np.clip(g.mean(), 1e-3, 1 - 1e-3)
            la = np.log(pi) + _branch_loglik(x, zz, fits[0][:2], max(fits[0][2], 0.5))
            lb = np.log1p(-pi) + _branch_loglik(x, zz, fits[1][:2], max(fits[1][2], 0.5))
            g_new = np.exp(la - np.logaddexp(la, lb))
            fits = [fit_log_distance(dd, zz, g_new + 1e-12, d_min),
                    fit_log_distance(dd, zz, 1 - g_new + 1e-12, d_min)]
            if np.max(np.abs(g_new - g)) < 1e-6:
                g = g_new
                break
            g = g_new
        if fits[0][1] < fits[1][1]:  # LOS is the stronger branch (higher intercept)
            fits, g = fits[::-1], 1 - g
    (p1l, p2l, sl), (p1n, p2n, sn) = fits
    sigma = math.sqrt((sl**2 * g.sum() + sn**2 * (1 - g).sum()) / len(g))
    d_th = fit_threshold(dd, zz, (p1l, p2l), (p1n, p2n), sigma, d_min=d_min)
    return {
        "params": {"p1_los": p1l, "p2_los": p2l, "p1_nlos": p1n, "p2_nlos": p2n, "d_th": d_th},
        "sigma_los": sl,
        "sigma_nlos": sn,
        "n_los": float(g.sum()),
        "n_nlos": float((1 - g).sum()),
        "method": method,
    }
