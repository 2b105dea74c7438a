"""Optional compiled kernels for the small-matrix work of every component.

NumPy runs ``(N, n, n)`` stacks of 7×7 matrices as a sequence of whole-stack
operations, each with its own temporaries; for the GMF's covariance
propagation (eq. 7), its MI test (eq. 8) and its scalar-channel Kalman update
(eq. 9–13) that costs several times the arithmetic. These kernels do the same
arithmetic one component at a time in compiled loops (`numba
<https://numba.pydata.org>`_, the optional extra ``gmfloc[fast]``):

- :func:`congruence_stack` — ``A_i P_i A_iᵀ`` (symmetric result) for stacks
  ``A`` ``(N, m, n)``, ``P`` ``(N, n, n)``, and :func:`propagate_cov`,
  ``F_i P_i F_iᵀ + G_i Q G_iᵀ`` in one pass (eq. 7); both skip the zeros of the
  Jacobians, which are mostly sparse;
- :func:`cholesky_pivots` — the smallest scale-free Cholesky pivot of each
  matrix (the test behind :func:`gmfloc.numerics.mi_bound.mi_violated`);
- :func:`ekf_update_scalar` — the Joseph-form update for one measured channel
  (unrolled for ``n = 2``), and :func:`innovation_scalar`, its ``S = H P Hᵀ + R``;
- :func:`mi_replace_shared` — the MI test and replacement (eq. 8) against one bound,
  without forming the ``N`` differences ``P_bound − P_i``;
- :func:`cluster_moments` — the counts, means and covariances of labelled clusters of
  rows (the PGM filters), two passes over the rows whatever the number of clusters;
- :func:`cholesky_stack` and :func:`sample_indexed` — the GMF resampling draw (eq. 14):
  one factor per distinct parent, ``x_i = μ_i + L_{a_i} ε_i`` without gathering factors;
- :func:`wall_losses` — the total loss of the walls each straight path crosses (the
  simulator's multi-wall term and the map-aware radio model's), without the ``(K, W)``
  crossing table.

The DBSCAN kernels are in :mod:`gmfloc.numerics.dbscan_kernels`, the mixture
reduction's k-d partition in :mod:`gmfloc.numerics.reduction` (same switch).

Each has a NumPy reference in :mod:`gmfloc.numerics.gaussian` / :mod:`gmfloc.numerics.kalman`
with the same semantics, and those modules call the kernel only when
:data:`ENABLED`. The environment variable ``GMFLOC_KERNELS`` chooses:
``auto`` (default: numba when it imports), ``numpy`` (always the reference),
``numba`` (fail at import if numba is missing). The kernels are serial (one
thread), like every Monte Carlo worker, and deterministic; results agree with
the references to round-off (tests check both on random input).
"""

from __future__ import annotations

import functools
import importlib.util
import os
from types import SimpleNamespace

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "ENABLED",
    "cholesky_pivots",
    "cholesky_stack",
    "cluster_moments",
    "congruence_stack",
    "ekf_update_scalar",
    "innovation_scalar",
    "mi_replace_shared",
    "on_warm_up",
    "propagate_cov",
    "sample_indexed",
    "wall_losses",
    "warm_up",
]

_CHOICE = os.environ.get("GMFLOC_KERNELS", "auto").strip().lower()
if _CHOICE not in ("auto", "numpy", "numba"):
    raise ImportError(f"GMFLOC_KERNELS: expected auto, numpy or numba, got {_CHOICE!r}")

#: True when the compiled kernels are in use (numba is importable and not switched off);
#: numba itself is imported, and the kernels loaded, on first use (importing it costs ~1.7 s)
ENABLED = _CHOICE != "numpy" and importlib.util.find_spec("numba") is not None
if _CHOICE == "numba" and not ENABLED:
    raise ImportError("GMFLOC_KERNELS=numba, but numba is not installed (pip install gmfloc[fast])")


