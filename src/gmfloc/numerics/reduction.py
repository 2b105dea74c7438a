"""Mixture reduction: a Gaussian mixture merged to at most ``K`` components.

The GMF's ``reduce = K`` option (the paper's "hypothesis reduction and component
merging", named there as future work) merges the ``N`` fresh draws of each resampling
into at most ``K`` components. Two steps:

1. **Pre-clustering** (:func:`kd_labels`): a k-d partition of the means whitened by their
   weighted covariance ``Ĉ`` (``y_i = Ĉ^(−1/2)(x_i − x̄)``, so the cells do not depend on
   units): the cell whose merge would lose most — largest ``n_c r_c²``, ``n_c`` rows,
   ``r_c`` the widest coordinate range — is halved at the median of that coordinate, until
   there are ``K`` cells. Each split is a selection (``O(n_c)``), so the whole partition
   costs ``O(N log K)`` and no random draw; k-means (``N · K`` distances a pass, the first
   version of this option) was 10× dearer at ``K = 50`` and no more accurate on the radio
   studies ([docs/results/reduce.md]).
2. **Moment-preserving merge** (:func:`reduce_mixture`, West's merge): cell ``c`` becomes
   ``w_c = Σ w_i``, ``x_c = Σ w_i x_i / w_c``, ``P_c = Σ w_i (P_i + (x_i − x_c)(x_i −
   x_c)ᵀ) / w_c``, so the mixture's weight, mean and covariance are unchanged.

With the ``fast`` extra (:data:`gmfloc.numerics.kernels.ENABLED`) the partition runs as
one compiled loop (numba, defined here): the same cells in the same order, by Hoare's
selection instead of NumPy's ``argpartition`` (the cells are equal whenever no two rows of
a cell tie at the median it is split at; tests check both).
"""

from __future__ import annotations

import functools
from types import SimpleNamespace

import numpy as np
from numpy.typing import NDArray

from gmfloc.numerics import kernels
from gmfloc.numerics.gaussian import cholesky, cluster_moments, logsumexp, weighted_mean_cov

__all__ = ["kd_labels", "reduce_mixture"]


def kd_labels(y: NDArray, K: int) -> NDArray:
    """Labels ``(N,)`` (int64, ``0 … M−1``, ``M ≤ K``) of a k-d partition of the rows of
    ``y`` ``(N, d)`` into at most ``K`` cells: starting from one cell, the cell of largest
    ``n_c · r_c²`` (``n_c`` rows, ``r_c`` its widest coordinate range, the axis it is split
    along; the first such cell on ties) — the cell whose merge would cost most — is split
    at the median of that axis (its ``⌊n_c/2⌋`` smallest values on one side), until ``K``
    cells or none has a spread. Cells are numbered by the order of their first row.
    ``O(N log K)``: each split is a selection, not a sort. Deterministic (no random draw);
    the compiled kernel (module docstring) gives the same cells whenever no two rows of a
    split cell tie at its median."""
    y = np.ascontiguousarray(y, dtype=float)
    if kernels.ENABLED:
        return _compiled().kd_labels(y, int(K))
    return _kd_labels_numpy(y, int(K))


def _kd_labels_numpy(y: NDArray, K: int) -> NDArray:
    """The NumPy reference of :func:`kd_labels`."""
    N = y.shape[0]
    order = np.arange(N)
    cells = [(0, N)]
    spread = [_spread(y[order])]
    while len(cells) < K:
        c = int(np.argmax([n_r2 for n_r2, _ in spread]))
        if spread[c][0] <= 0.0:
            break
        s, e = cells[c]
        seg = order[s:e]
        half = (e - s) // 2
        part = np.argpartition(y[seg, spread[c][1]], half - 1)
        order[s:e] = seg[part]
        cells[c:c + 1] = [(s, s + half), (s + half, e)]
        spread[c:c + 1] = [_spread(y[order[s:s + half]]), _spread(y[order[s + half:e]])]
    labels = np.empty(N, dtype=np.int64)
    first = [int(order[s:e].min()) for s, e in cells]
    for rank, c in enumerate(np.argsort(first, kind="stable")):
        s, e = cells[c]
        labels[order[s:e]] = rank
    return labels


def _spread(y: NDArray) -> tuple[float, int]:
    """``(n · r², axis)`` of a cell's rows: ``r`` the widest coordinate range (first axis
    on ties)."""
    r = y.max(axis=0) - y.min(axis=0)
    a = int(np.argmax(r))
    return y.shape[0] * float(r[a]) * float(r[a]), a


