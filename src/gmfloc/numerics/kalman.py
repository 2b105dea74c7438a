"""Batched Kalman-update kernels shared by the EKF, UKF, GMF and PGM filters.

All functions are pure and batched over a leading axis of components
(``(N, n)`` means, ``(N, n, n)`` covariances):

* :func:`ekf_update` — the linearised update of the paper's eq. (9)–(13) in
  Joseph form; the GMF applies it to all ``N`` components at once and the EKF
  to its single Gaussian.
* :func:`gain_update` — ``K = P_xz P_zz⁻¹``, ``μ += K ν``, ``Σ −= K P_zz Kᵀ``
  from cross/auto covariances (UKF, PGM-DS, PGM-DU).
* :func:`outlier_gated` — a batch of updates weighed by each component's posterior
  probability that the reading is clean, for a likelihood ``(1 − ε) p + ε U``.
* :func:`sigma_points` / :func:`unscented_measurement` — the scaled unscented
  transform (Julier 2002; Wan & van der Merwe 2000) with parameters
  ``α, β, κ``: ``λ = α²(n+κ) − n``, points ``μ`` and ``μ ± columns of
  chol((n+λ)Σ)``, weights ``W0m = λ/(n+λ)``, ``W0c = W0m + 1 − α² + β``,
  ``Wi = 1/(2(n+λ))``.

Angular measurement channels are handled through the model's ``residual``:
predicted-measurement means are formed relative to the central sigma point
(or a reference prediction), so a wrap at ±π never averages to zero.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from gmfloc.errors import GmflocError
from gmfloc.numerics import kernels
from gmfloc.numerics.gaussian import cholesky, congruence, mT, symmetrize

__all__ = [
    "check_ut_params",
    "ekf_update",
    "gain_update",
    "innovation_covariance",
    "outlier_gated",
    "sigma_points",
    "unscented_measurement",
]

Residual = Callable[[NDArray, NDArray], NDArray]


def _solve_spd_small(S: NDArray, B: NDArray) -> NDArray:
    """``S⁻¹ B`` for a stack of small SPD ``S`` ``(N, m, m)`` and ``B`` ``(N, m, k)``.

    ``m = 1``: a division; ``m = 2``: the closed-form inverse; otherwise LAPACK.
    (Batched LAPACK calls on tiny matrices cost far more than the arithmetic.)
    """
    m = S.shape[-1]
    if m == 1:
        return B / S
    if m == 2:
        a, b, d = S[:, 0, 0], S[:, 0, 1], S[:, 1, 1]
        det = (a * d - b * b)[:, None]
        b0, b1 = B[:, 0, :], B[:, 1, :]
        return np.stack([(d[:, None] * b0 - b[:, None] * b1) / det,
                         (a[:, None] * b1 - b[:, None] * b0) / det], axis=1)
    return np.linalg.solve(S, B)


def ekf_update(
    x: NDArray, P: NDArray, nu: NDArray, H: NDArray, R: NDArray
) -> tuple[NDArray, NDArray, NDArray]:
    """Linearised Kalman update of a batch of Gaussians (paper eq. 9, 10, 12, 13).

    ``S = H P Hᵀ + R`` (9), ``K = P Hᵀ S⁻¹`` (10), ``x ← x + K ν`` (12),
    ``P ← (I − K H) P (I − K H)ᵀ + K R Kᵀ`` (13, Joseph form: same value,
    stays symmetric positive definite under round-off).

    Shapes: ``x (N, n)``, ``P (N, n, n)``, innovations ``ν (N, m)``,
    ``H (N, m, n)``, ``R (m, m)``. Returns ``(x, P, S)``.
    """
    n = P.shape[-1]
    if H.shape[-2] == 1:
        return _ekf_update_scalar(x, P, nu, H, R)
    PHt = P @ mT(H)  # (N, n, m)
    S = symmetrize(H @ PHt + R)  # (N, m, m)
    K = mT(_solve_spd_small(S, mT(PHt)))  # S symmetric: K = (S⁻¹ H P)ᵀ
    x_new = x + np.einsum("nim,nm->ni", K, nu)
    A = -(K @ H)
    A[:, np.arange(n), np.arange(n)] += 1.0  # I − K H
    P_new = symmetrize(congruence(A, P, symmetric=False) + congruence(K, R, symmetric=False))
    return x_new, P_new, S


def _ekf_update_scalar(
    x: NDArray, P: NDArray, nu: NDArray, H: NDArray, R: NDArray
) -> tuple[NDArray, NDArray, NDArray]:
    """:func:`ekf_update` for one measured channel (``m = 1``), with vectors only.

    With ``h = H[0]``, ``u = P h``, ``S = hᵀu + R``, ``K = u / S``, the Joseph form
    (eq. 13) expands exactly to ``P − K uᵀ − u Kᵀ + (hᵀu + R) K Kᵀ`` — the same
    expression for any gain ``K`` (it keeps Joseph's first-order insensitivity to
    errors in ``K``), computed with outer products instead of ``N`` small matrix
    products.
    """
    if kernels.ENABLED:
        return kernels.ekf_update_scalar(x, P, nu, H, R)
    return _ekf_update_scalar_numpy(x, P, nu, H, R)


def _ekf_update_scalar_numpy(
    x: NDArray, P: NDArray, nu: NDArray, H: NDArray, R: NDArray
) -> tuple[NDArray, NDArray, NDArray]:
    """The NumPy reference of :func:`_ekf_update_scalar` (also used without numba)."""
    h = H[:, 0, :]  # (N, n)
    u = np.einsum("nij,nj->ni", P, h)  # P h (P symmetric)
    s = np.einsum("ni,ni->n", h, u) + R[0, 0]  # S, eq. (9)
    K = u / s[:, None]  # eq. (10)
    x_new = x + K * nu  # eq. (12)
    Ku = K[:, :, None] * u[:, None, :]
    P_new = P - Ku - np.swapaxes(Ku, 1, 2) + s[:, None, None] * (K[:, :, None] * K[:, None, :])
    return x_new, symmetrize(P_new), s[:, None, None]


def outlier_gated(
    x: NDArray, P: NDArray, x_post: NDArray, P_post: NDArray, log_clean: NDArray,
    terms: tuple[float, float],
) -> tuple[NDArray, NDArray, NDArray]:
    """Updates ``(x_post, P_post)`` of the components ``(x, P)`` weighed by how clean the
    reading is for each, for the likelihood ``(1 − ε) p(z | x) + ε U(z)``.

    ``log_clean`` (N,) is ``log p(z)`` of each component's clean predictive (e.g.
    ``log N(ν; 0, S)``), ``terms = (log(1 − ε), log(ε U(z)))``. The posterior of
    component ``i`` is the two-part mixture ``(1 − ρ_i) N(x_post, P_post) + ρ_i N(x, P)``
    with ``ρ_i = ε U / ((1 − ε) p_i + ε U)`` the reading's outlier responsibility; it is
    replaced by its moments, ``x_i' = x_post − ρ_i d_i``, ``P_i' = (1 − ρ_i) P_post +
    ρ_i P + ρ_i (1 − ρ_i) d_i d_iᵀ`` with ``d_i = x_post − x``. Returns ``(x', P',
    log((1 − ε) p_i + ε U))`` — the last is the component's full predictive density
    (its weight factor). ``ρ → 0`` gives the plain update bit for bit."""
    log_keep, log_out = terms
    log_mixed = np.logaddexp(log_keep + log_clean, log_out)
    rho = np.exp(log_out - log_mixed)  # (N,)
    if not np.any(rho > 1e-12):
        return x_post, P_post, log_mixed
    d = x_post - x
    r = rho[:, None]
    x_new = x_post - r * d
    P_new = ((1.0 - r)[:, :, None] * P_post + r[:, :, None] * P
             + (r * (1.0 - r))[:, :, None] * (d[:, :, None] * d[:, None, :]))
    return x_new, symmetrize(P_new), log_mixed


def innovation_covariance(H: NDArray, P: NDArray, R: NDArray) -> NDArray:
    """``S = H P Hᵀ + R`` (eq. 9) for a stack: ``H`` ``(N, m, n)``, ``P`` ``(N, n, n)`` →
    ``(N, m, m)``; one channel (``m = 1``) by vector products, not ``N`` small matmuls."""
    if H.shape[-2] == 1:
        if kernels.ENABLED and P.ndim == 3:
            return kernels.innovation_scalar(P, H, R)
        h = H[:, 0, :]
        n = h.shape[-1]
        if n <= 3 and P.ndim == 3:  # entry by entry: s = R + Σ_r h_r (Σ_c P_rc h_c)
            s = np.full(h.shape[0], float(R[0, 0]))
            for r in range(n):
                u = P[:, r, 0] * h[:, 0]
                for c in range(1, n):
                    u += P[:, r, c] * h[:, c]
                s += h[:, r] * u
            return s[:, None, None]
        u = np.einsum("nij,nj->ni", P, h)
        return (np.einsum("ni,ni->n", h, u) + R[0, 0])[:, None, None]
    return symmetrize(H @ (P @ mT(H)) + R)


def gain_update(
    mu: NDArray, Sigma: NDArray, nu: NDArray, Pxz: NDArray, Pzz: NDArray
) -> tuple[NDArray, NDArray]:
    """Kalman update from cross/auto covariances.

    ``K = P_xz P_zz⁻¹``, ``μ ← μ + K ν``, ``Σ ← Σ − K P_zz Kᵀ`` (symmetrised).
    Shapes ``μ (C, n)``, ``Σ (C, n, n)``, ``ν (C, m)``, ``P_xz (C, n, m)``,
    ``P_zz (C, m, m)``.
    """
    K = mT(np.linalg.solve(Pzz, mT(Pxz)))
    mu_new = mu + (K @ nu[..., None])[..., 0]
    Sigma_new = symmetrize(Sigma - congruence(K, Pzz, symmetric=False))
    return mu_new, Sigma_new


def check_ut_params(alpha: float, beta: float, kappa: float) -> tuple[float, float, float]:
    """Validated unscented-transform parameters as floats: ``α > 0`` finite, ``β, κ``
    finite; otherwise a :class:`~gmfloc.errors.GmflocError` naming the parameter."""
    a, b, c = float(alpha), float(beta), float(kappa)
    if not (a > 0 and np.isfinite(a)):
        raise GmflocError(f"alpha: expected a positive finite number, got {alpha!r}")
    for name, v in (("beta", b), ("kappa", c)):
        if not np.isfinite(v):
            raise GmflocError(f"{name}: expected a finite number, got {v!r}")
    return a, b, c


def sigma_points(
    mean: NDArray, cov: NDArray, alpha: float, beta: float, kappa: float
) -> tuple[NDArray, NDArray, NDArray]:
    """Scaled sigma points of a batch of Gaussians.

    ``mean (C, n)``, ``cov (C, n, n)`` → points ``(C, 2n+1, n)`` and the mean
    and covariance weights ``Wm, Wc`` ``(2n+1,)``.
    """
    n = mean.shape[-1]
    lam = alpha**2 * (n + kappa) - n
    L = cholesky((n + lam) * cov)  # (C, n, n); columns are the offsets
    offsets = mT(L)  # rows = columns of L
    X = np.concatenate([mean[:, None, :], mean[:, None, :] + offsets, mean[:, None, :] - offsets],
                       axis=1)
    Wm = np.full(2 * n + 1, 1.0 / (2.0 * (n + lam)))
    Wc = Wm.copy()
    Wm[0] = lam / (n + lam)
    Wc[0] = Wm[0] + 1.0 - alpha**2 + beta
    return X, Wm, Wc


def unscented_measurement(
    X: NDArray, Z: NDArray, Wm: NDArray, Wc: NDArray, R: NDArray, residual: Residual
) -> tuple[NDArray, NDArray, NDArray]:
    """Predicted measurement and covariances from sigma points ``X`` and their images ``Z``.

    ``X (C, P, n)``, ``Z (C, P, m)``. ``ẑ = Z_0 + Σ Wm_i residual(Z_i, Z_0)``;
    ``P_zz = Σ Wc_i δz_i δz_iᵀ + R`` and ``P_xz = Σ Wc_i δx_i δz_iᵀ`` with
    ``δz_i = residual(Z_i, ẑ)``, ``δx_i = X_i − Σ Wm_j X_j``.
    Returns ``(ẑ (C, m), P_xz (C, n, m), P_zz (C, m, m))``.
    """
    ref = Z[:, :1, :]
    zhat = ref[:, 0, :] + np.einsum("p,cpm->cm", Wm, residual(Z, ref))
    dZ = residual(Z, zhat[:, None, :])
    dX = X - np.einsum("p,cpn->cn", Wm, X)[:, None, :]
    Pzz = symmetrize(np.einsum("p,cpi,cpj->cij", Wc, dZ, dZ) + R)
    Pxz = np.einsum("p,cpi,cpj->cij", Wc, dX, dZ)
    return zhat, Pxz, Pzz
