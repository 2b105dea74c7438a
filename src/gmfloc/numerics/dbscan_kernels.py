"""Optional compiled kernels of :mod:`gmfloc.numerics.dbscan` (numba, the ``fast`` extra).

- :func:`pair_components` — connected components of a graph given as an edge list, by
  union–find;
- :func:`cell_dbscan` — DBSCAN on points sorted into cells of side ``eps``
  (:func:`gmfloc.numerics.dbscan.pairs_dbscan`'s compiled path: every pair within ``eps``
  found by scanning neighbouring cells, none stored).

Used only when :data:`gmfloc.numerics.kernels.ENABLED` (``GMFLOC_KERNELS``); the NumPy /
SciPy references are in :mod:`gmfloc.numerics.dbscan`, with the same results (tests check
both). Compiled on first use and cached on disk, like the other kernels.
"""

from __future__ import annotations

import functools
from types import SimpleNamespace

import numpy as np
from numpy.typing import NDArray

__all__ = ["cell_dbscan", "pair_components"]


@functools.cache
def _compiled() -> SimpleNamespace:
    """Import numba and define the kernels (once per process)."""
    import numba

    _jit = numba.njit(cache=True, nogil=True, fastmath=False)

    @_jit
    def _pair_components(N, a, b):  # pragma: no cover - compiled
        # union–find, the smaller index the root: parent[i] <= i throughout, so one pass in
        # increasing i resolves every node to its root (the smallest index of its component)
        parent = np.arange(N)
        for e in range(a.size):
            r = a[e]
            while parent[r] != r:
                parent[r] = parent[parent[r]]
                r = parent[r]
            s = b[e]
            while parent[s] != s:
                parent[s] = parent[parent[s]]
                s = parent[s]
            if r < s:
                parent[s] = r
            elif s < r:
                parent[r] = s
        for i in range(N):
            parent[i] = parent[parent[i]]
        return parent


    @_jit
    def _cell_dbscan(xs, start, end, nptr, nidx, eps2, min_pts):  # pragma: no cover
        # xs (N, 4) sorted by cell; cell c holds rows start[c]:end[c], its neighbouring cells
        # (itself included) are nidx[nptr[c]:nptr[c+1]]. Pass 1 counts the neighbours within
        # eps up to min_pts; pass 2 joins core pairs, each cell pair once (union–find, the
        # smaller index the root, a pair already joined is not measured); pass 3 gives each
        # non-core point within eps of a core point its nearest core point's label.
        # Everything inline: a kernel calling another compiled function is not cached by
        # numba (5 s a process). xs has 4 columns (zero-padded) and the distance is
        # unrolled: several times faster than a loop over d.
        N = xs.shape[0]
        C = start.size
        cnt = np.ones(N, dtype=np.int64)  # itself included, as scikit-learn
        for c in range(C):
            for i in range(start[c], end[c]):
                # only "at least min_pts" matters: stop counting there (on a dense cloud a
                # point's first cell usually settles it)
                a0, a1, a2, a3 = xs[i, 0], xs[i, 1], xs[i, 2], xs[i, 3]
                n_i = 1
                for q in range(nptr[c], nptr[c + 1]):
                    c2 = nidx[q]
                    for j in range(start[c2], end[c2]):
                        t0, t1 = a0 - xs[j, 0], a1 - xs[j, 1]
                        t2, t3 = a2 - xs[j, 2], a3 - xs[j, 3]
                        if j != i and t0 * t0 + t1 * t1 + t2 * t2 + t3 * t3 <= eps2:
                            n_i += 1
                            if n_i >= min_pts:
                                break
                    if n_i >= min_pts:
                        break
                cnt[i] = n_i
        core = cnt >= min_pts
        parent = np.arange(N)
        for c in range(C):
            for q in range(nptr[c], nptr[c + 1]):
                c2 = nidx[q]
                if c2 < c:
                    continue
                # skip a cell pair whose core points are all joined already (on a dense
                # cloud most are, after the first few): n_c + n_c2 finds, not n_c · n_c2
                # distances
                r0, joined = -1, True
                for cc in (c, c2):
                    for i in range(start[cc], end[cc]):
                        if core[i]:
                            r = i
                            while parent[r] != r:
                                parent[r] = parent[parent[r]]
                                r = parent[r]
                            if r0 < 0:
                                r0 = r
                            elif r != r0:
                                joined = False
                                break
                    if not joined:
                        break
                if joined:
                    continue
                for i in range(start[c], end[c]):
                    if not core[i]:
                        continue
                    a0, a1, a2, a3 = xs[i, 0], xs[i, 1], xs[i, 2], xs[i, 3]
                    r = i
                    while parent[r] != r:
                        r = parent[r]
                    for j in range(i + 1 if c2 == c else start[c2], end[c2]):
                        if not core[j]:
                            continue
                        s = j
                        while parent[s] != s:
                            parent[s] = parent[parent[s]]
                            s = parent[s]
                        if r == s:
                            continue
                        t0, t1 = a0 - xs[j, 0], a1 - xs[j, 1]
                        t2, t3 = a2 - xs[j, 2], a3 - xs[j, 3]
                        if t0 * t0 + t1 * t1 + t2 * t2 + t3 * t3 <= eps2:
                            if r < s:
                                parent[s] = r
                            else:
                                parent[r] = s
                                r = s
        labels = np.full(N, -1, dtype=np.int64)
        for i in range(N):
            parent[i] = parent[parent[i]]
            if core[i]:
                labels[i] = parent[i]
        for c in range(C):
            for i in range(start[c], end[c]):
                if core[i]:
                    continue
                a0, a1, a2, a3 = xs[i, 0], xs[i, 1], xs[i, 2], xs[i, 3]
                best, bj = eps2, -1
                for q in range(nptr[c], nptr[c + 1]):
                    c2 = nidx[q]
                    for j in range(start[c2], end[c2]):
                        if core[j]:
                            t0, t1 = a0 - xs[j, 0], a1 - xs[j, 1]
                            t2, t3 = a2 - xs[j, 2], a3 - xs[j, 3]
                            s2 = t0 * t0 + t1 * t1 + t2 * t2 + t3 * t3
                            if s2 < best or (bj < 0 and s2 <= best):
                                best, bj = s2, j
                if bj >= 0:
                    labels[i] = labels[bj]
        return labels

    return SimpleNamespace(cell_dbscan=_cell_dbscan, pair_components=_pair_components)