@functools.cache
def _compiled() -> SimpleNamespace:
    """Import numba and define the kernels (once per process)."""
    import numba

    _jit = numba.njit(cache=True, nogil=True, fastmath=False)

    @_jit
    def _congruence_stack(A, P):  # pragma: no cover - compiled
        # zeros of A are skipped: Jacobians are mostly sparse (the tricyclist's F is I plus
        # 4 entries), so this does a fraction of the dense 2·m·n² multiply-adds
        N, m, n = A.shape
        out = np.empty((N, m, m))
        tmp = np.empty((m, n))
        acc = np.empty((m, m))
        for i in range(N):
            tmp[:, :] = 0.0
            for r in range(m):  # tmp = A P
                for k in range(n):
                    a = A[i, r, k]
                    if a != 0.0:
                        for c in range(n):
                            tmp[r, c] += a * P[i, k, c]
            acc[:, :] = 0.0
            for c in range(m):  # acc = tmp Aᵀ, lower triangle
                for k in range(n):
                    a = A[i, c, k]
                    if a != 0.0:
                        for r in range(c, m):
                            acc[r, c] += tmp[r, k] * a
            for r in range(m):
                for c in range(r + 1):
                    out[i, r, c] = acc[r, c]
                    out[i, c, r] = acc[r, c]
        return out

    @_jit
    def _propagate_cov(F, P, G, Q):  # pragma: no cover - compiled
        # F_i P_i F_iᵀ + G_i Q G_iᵀ, zeros of F and G skipped (see _congruence_stack); its
        # loops are not shared with _congruence_stack through a jitted helper on purpose:
        # that was measured 1.8 → 2.6 ms at N = 7000, n = 7 (the F and G rows fused here)
        N, n, _ = P.shape
        q = Q.shape[0]
        out = np.empty((N, n, n))
        tmp = np.empty((n, n))
        tq = np.empty((n, q))
        acc = np.empty((n, n))
        for i in range(N):
            tmp[:, :] = 0.0
            tq[:, :] = 0.0
            for r in range(n):
                for k in range(n):
                    a = F[i, r, k]
                    if a != 0.0:
                        for c in range(n):
                            tmp[r, c] += a * P[i, k, c]
                for k in range(q):
                    g = G[i, r, k]
                    if g != 0.0:
                        for c in range(q):
                            tq[r, c] += g * Q[k, c]
            acc[:, :] = 0.0
            for c in range(n):
                for k in range(n):
                    a = F[i, c, k]
                    if a != 0.0:
                        for r in range(c, n):
                            acc[r, c] += tmp[r, k] * a
                for k in range(q):
                    g = G[i, c, k]
                    if g != 0.0:
                        for r in range(c, n):
                            acc[r, c] += tq[r, k] * g
            for r in range(n):
                for c in range(r + 1):
                    out[i, r, c] = acc[r, c]
                    out[i, c, r] = acc[r, c]
        return out

    @_jit
    def _cholesky_pivots(A):  # pragma: no cover - compiled
        B, n = A.shape[0], A.shape[1]
        out = np.empty(B)
        L = np.zeros((n, n))
        s = np.empty(n)
        tiny = np.finfo(np.float64).tiny
        for b in range(B):
            ok = True
            for j in range(n):
                dj = A[b, j, j]
                if not dj > tiny:
                    ok = False
                    break
                s[j] = 1.0 / np.sqrt(dj)
            if not ok:
                out[b] = -1.0
                continue
            piv = np.inf
            for j in range(n):
                d = 1.0
                for k in range(j):
                    d -= L[j, k] * L[j, k]
                if d != d:  # NaN
                    piv = -1.0
                    break
                if d < piv:
                    piv = d
                if not d > 0.0:  # a failed pivot: the verdict (≤ 0) cannot change
                    break
                ljj = np.sqrt(d)
                for r in range(j + 1, n):
                    acc = A[b, r, j] * s[r] * s[j]
                    for k in range(j):
                        acc -= L[r, k] * L[j, k]
                    L[r, j] = acc / ljj
            out[b] = piv
        return out

    @_jit
    def _ekf_update_scalar(x, P, nu, H, R):  # pragma: no cover - compiled
        N, n = x.shape
        x_new = np.empty((N, n))
        P_new = np.empty((N, n, n))
        S = np.empty(N)
        u = np.empty(n)
        K = np.empty(n)
        if n == 2:  # unrolled (the radio model): the same arithmetic in the same order
            for i in range(N):
                h0 = H[i, 0]
                h1 = H[i, 1]
                p00 = P[i, 0, 0]
                p01 = P[i, 0, 1]
                p10 = P[i, 1, 0]
                p11 = P[i, 1, 1]
                u0 = p00 * h0 + p01 * h1
                u1 = p10 * h0 + p11 * h1
                s = R + h0 * u0 + h1 * u1
                S[i] = s
                k0 = u0 / s
                k1 = u1 / s
                x_new[i, 0] = x[i, 0] + k0 * nu[i]
                x_new[i, 1] = x[i, 1] + k1 * nu[i]
                v = p00 - k0 * u0 - u0 * k0 + s * k0 * k0
                P_new[i, 0, 0] = 0.5 * (v + v)
                v = p10 - k1 * u0 - u1 * k0 + s * k1 * k0
                w = p01 - k0 * u1 - u0 * k1 + s * k0 * k1
                v = 0.5 * (v + w)
                P_new[i, 1, 0] = v
                P_new[i, 0, 1] = v
                v = p11 - k1 * u1 - u1 * k1 + s * k1 * k1
                P_new[i, 1, 1] = 0.5 * (v + v)
            return x_new, P_new, S
        for i in range(N):
            for r in range(n):
                acc = 0.0
                for c in range(n):
                    acc += P[i, r, c] * H[i, c]
                u[r] = acc
            s = R
            for r in range(n):
                s += H[i, r] * u[r]
            S[i] = s
            for r in range(n):
                K[r] = u[r] / s
                x_new[i, r] = x[i, r] + K[r] * nu[i]
            for r in range(n):
                for c in range(r + 1):
                    v = P[i, r, c] - K[r] * u[c] - u[r] * K[c] + s * K[r] * K[c]
                    w = P[i, c, r] - K[c] * u[r] - u[c] * K[r] + s * K[c] * K[r]
                    v = 0.5 * (v + w)
                    P_new[i, r, c] = v
                    P_new[i, c, r] = v
        return x_new, P_new, S


    @_jit
    def _mi_replace_shared(P, Pb):  # pragma: no cover - compiled
        # per component: the smallest scale-free pivot of A = Pb − P_i (as _cholesky_pivots),
        # violated when ≤ 0 (or a non-positive diagonal / NaN); violators get Pb
        N, n = P.shape[0], P.shape[1]
        out = np.empty((N, n, n))
        bad = np.empty(N, dtype=np.bool_)
        A = np.empty((n, n))
        L = np.zeros((n, n))
        s = np.empty(n)
        tiny = np.finfo(np.float64).tiny
        for i in range(N):
            for r in range(n):
                for c in range(r + 1):
                    A[r, c] = Pb[r, c] - P[i, r, c]
            ok = True
            for j in range(n):
                dj = A[j, j]
                if not dj > tiny:
                    ok = False
                    break
                s[j] = 1.0 / np.sqrt(dj)
            if ok:
                for j in range(n):
                    d = 1.0
                    for k in range(j):
                        d -= L[j, k] * L[j, k]
                    if not d > 0.0:  # also NaN
                        ok = False
                        break
                    ljj = np.sqrt(d)
                    for r in range(j + 1, n):
                        acc = A[r, j] * s[r] * s[j]
                        for k in range(j):
                            acc -= L[r, k] * L[j, k]
                        L[r, j] = acc / ljj
            bad[i] = not ok
            if ok:
                for r in range(n):
                    for c in range(n):
                        out[i, r, c] = P[i, r, c]
            else:
                for r in range(n):
                    for c in range(n):
                        out[i, r, c] = Pb[r, c]
        return out, bad

    @_jit
    def _innovation_scalar(P, H, R):  # pragma: no cover - compiled
        # s_i = R + Σ_r h_r (P_i h)_r, the order of _ekf_update_scalar's S
        N, n = H.shape
        S = np.empty(N)
        for i in range(N):
            s = R
            for r in range(n):
                u = 0.0
                for c in range(n):
                    u += P[i, r, c] * H[i, c]
                s += H[i, r] * u
            S[i] = s
        return S

    @_jit
    def _cholesky_stack(P):  # pragma: no cover - compiled
        # lower factor of each symmetrised P_i, (P + Pᵀ)/2, column by column; ok[i] is False
        # on a pivot that is not positive and finite, or a non-finite entry — the caller then
        # takes the checked path (jitter, or the error)
        N, n = P.shape[0], P.shape[1]
        L = np.zeros((N, n, n))
        ok = np.ones(N, dtype=np.bool_)
        inf = np.inf
        for i in range(N):
            for j in range(n):
                d = P[i, j, j]
                for k in range(j):
                    d -= L[i, j, k] * L[i, j, k]
                if not (d > 0.0 and d < inf):
                    ok[i] = False
                    break
                ljj = np.sqrt(d)
                L[i, j, j] = ljj
                for r in range(j + 1, n):
                    acc = 0.5 * (P[i, r, j] + P[i, j, r])
                    if not (-inf < acc < inf):
                        ok[i] = False
                    for k in range(j):
                        acc -= L[i, r, k] * L[i, j, k]
                    L[i, r, j] = acc / ljj
                if not ok[i]:
                    break
        return L, ok

    @_jit
    def _sample_indexed(means, L, index, eps):  # pragma: no cover - compiled
        # x_i = μ_i + L_{index_i} ε_i without gathering the N factors
        N, n = means.shape
        out = np.empty((N, n))
        for i in range(N):
            Li = L[index[i]]
            for r in range(n):
                acc = means[i, r]
                for c in range(r + 1):
                    acc += Li[r, c] * eps[i, c]
                out[i, r] = acc
        return out

    @_jit
    def _cluster_moments(y, labels, C):  # pragma: no cover - compiled
        # two passes over the rows: the sums, then the outer products of the rows
        # centred on their cluster's mean (as the reference; no (C, N) membership matrix)
        N, d = y.shape
        counts = np.zeros(C)
        means = np.zeros((C, d))
        for i in range(N):
            c = labels[i]
            if c >= 0:
                counts[c] += 1.0
                for a in range(d):
                    means[c, a] += y[i, a]
        for c in range(C):
            for a in range(d):
                means[c, a] /= max(counts[c], 1.0)
        covs = np.zeros((C, d, d))
        dev = np.empty(d)
        for i in range(N):
            c = labels[i]
            if c >= 0:
                for a in range(d):
                    dev[a] = y[i, a] - means[c, a]
                for a in range(d):
                    for b in range(a, d):
                        covs[c, a, b] += dev[a] * dev[b]
        for c in range(C):
            s = 1.0 / max(counts[c] - 1.0, 1.0)
            for a in range(d):
                for b in range(a, d):
                    covs[c, a, b] *= s
                    covs[c, b, a] = covs[c, a, b]
        return counts, means, covs

    @_jit
    def _wall_losses(p, q, a, s, loss):  # pragma: no cover - compiled
        # the segment test of FloorPlan.crossings, path k against wall w, summed; p may
        # be one point (1, 2) for every path
        K, W = q.shape[0], a.shape[0]
        one = p.shape[0] == 1
        out = np.zeros(K)
        for k in range(K):
            j = 0 if one else k
            px, py = p[j, 0], p[j, 1]
            rx, ry = q[k, 0] - px, q[k, 1] - py
            acc = 0.0
            for w in range(W):
                denom = rx * s[w, 1] - ry * s[w, 0]
                if denom == 0.0:
                    continue
                apx, apy = a[w, 0] - px, a[w, 1] - py
                t = (apx * s[w, 1] - apy * s[w, 0]) / denom
                if not (0.0 < t < 1.0):
                    continue
                u = (apx * ry - apy * rx) / denom
                if 0.0 <= u < 1.0:
                    acc += loss[w]
            out[k] = acc
        return out

    return SimpleNamespace(
        wall_losses=_wall_losses,
        cluster_moments=_cluster_moments,
        cholesky_stack=_cholesky_stack,
        sample_indexed=_sample_indexed,
        mi_replace_shared=_mi_replace_shared,
        innovation_scalar=_innovation_scalar,
        congruence_stack=_congruence_stack,
        propagate_cov=_propagate_cov,
        cholesky_pivots=_cholesky_pivots,
        ekf_update_scalar=_ekf_update_scalar,
    )