def reduce_mixture(log_w: NDArray, x: NDArray, P: NDArray, K: int
                   ) -> tuple[NDArray, NDArray, NDArray]:
    """A mixture ``(log_w (N,), x (N, n), P)`` merged to at most ``K`` components: the
    cells of :func:`kd_labels` on the means whitened by their weighted covariance, each
    merged by West's moment-preserving rule (module docstring). ``P`` is ``(N, n, n)``, or
    one ``(n, n)`` covariance shared by every component (the GMF's draws after resampling:
    eq. 14 gives them all ``h² Ĉ``). Returns the ``M ≤ K`` merged components (log-weights
    normalised). Deterministic: no random draw."""
    w = np.exp(log_w - logsumexp(log_w))
    N, n = x.shape
    shared = P.ndim == 2
    if K >= N:  # nothing to merge
        Pk = np.broadcast_to(P, (N, n, n)).copy() if shared else P.copy()
        return np.log(w), x.copy(), Pk
    mu, C = weighted_mean_cov(x, w)
    L = cholesky(C + 1e-12 * np.trace(C) * np.eye(n))  # cholesky() jitters a 0
    labels = kd_labels((x - mu) @ np.linalg.inv(L).T, int(K))  # whitened: Ĉ^(−1/2)(x − μ)
    M = int(labels.max()) + 1  # cells 0 … M−1, none empty
    if shared and np.all(log_w == log_w[0]):
        # equal weights, one covariance: P_c = P + the cell's scatter (1/n_c)
        counts, xc, scatter = cluster_moments(x, labels, M)
        Pc = P[None] + scatter * ((counts - 1.0) / counts)[:, None, None]
        return np.log(counts / N), xc, 0.5 * (Pc + np.swapaxes(Pc, 1, 2))
    if shared:
        P = np.broadcast_to(P, (N, n, n))
    wc = np.bincount(labels, weights=w, minlength=M)
    xc = np.stack([np.bincount(labels, weights=w * x[:, j], minlength=M)
                   for j in range(n)], axis=1) / wc[:, None]
    d = x - xc[labels]
    second = (w[:, None, None] * (P + d[:, :, None] * d[:, None, :])).reshape(N, -1)
    Pc = np.stack([np.bincount(labels, weights=second[:, j], minlength=M)
                   for j in range(second.shape[1])], axis=1)
    Pc = Pc.reshape(M, n, n) / wc[:, None, None]
    return np.log(wc), xc, 0.5 * (Pc + np.swapaxes(Pc, 1, 2))


@functools.cache
def _compiled() -> SimpleNamespace:
    """Import numba and define the partition's kernel (once per process)."""
    import numba

    _jit = numba.njit(cache=True, nogil=True, fastmath=False)

    @_jit
    def _kd_spread(yy, s, e):  # pragma: no cover - compiled
        # (n · r², axis) of the rows yy[s:e] (yy: the points in the cells' order): r the
        # widest coordinate range
        d = yy.shape[1]
        best, axis = -1.0, 0
        for a in range(d):
            lo, hi = np.inf, -np.inf
            for t in range(s, e):
                v = yy[t, a]
                lo = min(lo, v)
                hi = max(hi, v)
            r = hi - lo
            if r > best:
                best, axis = r, a
        return float(e - s) * best * best, axis

    @_jit
    def _kd_select(order, yy, s, e, kth, a):  # pragma: no cover - compiled
        # Hoare's quickselect of rows s:e by column a, order and yy swapped together
        # (yy[t] = y[order[t]], read contiguously): rows s … kth the smallest
        d = yy.shape[1]
        lo, hi = s, e - 1
        while lo < hi:
            u, v, w = yy[lo, a], yy[(lo + hi) // 2, a], yy[hi, a]
            pivot = max(min(u, v), min(max(u, v), w))  # the median of three
            i, j = lo, hi
            while i <= j:
                while yy[i, a] < pivot:
                    i += 1
                while yy[j, a] > pivot:
                    j -= 1
                if i <= j:
                    order[i], order[j] = order[j], order[i]
                    for c in range(d):
                        yy[i, c], yy[j, c] = yy[j, c], yy[i, c]
                    i += 1
                    j -= 1
            if kth <= j:
                hi = j
            elif kth >= i:
                lo = i
            else:
                break

    @_jit
    def _kd_labels(y, K):  # pragma: no cover - compiled
        # the reference's splits in the same cell order (a split cell is replaced by its
        # two halves in place), selections instead of NumPy's argpartition
        N = y.shape[0]
        order = np.arange(N)
        yy = y.copy()  # the points in the cells' order
        start = np.zeros(K, dtype=np.int64)
        end = np.zeros(K, dtype=np.int64)
        pr = np.zeros(K)
        ax = np.zeros(K, dtype=np.int64)
        end[0] = N
        pr[0], ax[0] = _kd_spread(yy, 0, N)
        M = 1
        while M < K:
            c = 0
            for t in range(1, M):
                if pr[t] > pr[c]:
                    c = t
            if pr[c] <= 0.0:
                break
            s, e = start[c], end[c]
            half = (e - s) // 2
            _kd_select(order, yy, s, e, s + half - 1, ax[c])
            for t in range(M, c + 1, -1):  # make room after c
                start[t], end[t], pr[t], ax[t] = start[t - 1], end[t - 1], pr[t - 1], ax[t - 1]
            end[c] = s + half
            start[c + 1], end[c + 1] = s + half, e
            pr[c], ax[c] = _kd_spread(yy, s, s + half)
            pr[c + 1], ax[c + 1] = _kd_spread(yy, s + half, e)
            M += 1
        first = np.empty(M, dtype=np.int64)
        for c in range(M):
            m = N
            for t in range(start[c], end[c]):
                m = min(m, order[t])
            first[c] = m
        rank = np.empty(M, dtype=np.int64)
        rank[np.argsort(first)] = np.arange(M)
        labels = np.empty(N, dtype=np.int64)
        for c in range(M):
            for t in range(start[c], end[c]):
                labels[order[t]] = rank[c]
        return labels

    return SimpleNamespace(kd_labels=_kd_labels)


def _warm_up() -> None:
    _compiled().kd_labels(np.arange(4.0).reshape(2, 2), 2)


kernels.on_warm_up(_warm_up)