def pair_components(N: int, edges: NDArray) -> NDArray:
    """Component of each of ``N`` nodes under the undirected ``edges`` ``(E, 2)``: the
    smallest node index in it (``(N,)`` int64); the reference is
    :func:`scipy.sparse.csgraph.connected_components` (other numbers, the same partition)."""
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    return _compiled().pair_components(int(N), np.ascontiguousarray(e[:, 0]),
                                       np.ascontiguousarray(e[:, 1]))


def cell_dbscan(
    xs: NDArray, start: NDArray, end: NDArray, nptr: NDArray, nidx: NDArray, eps2: float,
    min_pts: int,
) -> NDArray:
    """DBSCAN of ``xs`` ``(N, d)``, ``d ≤ 4``, rows sorted by grid cell (side ``≥ eps``):
    cell ``c`` holds rows ``start[c]:end[c]`` and its neighbouring cells (itself included)
    are ``nidx[nptr[c]:nptr[c + 1]]``. Returns the labels ``(N,)``: each core point's
    cluster as the smallest row index in it, a border point its nearest core point's, −1
    noise; ``eps2`` is ``eps²``. The reference is the KD-tree path of
    :func:`gmfloc.numerics.dbscan.pairs_dbscan`."""
    i64 = np.int64
    c = np.ascontiguousarray
    xs = np.asarray(xs, dtype=float)
    if xs.shape[1] > 4:
        raise ValueError(f"cell_dbscan: at most 4 dimensions, got {xs.shape[1]}")
    x4 = np.zeros((xs.shape[0], 4))
    x4[:, : xs.shape[1]] = xs
    return _compiled().cell_dbscan(x4, c(start, dtype=i64), c(end, dtype=i64),
                                   c(nptr, dtype=i64), c(nidx, dtype=i64), float(eps2),
                                   int(min_pts))