_WARM = False
#: Warm-ups of compiled kernels defined in higher layers (:func:`on_warm_up`)
_MORE: list = []


def on_warm_up(fn) -> None:
    """Have :func:`warm_up` also call ``fn()`` (a higher layer's kernels, e.g. the GMF's
    fused radio update, which this layer cannot import)."""
    _MORE.append(fn)


def warm_up() -> None:
    """Load (or compile) every kernel now, once per process, so that the first filter step
    of a timed loop does not pay for it (loading the cache takes ~0.1 s per kernel)."""
    global _WARM
    for fn in _MORE if ENABLED else ():
        fn()
    _MORE.clear()
    if _WARM or not ENABLED:
        return
    P = np.eye(2)[None].repeat(2, axis=0)
    congruence_stack(P, P)
    propagate_cov(P, P, P, np.eye(2))
    cholesky_pivots(P)
    ekf_update_scalar(np.zeros((2, 2)), P, np.zeros((2, 1)), np.ones((2, 1, 2)), np.eye(1))
    innovation_scalar(P, np.ones((2, 1, 2)), np.eye(1))
    mi_replace_shared(P, np.eye(2))
    cholesky_stack(P)
    sample_indexed(np.zeros((2, 2)), P, np.zeros(2, dtype=np.int64), np.zeros((2, 2)))
    cluster_moments(np.zeros((2, 2)), np.zeros(2, dtype=np.int64), 1)
    wall_losses(np.zeros((1, 2)), np.ones((2, 2)), np.zeros((1, 2)), np.ones((1, 2)), np.ones(1))
    _WARM = True


