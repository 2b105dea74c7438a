"""Optional compiled kernels of :mod:`gmfloc.numerics.dbscan` (numba, the ``fast`` extra).

- :func:`pair_components` — connected components of a graph given as an edge list, by
  union–find;
- :func:`cell_lists` — the points sorted into cells of side ``eps``, each cell's occupied
  neighbouring cells, and the neighbour counts of a strided subset (the density
  :func:`gmfloc.numerics.dbscan.dbscan` ``"auto"`` chooses by);
- :func:`cell_dbscan` — DBSCAN on those cells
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

__all__ = ["cell_dbscan", "cell_lists", "pair_components"]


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
        stamp = np.full(N, -1, dtype=np.int64)  # the cell pair that last counted a root
        pair = 0
        for c in range(C):
            for q in range(nptr[c], nptr[c + 1]):
                c2 = nidx[q]
                if c2 < c:
                    continue
                # the components among the two cells' core points: none to join when
                # there is one (on a dense cloud most pairs, after the first few), and the
                # scan stops as soon as there is one (each join merges two of them) — so a
                # dense cell costs n_c finds, not n_c² distances
                pair += 1
                ncomp = 0
                for cc in (c, c2):
                    for i in range(start[cc], end[cc]):
                        if core[i]:
                            r = i
                            while parent[r] != r:
                                parent[r] = parent[parent[r]]
                                r = parent[r]
                            if stamp[r] != pair:
                                stamp[r] = pair
                                ncomp += 1
                    if c2 == c:
                        break
                if ncomp <= 1:
                    continue
                for i in range(start[c], end[c]):
                    if ncomp <= 1:
                        break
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
                            ncomp -= 1
                            if ncomp <= 1:
                                break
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

    @_jit
    def _cell_lists(x, eps, stride):  # pragma: no cover - compiled
        # Each point's key: its row-major cell index (cells of side eps from the cloud's
        # lower corner) in a grid padded by one empty cell on each side, so key ± a stride
        # never wraps onto another row. The occupied neighbouring cells of cell c in one
        # row of cells (the first d-1 axes offset by -1, 0 or 1) are those with keys
        # t-1 … t+1, t = key_c + the row's offset: adjacent in the sorted keys, and t grows
        # with c, so one pointer per row walks the sorted cell keys once (no search).
        N, d = x.shape
        eps2 = eps * eps
        lo = np.empty(d)
        dims = np.empty(d)
        for a in range(d):
            lo[a], hi = x[0, a], x[0, a]
            for i in range(N):
                lo[a] = min(lo[a], x[i, a])
                hi = max(hi, x[i, a])
            dims[a] = np.floor((hi - lo[a]) / eps) + 3.0
        if np.prod(dims) >= 2.0**62:  # an int64 key would overflow: the caller's KD-tree
            e = np.empty(0, dtype=np.int64)
            return False, (e, e, e, e, e, e), np.empty((0, 4))
        strides = np.ones(d, dtype=np.int64)
        for a in range(d - 2, -1, -1):
            strides[a] = strides[a + 1] * np.int64(dims[a + 1])
        R = 3 ** (d - 1)
        row_offsets = np.zeros(R, dtype=np.int64)  # ascending: the first axis slowest
        for r in range(R):
            q = r
            for a in range(d - 2, -1, -1):
                row_offsets[r] += (q % 3 - 1) * strides[a]
                q //= 3
        key = np.zeros(N, dtype=np.int64)
        for i in range(N):
            for a in range(d):
                key[i] += (np.int64(np.floor((x[i, a] - lo[a]) / eps)) + 1) * strides[a]
        order = np.argsort(key, kind="mergesort")
        ks = key[order]
        C = 1
        for i in range(1, N):
            if ks[i] != ks[i - 1]:
                C += 1
        start = np.empty(C, dtype=np.int64)
        ck = np.empty(C, dtype=np.int64)
        start[0], ck[0] = 0, ks[0]
        c = 0
        for i in range(1, N):
            if ks[i] != ks[i - 1]:
                c += 1
                start[c], ck[c] = i, ks[i]
        end = np.empty(C, dtype=np.int64)
        end[: C - 1] = start[1:]
        end[C - 1] = N
        ptr = np.zeros(R, dtype=np.int64)
        nptr = np.empty(C + 1, dtype=np.int64)
        nidx = np.empty(C * 3 * R, dtype=np.int64)
        m = 0
        for c in range(C):
            nptr[c] = m
            for r in range(R):
                t = ck[c] + row_offsets[r]
                p = ptr[r]
                while p < C and ck[p] < t - 1:
                    p += 1
                ptr[r] = p
                while p < C and ck[p] <= t + 1:
                    nidx[m] = p
                    m += 1
                    p += 1
        nptr[C] = m
        # neighbour counts (itself included, as a KD-tree radius count) of rows 0, stride, …
        # (the distance loop is _cell_dbscan's, written again: a cached numba kernel cannot
        # call another compiled function)
        xs = np.zeros((N, 4))  # sorted by cell, zero-padded to 4 columns
        cell_of = np.empty(N, dtype=np.int64)  # by the rows of x: the cell, the sorted row
        row_of = np.empty(N, dtype=np.int64)
        for c in range(C):
            for i in range(start[c], end[c]):
                cell_of[order[i]], row_of[order[i]] = c, i
                for a in range(d):
                    xs[i, a] = x[order[i], a]
        S = (N + stride - 1) // stride
        n_near = np.zeros(S, dtype=np.int64)
        for s in range(S):
            c, i = cell_of[s * stride], row_of[s * stride]
            a0, a1, a2, a3 = xs[i, 0], xs[i, 1], xs[i, 2], xs[i, 3]
            n = 0
            for q in range(nptr[c], nptr[c + 1]):
                c2 = nidx[q]
                for j in range(start[c2], end[c2]):
                    t0, t1 = a0 - xs[j, 0], a1 - xs[j, 1]
                    t2, t3 = a2 - xs[j, 2], a3 - xs[j, 3]
                    if t0 * t0 + t1 * t1 + t2 * t2 + t3 * t3 <= eps2:
                        n += 1
            n_near[s] = n
        return True, (order, start, end, nptr, nidx[:m].copy(), n_near), xs

    return SimpleNamespace(cell_dbscan=_cell_dbscan, cell_lists=_cell_lists,
                           pair_components=_pair_components)


def pair_components(N: int, edges: NDArray) -> NDArray:
    """Component of each of ``N`` nodes under the undirected ``edges`` ``(E, 2)``: the
    smallest node index in it (``(N,)`` int64); the reference is
    :func:`scipy.sparse.csgraph.connected_components` (other numbers, the same partition)."""
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    return _compiled().pair_components(int(N), np.ascontiguousarray(e[:, 0]),
                                       np.ascontiguousarray(e[:, 1]))


def cell_lists(x: NDArray, eps: float, stride: int) -> tuple[NDArray, ...] | None:
    """The cell grid of :func:`cell_dbscan` for ``x`` ``(N, d)``, ``d ≤ 4``: cells of side
    ``eps`` from the cloud's lower corner, in a grid padded by one empty cell on every
    side (so that every neighbouring cell's row-major key is in range).

    Returns ``(order, start, end, nptr, nidx, n_near, xs)``: the row order that sorts the
    points by cell (stable), each occupied cell's sorted rows ``start:end`` (cells in
    increasing key), its occupied neighbouring cells — itself included, in increasing
    key — as CSR ``nidx[nptr[c]:nptr[c + 1]]``, the number of points within ``eps``
    (itself included) of the rows ``0, stride, 2·stride, …`` of ``x``, and ``x[order]``
    zero-padded to 4 columns. ``None`` when the grid has 2⁶² cells or more (an int64 key
    would overflow)."""
    x = np.ascontiguousarray(x, dtype=float)
    if x.shape[1] > 4:
        raise ValueError(f"cell_lists: at most 4 dimensions, got {x.shape[1]}")
    ok, lists, xs = _compiled().cell_lists(x, float(eps), int(stride))
    return (*lists, xs) if ok else None


def cell_dbscan(
    xs: NDArray, start: NDArray, end: NDArray, nptr: NDArray, nidx: NDArray, eps2: float,
    min_pts: int,
) -> NDArray:
    """DBSCAN of ``xs`` ``(N, d)``, ``d ≤ 4`` (a zero-padded column changes nothing), rows
    sorted by grid cell (side ``≥ eps``):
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
    x4 = xs if xs.shape[1] == 4 and xs.flags.c_contiguous else np.zeros((xs.shape[0], 4))
    if x4 is not xs:
        x4[:, : xs.shape[1]] = xs
    return _compiled().cell_dbscan(x4, c(start, dtype=i64), c(end, dtype=i64),
                                   c(nptr, dtype=i64), c(nidx, dtype=i64), float(eps2),
                                   int(min_pts))
