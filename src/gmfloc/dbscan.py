"""DBSCAN for dense particle clouds: an exact grid-accelerated variant.

The PGM filters cluster thousands of particles every measurement step. Once a
cloud has contracted, nearly every particle lies within ``eps`` of most
others, and scikit-learn's DBSCAN materialises those ``O(N²)`` neighbour lists.
:func:`grid_dbscan` computes the same clustering without them
(Gunawan 2013; de Berg, Gunawan & Roeloffzen 2017):

1. Put the points in cubic cells of side ``eps/√d``: two points in one cell
   are within ``eps`` of each other.
2. *Core points* (``≥ min_pts`` points within ``eps``, itself included, as in
   scikit-learn): every point of a cell holding ``≥ min_pts`` points is core;
   the others are counted with a KD-tree radius query.
3. Clusters are the connected components of the core points under "distance
   ``≤ eps``": core points of one cell are connected; two cells whose boxes
   are within ``eps`` are joined (union–find over cells) when some pair of
   their core points is within ``eps``.
4. A non-core point within ``eps`` of a core point joins the cluster of its
   nearest core point (a *border* point); the rest are noise (label −1).

Core points, noise and the partition of core points are exactly DBSCAN's.
Border points reachable from two clusters are the one place DBSCAN itself is
order-dependent; here they go to the nearest core point. :func:`dbscan`
chooses this variant for dense clouds and scikit-learn's otherwise.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist
from sklearn.cluster import DBSCAN

__all__ = ["dbscan", "grid_dbscan"]

#: :func:`dbscan` uses the grid variant when the occupied cells hold at least
#: this many points on average (dense clouds). Below it scikit-learn is faster:
#: on 7-D tricyclist clouds of 7000 particles the two cross near 6.5 points per
#: cell (grid 2× slower at 3, 4–18× faster at 9–22).
DENSE_POINTS_PER_CELL = 6.5


def _cells(x: NDArray, eps: float) -> tuple[NDArray, NDArray, NDArray]:
    """Integer cell coordinates of the occupied cells, each point's cell, cell counts."""
    side = eps / np.sqrt(x.shape[1])
    coords = np.floor((x - x.min(axis=0)) / side).astype(np.int64)
    cells, cell_of, counts = np.unique(coords, axis=0, return_inverse=True, return_counts=True)
    return cells, cell_of.ravel(), counts


def _find(parent: NDArray, a: int) -> int:
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


def grid_dbscan(x: NDArray, eps: float, min_pts: int) -> NDArray:
    """DBSCAN labels of the rows of ``x`` (−1 = noise), computed on a grid.

    See the module docstring. Loops run over occupied *cells* (and pairs of
    neighbouring cells), never over points.
    """
    N, d = x.shape
    cells, cell_of, counts = _cells(x, eps)
    core = counts[cell_of] >= min_pts
    sparse = np.flatnonzero(~core)
    if sparse.size:
        tree = cKDTree(x)
        n_near = tree.query_ball_point(x[sparse], eps, return_length=True)
        core[sparse] = n_near >= min_pts
    labels = np.full(N, -1, dtype=np.intp)
    core_idx = np.flatnonzero(core)
    if core_idx.size == 0:
        return labels
    # core cells and their core points
    core_cells, core_cell_of = np.unique(cell_of[core_idx], return_inverse=True)
    order = np.argsort(core_cell_of, kind="stable")
    starts = np.searchsorted(core_cell_of[order], np.arange(core_cells.size + 1))
    members = [core_idx[order[starts[c]:starts[c + 1]]] for c in range(core_cells.size)]
    # candidate cell pairs: boxes within eps  ⇔  ‖max(|Δc| − 1, 0)‖ ≤ √d
    cc = cells[core_cells].astype(float)
    pairs = cKDTree(cc).query_pairs(r=2.0 * np.sqrt(d) + 1e-9, output_type="ndarray")
    if pairs.size:
        gap = np.maximum(np.abs(cc[pairs[:, 0]] - cc[pairs[:, 1]]) - 1.0, 0.0)
        pairs = pairs[np.einsum("pi,pi->p", gap, gap) <= d + 1e-9]
    parent = np.arange(core_cells.size)
    eps2 = eps * eps
    for a, b in pairs:  # loop over neighbouring core cells
        ra, rb = _find(parent, a), _find(parent, b)
        if ra == rb:
            continue
        if cdist(x[members[a]], x[members[b]], "sqeuclidean").min() <= eps2:
            parent[max(ra, rb)] = min(ra, rb)
    roots = np.array([_find(parent, c) for c in range(core_cells.size)])
    _, comp = np.unique(roots, return_inverse=True)
    labels[core_idx] = comp[core_cell_of]
    # border points: nearest core point within eps
    other = np.flatnonzero(~core)
    if other.size:
        dist, nearest = cKDTree(x[core_idx]).query(x[other], k=1)
        near = dist <= eps
        labels[other[near]] = labels[core_idx[nearest[near]]]
    return _relabel_by_first_appearance(labels)


def _relabel_by_first_appearance(labels: NDArray) -> NDArray:
    """Number clusters 0, 1, … in the order their first member appears."""
    out = np.full_like(labels, -1)
    keep = labels >= 0
    if not np.any(keep):
        return out
    uniq, first = np.unique(labels[keep], return_index=True)
    rank = np.empty(uniq.size, dtype=np.intp)
    rank[np.argsort(first)] = np.arange(uniq.size)
    out[keep] = rank[np.searchsorted(uniq, labels[keep])]
    return out


def dbscan(x: NDArray, eps: float, min_pts: int, method: str = "auto") -> NDArray:
    """DBSCAN labels (−1 = noise): ``method`` ``"grid"``, ``"sklearn"`` or ``"auto"``.

    ``"auto"`` takes the grid variant when the cloud is dense (at least
    :data:`DENSE_POINTS_PER_CELL` points per occupied cell on average), where
    scikit-learn would build ``O(N²)`` neighbour lists, and scikit-learn's
    DBSCAN otherwise.
    """
    if method == "auto":
        _, _, counts = _cells(x, eps)
        method = "grid" if x.shape[0] / counts.size >= DENSE_POINTS_PER_CELL else "sklearn"
    if method == "grid":
        return grid_dbscan(x, eps, min_pts)
    return _relabel_by_first_appearance(
        DBSCAN(eps=eps, min_samples=min_pts).fit_predict(x).astype(np.intp)
    )