def mi_replace_shared(P: NDArray, P_bound: NDArray) -> tuple[NDArray, NDArray]:
    """:func:`gmfloc.numerics.mi_bound.mi_replace` for a stack ``P`` ``(N, n, n)`` and one bound
    ``(n, n)``: ``(P_new, violated)``, the pivots of ``P_bound − P_i`` without forming it."""
    return _compiled().mi_replace_shared(np.ascontiguousarray(P, dtype=float),
                                         np.ascontiguousarray(P_bound, dtype=float))


def innovation_scalar(P: NDArray, H: NDArray, R: NDArray) -> NDArray:
    """:func:`gmfloc.numerics.kalman.innovation_covariance` for one channel: ``H`` ``(N, 1, n)``,
    ``P`` ``(N, n, n)``, ``R`` ``(1, 1)``; returns ``S`` ``(N, 1, 1)``."""
    S = _compiled().innovation_scalar(
        np.ascontiguousarray(P, dtype=float), np.ascontiguousarray(H[:, 0, :], dtype=float),
        float(R[0, 0]))
    return S[:, None, None]


def congruence_stack(A: NDArray, P: NDArray) -> NDArray:
    """``A_i P_i A_iᵀ`` (exactly symmetric) for ``A`` ``(N, m, n)``, ``P`` ``(N, n, n)``."""
    return _compiled().congruence_stack(np.ascontiguousarray(A, dtype=float),
                             np.ascontiguousarray(P, dtype=float))


