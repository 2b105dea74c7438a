"""Batched Gaussian numerics shared by every filter.

Every function here is pure and works on stacks of vectors ``(N, n)`` and of
matrices ``(N, n, n)`` (a single ``(n, n)`` matrix broadcasts). One copy of each
formula lives here; the filters only compose them.

* :func:`symmetrize`, :func:`floor_eigenvalues`, :func:`make_spd` keep
  covariances symmetric positive definite (the filters symmetrise after every
  update and floor eigenvalues only where a matrix needs it).
* :func:`cholesky` is a batched Cholesky factorisation with a jitter fallback for
  the matrices that are not numerically positive definite.
* :func:`log_gaussian` is the batched log-density ``log N(r; 0, S)`` of residuals.
* :func:`weighted_mean_cov` is the weighted sample covariance (unbiased with
  reliability weights, equal to the ``1/(N-1)`` formula for uniform weights).
* :func:`cluster_moments` gives the counts, means and covariances of labelled
  clusters of rows (the PGM filters' cluster statistics).
* :func:`mixture_moments` gives ``x̂ = Σ w_i x_i``,
  ``P̂ = Σ w_i (P_i + (x_i − x̂)(x_i − x̂)ᵀ)`` (the estimate of every filter).
* the MI bound of eq. (8) built on these is :mod:`gmfloc.numerics.mi_bound`.
* :func:`sample_gaussian` draws from ``N(x_i, P_i)`` for a batch of components.

Typical use::

    from gmfloc.numerics import gaussian as g
    L = g.cholesky(P)                    # (N, n, n) lower factors
    ll = g.log_gaussian(nu, S)           # (N,) log N(nu_i; 0, S_i)
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import NotPositiveDefiniteError
from gmfloc.numerics import kernels

__all__ = [
    "LOG_2PI",
    "cholesky",
    "cholesky_pivots",
    "cluster_moments",
    "congruence",
    "floor_eigenvalues",
    "log_gaussian",
    "logsumexp",
    "mT",
    "make_spd",
    "mixture_log_pdf",
    "mixture_moments",
    "propagate_cov",
    "psd_part_root",
    "sample_gaussian",
    "sqrt_psd",
    "symmetrize",
    "weighted_mean_cov",
]

LOG_2PI = float(np.log(2.0 * np.pi))

#: Relative eigenvalue floor: no eigenvalue below this fraction of the largest.
EIG_REL_FLOOR = 1e-12
#: Absolute eigenvalue floor (in squared state units), guards all-zero matrices.
EIG_ABS_FLOOR = 1e-300


def logsumexp(a: ArrayLike, axis: int | None = None) -> NDArray | float:
    """``log Σ exp(a)`` (over ``axis``, or all entries), shifted by the maximum so it never
    overflows; ``−inf`` where every entry is ``−inf``. (A few NumPy calls: scipy's
    version costs ~100 µs per call in array-API dispatch, too much per filter step.)"""
    a = np.asarray(a, dtype=float)
    if axis is None and a.ndim == 1 and a.size:  # the per-step case: no keepdims, no where
        m1 = a.max()
        if np.isfinite(m1):
            return float(np.log(np.sum(np.exp(a - m1))) + m1)
    m = np.max(a, axis=axis, keepdims=True)
    m = np.where(np.isfinite(m), m, 0.0)
    with np.errstate(divide="ignore"):
        out = np.log(np.sum(np.exp(a - m), axis=axis, keepdims=True)) + m
    out = out.reshape(()) if axis is None else np.squeeze(out, axis=axis)
    return float(out) if axis is None else out


def symmetrize(P: NDArray) -> NDArray:
    """Return ``(P + Pᵀ) / 2`` over the last two axes."""
    return 0.5 * (P + np.swapaxes(P, -1, -2))


def mT(A: NDArray) -> NDArray:
    """Transpose of the last two axes, made contiguous: NumPy's stacked matmul is
    several times slower on a transposed (strided) operand than on a copy."""
    return np.ascontiguousarray(np.swapaxes(A, -1, -2))


def congruence(A: NDArray, P: NDArray, symmetric: bool = True) -> NDArray:
    """``A P Aᵀ`` for a stack ``P`` ``(N, n, n)`` and one ``A`` ``(m, n)`` or a stack ``A``.

    A shared ``A`` is one matrix product on the flattened stack:
    ``vec(A P Aᵀ) = (A ⊗ A) vec(P)`` (row-major ``vec``), i.e.
    ``P.reshape(N, n²) @ (A ⊗ A)ᵀ`` — one GEMM instead of ``N`` small ones.
    The result is symmetrised unless ``symmetric=False`` (for a caller that
    symmetrises a sum).
    """
    n = P.shape[-1]
    if A.ndim == 2 and P.ndim == 3:
        m = A.shape[0]
        out = (P.reshape(-1, n * n) @ np.kron(A, A).T).reshape(-1, m, m)
    elif kernels.ENABLED and A.ndim == 3 and P.ndim in (2, 3):
        return kernels.congruence_stack(A, np.broadcast_to(P, (A.shape[0], n, n)))
    else:
        out = A @ P @ mT(A)
    return symmetrize(out) if symmetric else out


def propagate_cov(F: NDArray, P: NDArray, G: NDArray, Q: NDArray | None) -> NDArray:
    """The covariance time update (paper eq. 7) of a stack: ``F_i P_i F_iᵀ + Γ_i Q Γ_iᵀ``.

    ``P`` ``(N, n, n)``; ``F`` ``(N, n, n)`` or shared ``(n, n)``; ``G`` ``(N, n, q)`` or
    shared ``(n, q)``; ``Q`` ``(q, q)``, or ``None`` for ``F_i P_i F_iᵀ`` alone (the same
    values as a zero ``Q``). Symmetric result.
    """
    if kernels.ENABLED and F.ndim == 3 and G.ndim == 3 and P.ndim == 3:
        return kernels.propagate_cov(F, P, G, np.zeros((G.shape[-1],) * 2) if Q is None else Q)
    if F.ndim == 2 and P.ndim == 3 and G.ndim == 2 and _is_identity(F):
        # F = I (a random walk): F P Fᵀ is P itself, no product to form
        return symmetrize_small(P, None if Q is None else congruence(G, Q))
    if Q is None:
        return congruence(F, P)
    return congruence(F, P) + congruence(G, Q)


def _is_identity(F: NDArray) -> bool:
    n = F.shape[0]
    return F.shape == (n, n) and bool(np.all(F == np.eye(n)))


def symmetrize_small(P: NDArray, M: NDArray | None = None) -> NDArray:
    """:func:`symmetrize` of a stack ``(N, n, n)``, plus one symmetric ``M`` ``(n, n)`` when
    given; for n ≤ 3 entry by entry (broadcasting over trailing axes of 2–3 costs several
    passes; the same values: ``(p + p)/2 = p``, so the diagonal is kept as is)."""
    n = P.shape[-1]
    if P.ndim != 3 or n > 3:
        return symmetrize(P) if M is None else symmetrize(P) + M
    out = np.empty(P.shape)
    for i in range(n):
        if M is None:
            out[:, i, i] = P[:, i, i]
        else:
            np.add(P[:, i, i], M[i, i], out=out[:, i, i])
        for j in range(i):
            v = np.add(P[:, i, j], P[:, j, i], out=out[:, i, j])
            v *= 0.5
            if M is not None:
                v += M[i, j]
            out[:, j, i] = v
    return out


def floor_eigenvalues(
    P: NDArray, rel: float = EIG_REL_FLOOR, abs_floor: float = EIG_ABS_FLOOR
) -> NDArray:
    """Symmetrise ``P`` and raise its eigenvalues to ``max(abs_floor, rel·λ_max)``.

    ``P = V Λ Vᵀ`` → ``V max(Λ, floor) Vᵀ``. Leaves well-conditioned SPD
    matrices unchanged up to round-off; turns semi-definite or slightly
    indefinite ones into the nearest (Frobenius) SPD matrix with that floor.
    2×2 matrices (the radio state's position) in closed form (:func:`_floor_2x2`): one
    whose eigenvalues are all at or above the floor is returned symmetrised and
    otherwise unchanged, which costs a few element-wise operations instead of a LAPACK
    call per step.
    """
    P = np.asarray(P, dtype=float)
    if P.shape[-2:] == (2, 2) and np.all(np.isfinite(P)):
        return _floor_2x2(P, rel, abs_floor)
    return _floor_by_eigh(P, rel, abs_floor)


def _floor_by_eigh(P: NDArray, rel: float, abs_floor: float) -> NDArray:
    """:func:`floor_eigenvalues` by LAPACK's symmetric eigen-decomposition (any size)."""
    lam, V = np.linalg.eigh(symmetrize(P))
    floor = np.maximum(abs_floor, rel * np.abs(lam[..., -1:]))
    lam = np.maximum(lam, floor)
    return symmetrize((V * lam[..., None, :]) @ np.swapaxes(V, -1, -2))


def _floor_2x2(P: NDArray, rel: float, abs_floor: float) -> NDArray:
    """:func:`floor_eigenvalues` of 2×2 matrices ``(..., 2, 2)``: with ``a, d`` the diagonal
    and ``b`` the symmetrised off-diagonal, ``λ± = (a + d)/2 ± √(((a − d)/2)² + b²)``, the
    larger one's eigenvector ``(cos θ, sin θ)``, ``θ = ½ atan2(2b, a − d)``; where
    ``λ₋`` is below ``max(abs_floor, rel |λ₊|)`` the matrix is rebuilt from the floored
    eigenvalues, elsewhere it is the symmetrised ``P`` itself."""
    if P.ndim == 2:  # one matrix (the MI bound's, every step): Python floats
        return _floor_2x2_one(P, rel, abs_floor)
    a, d = P[..., 0, 0], P[..., 1, 1]
    b = 0.5 * (P[..., 0, 1] + P[..., 1, 0])
    r = np.hypot(0.5 * (a - d), b)
    mid = 0.5 * (a + d)
    lo, hi = mid - r, mid + r
    floor = np.maximum(abs_floor, rel * np.abs(hi))
    out = symmetrize(P)
    bad = lo < floor
    if not np.any(bad):
        return out
    theta = 0.5 * np.arctan2(2.0 * b[bad], (a - d)[bad])
    c, s = np.cos(theta), np.sin(theta)
    l1, l2 = np.maximum(lo[bad], floor[bad]), np.maximum(hi[bad], floor[bad])
    off = (l2 - l1) * c * s
    out[bad] = np.stack([np.stack([l1 * s * s + l2 * c * c, off], -1),
                         np.stack([off, l1 * c * c + l2 * s * s], -1)], -2)
    return out


def _floor_2x2_one(P: NDArray, rel: float, abs_floor: float) -> NDArray:
    """:func:`_floor_2x2` of one matrix, the same arithmetic on Python floats."""
    a, d = float(P[0, 0]), float(P[1, 1])
    b = 0.5 * (float(P[0, 1]) + float(P[1, 0]))
    r = math.hypot(0.5 * (a - d), b)
    mid = 0.5 * (a + d)
    lo, hi = mid - r, mid + r
    floor = max(abs_floor, rel * abs(hi))
    if lo >= floor:
        return np.array([[a, b], [b, d]])
    theta = 0.5 * math.atan2(2.0 * b, a - d)
    c, s = math.cos(theta), math.sin(theta)
    l1, l2 = max(lo, floor), max(hi, floor)
    off = (l2 - l1) * c * s
    return np.array([[l1 * s * s + l2 * c * c, off], [off, l1 * c * c + l2 * s * s]])


def make_spd(P: NDArray) -> NDArray:
    """Symmetrise and, only where needed, eigen-floor a stack of covariances.

    Cheap path: matrices whose Cholesky factorisation succeeds are only
    symmetrised; the rest go through :func:`floor_eigenvalues`.
    """
    P = symmetrize(np.asarray(P, dtype=float))
    bad = ~_cholesky_ok(P)
    if np.any(bad):
        P = P.copy()
        if P.ndim == 2:
            return floor_eigenvalues(P)
        P[bad] = floor_eigenvalues(P[bad])
    return P


def cholesky_pivots(A: NDArray) -> NDArray:
    """Smallest Cholesky pivot of each matrix in a stack ``(..., n, n)``, scale-free.

    Runs the Cholesky recursion vectorised over the stack (a loop over the
    ``n`` columns only, on arrays laid out ``(n, n, batch)`` so every operation
    is contiguous over the batch) on the unit-diagonal scaling
    ``D^(-1/2) A D^(-1/2)``, and returns per matrix the smallest pivot
    ``d_j = L_jj²``. Like LAPACK it reads only the lower triangle. A matrix is
    positive definite exactly when every pivot is positive, so this tells
    *which* matrices of a batch fail, where :func:`numpy.linalg.cholesky` only
    says that one does.
    """
    A = np.asarray(A, dtype=float)
    if kernels.ENABLED:
        return kernels.cholesky_pivots(A)
    return _cholesky_pivots_numpy(A)


def _cholesky_pivots_numpy(A: NDArray) -> NDArray:
    """The NumPy reference of :func:`cholesky_pivots` (also used without numba)."""
    batch, n = A.shape[:-2], A.shape[-1]
    with np.errstate(all="ignore"):
        M = np.ascontiguousarray(A.reshape(-1, n, n).transpose(1, 2, 0))  # (n, n, B)
        diag = np.einsum("iib->ib", M)
        pos = diag > np.finfo(float).tiny
        s = 1.0 / np.sqrt(np.where(pos, diag, 1.0))
        L = np.zeros_like(M)
        pivots = np.full(M.shape[-1], np.inf)
        for j in range(n):  # loop over columns, vectorised over the whole stack
            Lj = L[j, :j]
            d = 1.0 - np.einsum("kb,kb->b", Lj, Lj)  # scaled M_jj = 1
            pivots = np.minimum(pivots, d)
            if j + 1 < n:
                ok = d > 0  # failed matrices get zero columns: no garbage, no denormals
                ljj = np.sqrt(np.where(ok, d, 1.0))
                inner = np.einsum("ikb,kb->ib", L[j + 1:, :j], Lj)
                col = (M[j + 1:, j] * s[j + 1:] * s[j] - inner) / ljj
                L[j + 1:, j] = np.where(ok, col, 0.0)
        pivots = np.where(~np.all(pos, axis=0) | np.isnan(pivots), -1.0, pivots)
    return pivots.reshape(batch)


def _cholesky_ok(P: NDArray) -> NDArray:
    """Mask (shape ``P.shape[:-2]``) of matrices that are safely positive definite.

    Fast path: one batched Cholesky. If it fails somewhere, decide per matrix
    by the scale-free pivots of :func:`cholesky_pivots` (``> 1e-12``).
    """
    try:
        np.linalg.cholesky(P)
        return np.ones(P.shape[:-2], dtype=bool)
    except np.linalg.LinAlgError:
        return cholesky_pivots(P) > 1e-12


#: smallest accepted relative pivot of the closed-form 2×2 kernels (else: the LAPACK path)
_PIVOT_2X2 = 1e-10


def _cholesky_2x2(P: NDArray) -> NDArray | None:
    """Closed-form ``L`` of a stack of symmetric 2×2 matrices, ``None`` if any pivot is
    not safely positive: ``L = [[√a, 0], [b/√a, √(d − b²/a)]]`` for ``P = [[a, b], [b, d]]``.
    (Batched LAPACK on 2×2 blocks costs far more than these few operations.)"""
    a, b, d = P[..., 0, 0], P[..., 0, 1], P[..., 1, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        l11 = np.sqrt(a)
        l21 = b / l11
        s = d - l21 * l21
    if not (np.all(a > 0) and np.all(s > _PIVOT_2X2 * d)):
        return None
    L = np.zeros(P.shape)
    L[..., 0, 0] = l11
    L[..., 1, 0] = l21
    L[..., 1, 1] = np.sqrt(s)
    return L


def cholesky(P: ArrayLike, max_tries: int = 10) -> NDArray:
    """Batched lower Cholesky factor ``L`` with ``L Lᵀ = P`` and a jitter fallback.

    ``P`` is symmetrised first. If the batched factorisation fails, the matrices
    that are not safely positive definite get ``ε·(tr P / n)·I`` added, with
    ``ε = 1e-12, 1e-11, …`` until the factorisation succeeds (only those
    matrices are changed). Raises :class:`~gmfloc.errors.NotPositiveDefiniteError`
    if ``max_tries`` jitters do not help (NaN entries, a clearly indefinite or
    zero matrix).
    """
    P = np.asarray(P, dtype=float)
    if kernels.ENABLED and P.ndim == 3 and P.shape[-1] > 2:
        L, ok = kernels.cholesky_stack(P)  # symmetrises and checks as it goes, in one pass
        if ok.all():
            return L
    P = symmetrize_small(P)
    if not np.isfinite(P).all():
        raise NotPositiveDefiniteError("covariance contains NaN or inf")
    if P.shape[-1] == 2:
        L = _cholesky_2x2(P)
        if L is not None:
            return L
    try:
        return np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        pass
    shape = P.shape
    P = P.reshape(-1, *shape[-2:]).copy()
    n = shape[-1]
    eye = np.eye(n)
    scale = np.trace(P, axis1=-2, axis2=-1) / n
    bad = ~_cholesky_ok(P)
    eps = 1e-12
    for _ in range(max_tries):  # loop over jitter levels, not over matrices
        P[bad] += (eps * scale[bad])[:, None, None] * eye
        try:
            return np.linalg.cholesky(P).reshape(shape)
        except np.linalg.LinAlgError:
            eps *= 10.0
    raise NotPositiveDefiniteError(
        f"{int(bad.sum())} covariance matrix(es) not positive definite even with jitter"
    )


def log_gaussian(r: ArrayLike, S: ArrayLike) -> NDArray:
    """Batched ``log N(r; 0, S)``.

    ``r`` is ``(..., m)`` and ``S`` is ``(m, m)`` (shared) or a stack that
    broadcasts against ``r`` (e.g. ``(N, m, m)`` for ``(N, m)`` residuals, or
    ``(C, m, m)`` for ``(N, C, m)``). Returns ``r.shape[:-1]``:
    ``−½ (rᵀ S⁻¹ r + log det S + m log 2π)`` through a Cholesky factor, so it is
    finite however unlikely ``r`` is (it never underflows: it is a log).
    """
    r = np.asarray(r, dtype=float)
    S = np.asarray(S, dtype=float)
    m = r.shape[-1]
    if m == 0:
        return np.zeros(r.shape[:-1])
    if m <= 2 and S.shape[-1] == m:  # closed forms (same value, far cheaper than LAPACK)
        out = _log_gaussian_small(r, S)
        if out is not None:
            return out
    L = cholesky(S)
    y = (np.linalg.inv(L) @ r[..., None])[..., 0]
    logdet = 2.0 * np.sum(np.log(np.diagonal(L, axis1=-2, axis2=-1)), axis=-1)
    return -0.5 * (np.sum(y * y, axis=-1) + logdet + m * LOG_2PI)


def _log_gaussian_small(r: NDArray, S: NDArray) -> NDArray | None:
    """``log N(r; 0, S)`` for ``m = 1`` (``r²/s``) and ``m = 2`` (the explicit inverse,
    ``rᵀ S⁻¹ r = (d r0² − 2b r0 r1 + a r1²)/det``); ``None`` unless every ``S`` is safely
    positive definite (the caller then takes the Cholesky path with its jitter)."""
    if S.shape[-1] == 1:
        s = S[..., 0, 0]
        if not np.all(s > 0):
            return None
        return -0.5 * (r[..., 0] ** 2 / s + np.log(s) + LOG_2PI)
    a, d = S[..., 0, 0], S[..., 1, 1]
    b = 0.5 * (S[..., 0, 1] + S[..., 1, 0])
    det = a * d - b * b
    if not (np.all(a > 0) and np.all(det > _PIVOT_2X2 * a * d)):
        return None
    r0, r1 = r[..., 0], r[..., 1]
    quad = (d * r0 * r0 - 2.0 * b * r0 * r1 + a * r1 * r1) / det
    return -0.5 * (quad + np.log(det) + 2.0 * LOG_2PI)


def mixture_log_pdf(x: NDArray, log_w: NDArray, means: NDArray, covs: NDArray) -> NDArray:
    """``log Σ_c w_c N(x_j; μ_c, Σ_c)`` for points ``x`` ``(N, n)`` → ``(N,)``."""
    lw = log_w - logsumexp(log_w)
    ll = log_gaussian(x[:, None, :] - means[None], covs)  # (N, C)
    return logsumexp(ll + lw[None], axis=1)


def sqrt_psd(Q: NDArray) -> NDArray:
    """A square-root factor ``G`` with ``G Gᵀ = Q`` of a PSD matrix.

    Cholesky when ``Q`` is positive definite, otherwise ``V √max(Λ, 0)``
    (so a process noise with exactly-zero variances is sampled exactly).
    """
    Q = symmetrize(np.asarray(Q, dtype=float))
    try:
        return np.linalg.cholesky(Q)
    except np.linalg.LinAlgError:
        lam, V = np.linalg.eigh(Q)
        return V * np.sqrt(np.maximum(lam, 0.0))


def psd_part_root(D: NDArray) -> NDArray:
    """Factors ``R_i`` ``(N, n, n)`` with ``R_i R_iᵀ = D_i⁺``, the positive semi-definite
    part of each symmetric ``D_i`` (its eigenvalues floored at 0): ``R_i = V_i √max(Λ_i, 0)``.

    For ``n = 2`` in closed form (a batched ``eigh`` costs ~1 µs a matrix): with
    ``D = [[a, b], [b, d]]``, ``λ = (a + d)/2 ± √(((a − d)/2)² + b²)`` and the first
    eigenvector at the angle ``θ = ½ atan2(2b, a − d)``."""
    D = np.asarray(D, dtype=float)
    if D.shape[-1] != 2:
        lam, V = np.linalg.eigh(symmetrize(D))
        return V * np.sqrt(np.maximum(lam, 0.0))[..., None, :]
    a, b, d = D[..., 0, 0], 0.5 * (D[..., 0, 1] + D[..., 1, 0]), D[..., 1, 1]
    m, r = 0.5 * (a + d), np.hypot(0.5 * (a - d), b)
    s1, s2 = np.sqrt(np.maximum(m + r, 0.0)), np.sqrt(np.maximum(m - r, 0.0))
    th = 0.5 * np.arctan2(2.0 * b, a - d)
    c, sn = np.cos(th), np.sin(th)
    R = np.empty(D.shape)
    R[..., 0, 0], R[..., 1, 0] = c * s1, sn * s1  # column 1: v₁ √λ₁
    R[..., 0, 1], R[..., 1, 1] = -sn * s2, c * s2  # column 2: v₂ √λ₂
    return R


def weighted_mean_cov(x: NDArray, w: NDArray | None = None) -> tuple[NDArray, NDArray]:
    """Weighted sample mean and (unbiased) covariance of the rows of ``x``.

    ``x̄ = Σ w_i x_i``, ``Ĉ = Σ w_i (x_i − x̄)(x_i − x̄)ᵀ / (1 − Σ w_i²)`` with
    normalised weights ``w`` (uniform when ``None``): for uniform weights this
    is exactly the ``1/(N−1)`` sample covariance of the paper's eq. (8).
    """
    N = x.shape[0]
    if w is None:
        w = np.full(N, 1.0 / N)
    mean = w @ x
    d = _center(x, mean)
    denom = 1.0 - float(w @ w)
    if denom <= 0.0:  # a single effective sample carries no spread
        denom = 1.0
    cov = (d.T * w) @ d / denom
    return mean, symmetrize(cov)


def _center(x: NDArray, mean: NDArray) -> NDArray:
    """``x − mean`` for ``x`` (N, n); for n ≤ 3 column by column (same values, a fraction of
    the cost of broadcasting over a trailing axis of 2–3)."""
    n = x.shape[1]
    if n > 3:
        return x - mean
    d = np.empty(x.shape)
    for j in range(n):
        np.subtract(x[:, j], mean[j], out=d[:, j])
    return d


def cluster_moments(y: NDArray, labels: NDArray, C: int) -> tuple[NDArray, NDArray, NDArray]:
    """Counts ``(C,)``, sample means ``(C, d)`` and unbiased covariances ``(C, d, d)``
    (``1/(n_c − 1)``; ``1`` for a cluster of one) of the clusters of ``y`` ``(N, d)``.

    Rows with label ``c ∈ 0 … C−1`` belong to cluster ``c``; label −1 rows are ignored.
    The covariances are formed from rows centred on their cluster mean (two passes).
    The compiled kernel (:func:`gmfloc.numerics.kernels.cluster_moments`) makes the two
    passes over the rows; the NumPy reference multiplies by the ``(C, N)`` one-hot
    membership matrix (one GEMM each), whose cost grows with ``C``.
    """
    y = np.asarray(y, dtype=float)
    labels = np.asarray(labels)
    if kernels.ENABLED:
        return kernels.cluster_moments(y, labels, C)
    return _cluster_moments_numpy(y, labels, C)


def _cluster_moments_numpy(y: NDArray, labels: NDArray, C: int) -> tuple[NDArray, ...]:
    """The NumPy reference of :func:`cluster_moments`."""
    N, d = y.shape
    onehot = (labels[None, :] == np.arange(C)[:, None]).astype(float)  # (C, N)
    counts = onehot.sum(axis=1)
    means = (onehot @ y) / np.maximum(counts, 1.0)[:, None]
    dev = y - means[np.maximum(labels, 0)]  # noise rows get weight 0 below
    outer = onehot @ (dev[:, :, None] * dev[:, None, :]).reshape(N, d * d)
    covs = symmetrize(outer.reshape(C, d, d) / np.maximum(counts - 1.0, 1.0)[:, None, None])
    return counts, means, covs


def mixture_moments(
    log_w: NDArray, means: NDArray, covs: NDArray | None = None
) -> tuple[NDArray, NDArray]:
    """Mean and covariance of a Gaussian mixture (or of weighted particles).

    ``x̂ = Σ w_i x_i``, ``P̂ = Σ w_i (P_i + (x_i − x̂)(x_i − x̂)ᵀ)`` with
    ``w = exp(log_w)`` normalised; ``covs=None`` means point masses (``P_i = 0``).
    """
    w = np.exp(log_w - np.max(log_w))
    w /= w.sum()
    mean = w @ means
    d = means - mean
    cov = (d.T * w) @ d
    if covs is not None:
        cov = cov + np.tensordot(w, covs, axes=1)
    return mean, symmetrize(cov)


def sample_gaussian(
    rng: np.random.Generator, means: NDArray, L: NDArray, size: int | None = None,
    index: NDArray | None = None,
) -> NDArray:
    """Draw ``x_i = μ_i + L_i ε_i``, ``ε_i ~ N(0, I)``.

    ``means`` is ``(N, n)`` and ``L`` the matching lower factors ``(N, n, n)``
    (or one shared ``(n, n)`` factor, in which case ``means`` may be ``(n,)``
    and ``size`` gives the number of draws). With ``index`` ``(N,)``, ``L`` is a
    stack ``(M, n, n)`` and draw ``i`` uses ``L[index_i]`` (the same draws as
    ``L[index]``, without gathering it).
    """
    means = np.asarray(means, dtype=float)
    if index is not None:
        eps = rng.standard_normal(means.shape)
        if kernels.ENABLED and means.ndim == 2 and means.shape[-1] > 3:
            return kernels.sample_indexed(means, L, index, eps)
        L = np.take(L, index, axis=0)
        return _add_factor_times(means, L, eps)
    if means.ndim == 1:
        N = 1 if size is None else size
        eps = rng.standard_normal((N, means.shape[0]))
        return means + eps @ L.T
    eps = rng.standard_normal(means.shape)
    if L.ndim == 2:
        return means + eps @ L.T
    return _add_factor_times(means, L, eps)


def _add_factor_times(means: NDArray, L: NDArray, eps: NDArray) -> NDArray:
    """``μ_i + L_i ε_i`` for stacks ``(N, n)``, ``(N, n, n)``, ``(N, n)``."""
    n = means.shape[-1]
    if n <= 3 and means.ndim == 2 and L.shape == (means.shape[0], n, n):
        # entry by entry (einsum over trailing axes of 2–3 costs several passes)
        out = np.empty(means.shape)
        for i in range(n):
            acc = L[:, i, 0] * eps[:, 0]
            for j in range(1, n):
                acc += L[:, i, j] * eps[:, j]
            np.add(means[:, i], acc, out=out[:, i])
        return out
    return means + np.einsum("nij,nj->ni", L, eps)
