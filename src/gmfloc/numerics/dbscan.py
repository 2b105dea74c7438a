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
order-dependent; here they go to the nearest core point.

:func:`pairs_dbscan` is the same algorithm on the point level: all pairs within
``eps`` from a KD-tree, core points by counts, the components of the core–core
pairs. :func:`dbscan` ``"auto"`` chooses it when few pairs are expected (the
common case, several times faster than both others), the grid variant for
dense clouds and scikit-learn's otherwise — by the predicted cost of each
(:func:`predicted_costs`, a model whose constants were measured on a sweep of cloud
spreads in 2-D and 7-D: :data:`COSTS`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:  # SciPy and scikit-learn load on first use: ``import gmfloc`` stays fast
    from scipy.spatial import cKDTree

__all__ = [
    "COSTS",
    "MARGIN",
    "MAX_PAIRS",
    "choose_method",
    "dbscan",
    "expected_pairs",
    "grid_dbscan",
    "neighbouring_cells",
    "pairs_dbscan",
    "predicted_costs",
]

#: The cost model of :func:`predicted_costs` (seconds): with ``N`` points in ``d``
#: dimensions, ``P`` point pairs within ``eps`` (:func:`expected_pairs`) and ``Q`` pairs of
#: occupied grid cells close enough to be compared (:func:`neighbouring_cells`),
#:
#: - grid:    ``grid_0 + grid_q · Q + grid_n · N`` (a Python-level loop over cell pairs),
#: - pairs:   ``pairs_0 + (pairs_p + pairs_pd · d) · P + pairs_n · N``,
#: - sklearn: ``sk_0 + sk_p · (1 + (d − 2) / 2.5) · P + sk_n · (d / 2) · N`` (fitted from
#:   below: an underestimate of scikit-learn's cost only makes ``"auto"`` choose it more
#:   often).
#:
#: Fitted to timings of the three on Gaussian clouds (2-D, N = 3000, eps = 1, σ = 0.5 … 16;
#: 7-D, N = 7000, eps = 5, σ = 0.5 … 4; ``python scripts/dbscan_sweep.py``); the fixed
#: per-call costs ``*_0`` from 2-D clouds of N = 30 … 300 (scikit-learn's input checks and
#: estimator set-up: 4–5 ms a call even for 30 points, against 1–2 ms for the other two).
COSTS = {"grid_0": 1.5e-3, "grid_q": 2e-5, "grid_n": 1e-6,
         "pairs_0": 1e-3, "pairs_p": 3e-7, "pairs_pd": 9e-8, "pairs_n": 2e-6,
         "sk_0": 3e-3, "sk_p": 9e-8, "sk_n": 1e-5}

#: :func:`dbscan` ``"auto"`` takes the grid or the pairs variant only when its predicted
#: cost is at most this fraction of scikit-learn's (a margin for the model's error: the
#: choice must never be much slower than scikit-learn)
MARGIN = 0.67


#: :func:`dbscan` ``"auto"`` uses :func:`pairs_dbscan` when at most this many point pairs
#: within ``eps`` are expected (:func:`expected_pairs`): on the radio benchmark's 2-D clouds
#: (N = 3000, ~10⁵ pairs) it takes ~10 ms where the grid variant and scikit-learn take
#: 15–18 ms, on the tricyclist's 7-D clouds (N = 7000) ~90 ms against 0.7–2 s; beyond a
#: few million pairs its memory (16 B a pair) and time grow with N², and the grid variant
#: (dense clouds) or scikit-learn take over.
MAX_PAIRS = 3_000_000

def _cells(x: NDArray, eps: float) -> tuple[NDArray, NDArray, NDArray]:
    """Integer cell coordinates of the occupied cells (in lexicographic order), each
    point's cell, cell counts.

    The cells are found by sorting one int64 key per point (the row-major index of the
    cell in the bounding grid) when the grid has fewer than 2⁶² cells, which orders the
    cells exactly as ``np.unique(coords, axis=0)`` does at a fraction of its cost.
    """
    side = eps / np.sqrt(x.shape[1])
    coords = np.floor((x - x.min(axis=0)) / side).astype(np.int64)
    dims = coords.max(axis=0) + 1
    if float(np.prod(dims.astype(float))) < 2.0**62:
        key = np.ravel_multi_index(coords.T, dims)
        ukey, cell_of, counts = np.unique(key, return_inverse=True, return_counts=True)
        cells = np.column_stack(np.unravel_index(ukey, dims)).astype(np.int64)
        return cells, cell_of.ravel(), counts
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
    from scipy.spatial import cKDTree
    from scipy.spatial.distance import cdist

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
    # core cells and their core points, grouped by cell
    core_cells, core_cell_of = np.unique(cell_of[core_idx], return_inverse=True)
    order = np.argsort(core_cell_of, kind="stable")
    sizes = np.bincount(core_cell_of, minlength=core_cells.size)
    starts = np.cumsum(sizes) - sizes
    xc = x[core_idx[order]]
    # candidate cell pairs: boxes within eps  ⇔  ‖max(|Δc| − 1, 0)‖ ≤ √d
    cc = cells[core_cells].astype(float)
    pairs = cKDTree(cc).query_pairs(r=2.0 * np.sqrt(d) + 1e-9, output_type="ndarray")
    if pairs.size:
        gap = np.maximum(np.abs(cc[pairs[:, 0]] - cc[pairs[:, 1]]) - 1.0, 0.0)
        pairs = pairs[np.einsum("pi,pi->p", gap, gap) <= d + 1e-9]
    # clusters of core points: union–find over the core cells, two cells joined when
    # some pair of their core points is within eps; pairs already joined are skipped
    # (on dense clouds most are, which a vectorised all-pairs test cannot exploit: one
    # measuring every cross pair in chunks was 2× slower on the radio clouds, and far
    # slower on dense 7-D ones)
    parent = np.arange(core_cells.size)
    eps2 = eps * eps
    for a, b in pairs:  # loop over neighbouring core cells
        ra, rb = _find(parent, a), _find(parent, b)
        if ra == rb:
            continue
        xa = xc[starts[a]:starts[a] + sizes[a]]
        xb = xc[starts[b]:starts[b] + sizes[b]]
        if cdist(xa, xb, "sqeuclidean").min() <= eps2:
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


def pairs_dbscan(
    x: NDArray, eps: float, min_pts: int, tree: cKDTree | None = None
) -> NDArray:
    """DBSCAN labels (−1 = noise) from all point pairs within ``eps`` (a KD-tree's
    :meth:`~scipy.spatial.cKDTree.query_pairs`): core points by neighbour counts, clusters
    as the connected components of the core–core pairs
    (:func:`scipy.sparse.csgraph.connected_components`), border points to their nearest
    core point (as :func:`grid_dbscan`). Memory and time grow with the number of pairs:
    :func:`dbscan` uses it only where few are expected (:data:`MAX_PAIRS`)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    N = x.shape[0]
    tree = cKDTree(x) if tree is None else tree
    pairs = tree.query_pairs(eps, output_type="ndarray")
    n_near = 1 + np.bincount(pairs.ravel(), minlength=N)  # itself included, as sklearn
    core = n_near >= min_pts
    labels = np.full(N, -1, dtype=np.intp)
    core_idx = np.flatnonzero(core)
    if core_idx.size == 0:
        return labels
    both = core[pairs[:, 0]] & core[pairs[:, 1]]
    cc = pairs[both]
    graph = coo_matrix((np.ones(cc.shape[0]), (cc[:, 0], cc[:, 1])), shape=(N, N))
    _, comp = connected_components(graph, directed=False)
    labels[core_idx] = comp[core_idx]
    other = np.flatnonzero(~core)
    if other.size:
        dist, nearest = cKDTree(x[core_idx]).query(x[other], k=1, distance_upper_bound=eps)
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


def expected_pairs(x: NDArray, eps: float, tree: cKDTree | None = None) -> float:
    """Estimated number of point pairs within ``eps``: ``N/2`` times the mean neighbour
    count of an evenly strided subset of at most 256 points (deterministic, no random
    numbers drawn), by KD-tree radius counts."""
    from scipy.spatial import cKDTree

    N = x.shape[0]
    tree = cKDTree(x) if tree is None else tree
    sub = x[:: max(1, N // 256)]
    n_near = tree.query_ball_point(sub, eps, return_length=True)
    return 0.5 * N * (float(np.mean(n_near)) - 1.0)


def neighbouring_cells(x: NDArray, eps: float) -> tuple[int, float]:
    """``(C, Q)``: the number of occupied grid cells of :func:`grid_dbscan` and an estimate
    of the pairs of them it compares (cells whose boxes may hold points within ``eps``):
    ``C/2`` times the mean neighbour count of an evenly strided subset of at most 256
    cells (deterministic, as :func:`expected_pairs`)."""
    from scipy.spatial import cKDTree

    cells, _, counts = _cells(x, eps)
    C, d = counts.size, x.shape[1]
    sub = cells[:: max(1, C // 256)]
    n_near = cKDTree(cells).query_ball_point(sub, 2.0 * np.sqrt(d) + 1e-9, return_length=True)
    return C, 0.5 * C * (float(np.mean(n_near)) - 1.0)


def predicted_costs(x: NDArray, eps: float, tree=None) -> dict[str, float]:
    """Predicted seconds of ``"grid"``, ``"pairs"`` (``inf`` beyond :data:`MAX_PAIRS`) and
    ``"sklearn"`` on ``x`` (the model of :data:`COSTS`)."""
    N, d = x.shape
    P = expected_pairs(x, eps, tree)
    _, Q = neighbouring_cells(x, eps)
    c = COSTS
    return {
        "grid": c["grid_0"] + c["grid_q"] * Q + c["grid_n"] * N,
        "pairs": c["pairs_0"] + (c["pairs_p"] + c["pairs_pd"] * d) * P + c["pairs_n"] * N
        if P <= MAX_PAIRS else float("inf"),
        "sklearn": c["sk_0"] + c["sk_p"] * (1 + (d - 2) / 2.5) * P + c["sk_n"] * (d / 2) * N,
    }


def choose_method(x: NDArray, eps: float, tree=None) -> str:
    """The variant :func:`dbscan` ``"auto"`` runs on ``x``: the cheapest by
    :func:`predicted_costs`, the grid or pairs variant only when at most :data:`MARGIN`
    times scikit-learn's cost."""
    cost = predicted_costs(x, eps, tree)
    best = min(("grid", "pairs"), key=lambda m: cost[m])
    return best if cost[best] <= MARGIN * cost["sklearn"] else "sklearn"


def dbscan(x: NDArray, eps: float, min_pts: int, method: str = "auto") -> NDArray:
    """DBSCAN labels (−1 = noise): ``method`` ``"pairs"``, ``"grid"``, ``"sklearn"`` or
    ``"auto"``.

    ``"auto"`` runs :func:`choose_method`'s variant: the one with the lowest predicted
    cost (:func:`predicted_costs`) — the grid variant for dense clouds with few
    neighbouring cells (its union–find joins whole cells at once, where pair lists grow
    as ``O(N²)``), :func:`pairs_dbscan` where few pairs are expected, scikit-learn's
    elsewhere, and scikit-learn's unless another is predicted clearly faster
    (:data:`MARGIN`). Grid and pairs give identical labels; scikit-learn's differ only in
    the border points reachable from two clusters.
    """
    from scipy.spatial import cKDTree
    from sklearn.cluster import DBSCAN

    tree = None
    if method == "auto":
        tree = cKDTree(x)
        method = choose_method(x, eps, tree)
    if method == "grid":
        return grid_dbscan(x, eps, min_pts)
    if method == "pairs":
        return pairs_dbscan(x, eps, min_pts, tree)
    return _relabel_by_first_appearance(
        DBSCAN(eps=eps, min_samples=min_pts).fit_predict(x).astype(np.intp)
    )
