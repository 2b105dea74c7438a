"""The matrix-inequality (MI) covariance bound of the GMF (the paper's eq. 8).

After every propagation the GMF bounds each component's covariance by the scaled
sample covariance of the component means,

    P_bound = h² Ĉ,   Ĉ = Σ w_i (x_i − x̄)(x_i − x̄)ᵀ / (1 − Σ w_i²),   h = N^(−1/5),

(:func:`scaled_sample_covariance`), in the matrix-inequality sense
``P_i ≤ P_bound`` (``P_bound − P_i`` positive semi-definite; Psiaki's blob-filter
bound). A component breaks the bound exactly when the largest generalised
eigenvalue ``λ_max(L⁻¹ P_i L⁻ᵀ)``, ``P_bound = L Lᵀ``, exceeds 1 (:func:`mi_ratio`,
:func:`mi_violated`). Two enforcements: replace the breaking ``P_i`` by
``P_bound`` (:func:`mi_replace`, the paper) or shrink only the directions beyond
the bound (:func:`mi_project`). The same ``h² Ĉ`` is every component's covariance
after resampling (eq. 14).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gmfloc.numerics import kernels
from gmfloc.numerics.gaussian import (
    cholesky,
    cholesky_pivots,
    congruence,
    floor_eigenvalues,
    symmetrize,
    weighted_mean_cov,
)

__all__ = ["mi_project", "mi_ratio", "mi_replace", "mi_violated", "scaled_sample_covariance"]


def scaled_sample_covariance(
    means: NDArray, bandwidth: float, w: NDArray | None = None
) -> NDArray:
    """Scaled sample covariance ``h² Ĉ`` of component means (paper eq. 8).

    ``Ĉ`` is :func:`weighted_mean_cov` of ``means``; its eigenvalues are floored
    (relative to the largest, and absolutely at ``1e-12``) so that a collapsed
    cloud still gives an SPD bound.
    """
    _, C = weighted_mean_cov(means, w)
    return floor_eigenvalues(bandwidth**2 * C, rel=1e-10, abs_floor=1e-12)


def mi_ratio(P: NDArray, P_bound: NDArray) -> NDArray:
    """Largest generalised eigenvalue ``λ_max(L⁻¹ P_i L⁻ᵀ)`` with ``P_bound = L Lᵀ``.

    Component ``i`` satisfies the matrix inequality ``P_i ≤ P_bound`` (i.e.
    ``P_bound − P_i`` positive semi-definite) exactly when this is ``≤ 1``.
    Returns shape ``(N,)``. (For diagnostics; the enforcement functions test
    the inequality without an eigen-decomposition of every component.)
    """
    Linv = np.linalg.inv(cholesky(P_bound))
    return np.linalg.eigvalsh(congruence(Linv, P))[..., -1]


def mi_violated(P: NDArray, P_bound: NDArray) -> NDArray:
    """Mask of components breaking the bound: ``λ_max(L⁻¹ P_i L⁻ᵀ) > 1``.

    Equivalent test without eigenvalues: ``P_bound − P_i`` is positive
    definite exactly when ``λ_max < 1``; its smallest scale-free Cholesky
    pivot (:func:`cholesky_pivots`, vectorised over components) decides.
    """
    P = np.asarray(P, dtype=float)
    P_bound = np.asarray(P_bound, dtype=float)
    if P.ndim == 3 and P.shape[-1] == 2 and P_bound.shape == (2, 2):
        return _mi_violated_2x2(P, P_bound)
    return cholesky_pivots(P_bound - P) <= 0.0


def _mi_violated_2x2(P: NDArray, Pb: NDArray) -> NDArray:
    """:func:`mi_violated` for 2×2 components and a shared bound: the scale-free pivots of
    ``A = P_bound − P_i`` in closed form (the same arithmetic as :func:`cholesky_pivots`:
    ``s = 1/√diag``, ``l = A₁₀ s₁ s₀``, pivots ``1`` and ``1 − l²``), without forming ``A``."""
    tiny = np.finfo(float).tiny
    with np.errstate(all="ignore"):
        a = Pb[0, 0] - P[:, 0, 0]
        d = Pb[1, 1] - P[:, 1, 1]
        pos = (a > tiny) & (d > tiny)
        s0 = 1.0 / np.sqrt(np.where(pos, a, 1.0))
        s1 = 1.0 / np.sqrt(np.where(pos, d, 1.0))
        l10 = (Pb[1, 0] - P[:, 1, 0]) * s1 * s0
        ok = pos & (1.0 - l10 * l10 > 0.0)
    return ~ok


def mi_replace(P: NDArray, P_bound: NDArray) -> tuple[NDArray, NDArray]:
    """MI bounding by replacement (the paper, after eq. 8).

    Every ``P_i`` with ``λ_max(L⁻¹ P_i L⁻ᵀ) > 1`` (:func:`mi_violated`) is
    replaced by ``P_bound``; the others are returned unchanged. Returns
    ``(P_new, violated_mask)``.
    """
    if kernels.ENABLED and P.ndim == 3 and P_bound.shape == P.shape[-2:]:
        return kernels.mi_replace_shared(P, P_bound)
    violated = mi_violated(P, P_bound)
    n = P.shape[-1]
    if P.ndim == 3 and n <= 3 and violated.any():  # entry by entry: no masked row copies
        P_new = np.empty(P.shape)
        for i in range(n):
            for j in range(n):
                np.copyto(P_new[:, i, j], np.where(violated, P_bound[i, j], P[:, i, j]))
        return P_new, violated
    P_new = P.copy()
    P_new[violated] = P_bound
    return P_new, violated


def mi_project(P: NDArray, P_bound: NDArray) -> tuple[NDArray, NDArray]:
    """MI bounding by projection onto ``{P : P ≤ P_bound}`` in the bound's metric.

    With ``P_bound = L Lᵀ`` and ``L⁻¹ P_i L⁻ᵀ = V Λ Vᵀ``:
    ``P_i ← L V min(Λ, 1) Vᵀ Lᵀ``. Directions within the bound are kept, the
    others are shrunk to it; only violating components (:func:`mi_violated`)
    are decomposed. Returns ``(P_new, violated_mask)``.
    """
    L = cholesky(P_bound)
    Linv = np.linalg.inv(L)
    violated = mi_violated(P, P_bound)
    P_new = P.copy()
    if np.any(violated):
        lam, V = np.linalg.eigh(congruence(Linv, P[violated]))
        inner = (V * np.minimum(lam, 1.0)[:, None, :]) @ np.swapaxes(V, -1, -2)
        P_new[violated] = symmetrize(L @ inner @ L.T)
    return P_new, violated