def propagate_cov(F: NDArray, P: NDArray, G: NDArray, Q: NDArray) -> NDArray:
    """``F_i P_i F_iᵀ + G_i Q G_iᵀ`` (exactly symmetric): ``F`` ``(N, n, n)``, ``P``
    ``(N, n, n)``, ``G`` ``(N, n, q)``, ``Q`` ``(q, q)``."""
    c = np.ascontiguousarray
    return _compiled().propagate_cov(c(F, dtype=float), c(P, dtype=float), c(G, dtype=float),
                          c(Q, dtype=float))


def cholesky_stack(P: NDArray) -> tuple[NDArray, NDArray]:
    """Lower Cholesky factors of ``(P_i + P_iᵀ)/2`` for a stack ``P`` ``(N, n, n)``:
    ``(L (N, n, n), ok (N,))``, ``ok`` False where a pivot is not positive and finite or an
    entry is not finite (that ``L`` is then unusable); :func:`gmfloc.numerics.gaussian.cholesky`
    falls back to its checked path (jitter, or the error) unless every ``ok``."""
    return _compiled().cholesky_stack(np.ascontiguousarray(P, dtype=float))


def sample_indexed(means: NDArray, L: NDArray, index: NDArray, eps: NDArray) -> NDArray:
    """``x_i = μ_i + L_{index_i} ε_i``: ``means`` ``(N, n)``, ``L`` ``(M, n, n)`` lower,
    ``index`` ``(N,)`` into ``L``, ``eps`` ``(N, n)``."""
    c = np.ascontiguousarray
    return _compiled().sample_indexed(c(means, dtype=float), c(L, dtype=float),
                                      c(index, dtype=np.int64), c(eps, dtype=float))


def cluster_moments(y: NDArray, labels: NDArray, C: int) -> tuple[NDArray, NDArray, NDArray]:
    """Counts, means and unbiased covariances of the clusters ``0 … C−1`` of the rows of
    ``y`` ``(N, d)`` (label −1 ignored); see
    :func:`gmfloc.numerics.gaussian.cluster_moments`."""
    return _compiled().cluster_moments(np.ascontiguousarray(y, dtype=float),
                                       np.ascontiguousarray(labels, dtype=np.int64), int(C))


def cholesky_pivots(A: NDArray) -> NDArray:
    """Smallest scale-free Cholesky pivot per matrix of ``A`` ``(..., n, n)`` (lower
    triangle read), ``−1`` for a non-positive diagonal or NaN; see
    :func:`gmfloc.numerics.gaussian.cholesky_pivots`."""
    A = np.asarray(A, dtype=float)
    batch, n = A.shape[:-2], A.shape[-1]
    out = _compiled().cholesky_pivots(np.ascontiguousarray(A.reshape(-1, n, n)))
    return out.reshape(batch)


def ekf_update_scalar(
    x: NDArray, P: NDArray, nu: NDArray, H: NDArray, R: NDArray
) -> tuple[NDArray, NDArray, NDArray]:
    """:func:`~gmfloc.numerics.kalman.ekf_update`, one channel: ``H`` ``(N, 1, n)``,
    ``ν`` ``(N, 1)``, ``R`` ``(1, 1)``; returns ``(x, P, S (N, 1, 1))``."""
    xn, Pn, S = _compiled().ekf_update_scalar(
        np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(P, dtype=float),
        np.ascontiguousarray(nu[:, 0], dtype=float), np.ascontiguousarray(H[:, 0, :], dtype=float),
        float(R[0, 0]),
    )
    return xn, Pn, S[:, None, None]


def wall_losses(p: NDArray, q: NDArray, a: NDArray, s: NDArray, loss: NDArray) -> NDArray:
    """``(K,)`` total loss of the walls ``a_w + u s_w`` (``u ∈ [0, 1)``; ``a``, ``s``
    ``(W, 2)``, ``loss`` ``(W,)``) that the open paths ``p_k → q_k`` cross (``q`` ``(K, 2)``,
    ``p`` ``(K, 2)`` or ``(1, 2)``): the sum over
    :meth:`gmfloc.radio.sim.FloorPlan.crossings` without the table."""
    c = np.ascontiguousarray
    return _compiled().wall_losses(c(p, dtype=float), c(q, dtype=float), c(a, dtype=float),
                                   c(s, dtype=float), c(loss, dtype=float))
