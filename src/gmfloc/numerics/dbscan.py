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
pairs (union–find, compiled with the ``fast`` extra). :func:`sklearn_dbscan` is
scikit-learn's with the same border rule, so all three give identical labels.
:func:`dbscan` ``"auto"`` runs the one expected to be fastest: a cost model
(:func:`predicted_costs`, constants measured on sweeps of cloud spreads in 2-, 3-
and 7-D: :data:`COSTS`) corrected by the times the variants take in this process
(:class:`CostMeter`). The choice changes the time, never the labels.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from gmfloc.numerics import dbscan_kernels, kernels

if TYPE_CHECKING:  # SciPy and scikit-learn load on first use: ``import gmfloc`` stays fast
    from scipy.spatial import cKDTree

__all__ = [
    "CELL_SCAN_MAX_D",
    "COSTS",
    "MARGIN",
    "MAX_PAIRS",
    "METER",
    "CostMeter",
    "choose_method",
    "dbscan",
    "expected_pairs",
    "grid_dbscan",
    "neighbouring_cells",
    "pairs_dbscan",
    "predicted_costs",
    "sklearn_dbscan",
]

#: The cost model of :func:`predicted_costs` (seconds): with ``N`` points in ``d``
#: dimensions, ``P`` point pairs within ``eps`` (:func:`expected_pairs`), ``C`` occupied grid
#: cells and ``Q`` pairs of them close enough to be compared (:func:`neighbouring_cells`),
#:
#: - grid:    ``grid_0 + grid_q · Q + grid_n · N + grid_c · C`` (a Python-level loop over
#:   cell pairs, most skipped on dense clouds: the model is rough in between, which
#:   :class:`CostMeter` corrects),
#: - pairs:   ``pairs_0 + (pairs_p + pairs_pd · d) · P + pairs_n · N`` (the KD-tree path),
#:   ``cell_0 + cell_p · P · 3^d / V_d + cell_n · N`` (the compiled cell scan, ``d ≤ 4``:
#:   ``P · 3^d / V_d`` the distances it evaluates, ``V_d`` the volume of the unit ball),
#: - sklearn: ``sk_0 + sk_p · (1 + (d − 2) / 2.5) · P + sk_n · (d / 2) · N``.
#:
#: Fitted (least squares on relative error) to the three variants' times on Gaussian
#: clouds: 2-D N = 30, 300, 3000, eps = 1, σ = 0.2 … 16; 3-D N = 3000, eps = 1,
#: σ = 0.5 … 8; 7-D N = 3000 and 7000, eps = 5, σ = 0.5 … 4, axes scaled as the
#: tricyclist's state (``python scripts/dbscan_sweep.py --fit``). The grid's fit is within
#: a factor 0.1–2 of its times (its cost depends on how soon the union–find joins the
#: cells), so its constants are scaled to the median ratio 1.
COSTS = {"grid_0": 1.3e-3, "grid_q": 2.3e-6, "grid_n": 8.8e-6, "grid_c": 3.1e-5,
         "pairs_0": 1.5e-4, "pairs_p": 5.5e-8, "pairs_pd": 1.8e-8, "pairs_n": 2.1e-6,
         "cell_0": 5e-4, "cell_p": 4.4e-9, "cell_n": 1.7e-6,
         "sk_0": 3.7e-3, "sk_p": 5e-8, "sk_n": 7e-6}

#: An untried grid or pairs variant counts ``1/MARGIN`` times its predicted cost (a margin
#: for the model's error until :class:`CostMeter` has measured it)
MARGIN = 0.67

#: :func:`pairs_dbscan` is not run when more than this many point pairs within ``eps`` are
#: expected (:func:`expected_pairs`): its memory is 16 B a pair (128 MB here), and beyond a
#: few million pairs the grid variant (dense clouds) or scikit-learn are faster
MAX_PAIRS = 8_000_000

#: :func:`pairs_dbscan` scans neighbouring cells in compiled code up to this dimension
#: (``3^d`` cells a point: 81 at ``d = 4``); above it, and without numba, a KD-tree lists
#: the pairs
CELL_SCAN_MAX_D = 4

def _cell_keys(x: NDArray, side: float) -> tuple[NDArray, NDArray, NDArray | None]:
    """``(coords, dims, key)``: each point's integer cell (side ``side``, from the lower
    edge), the grid's size and each point's row-major cell index in it — ``None`` when the
    grid has 2⁶² cells or more (an int64 index would overflow)."""
    coords = np.floor((x - x.min(axis=0)) / side).astype(np.int64)
    dims = coords.max(axis=0) + 1
    if float(np.prod(dims.astype(float))) >= 2.0**62:
        return coords, dims, None
    return coords, dims, np.ravel_multi_index(coords.T, dims)


def _cells(x: NDArray, eps: float) -> tuple[NDArray, NDArray, NDArray]:
    """Integer cell coordinates of the occupied cells (in lexicographic order), each
    point's cell, cell counts.

    The cells are found by sorting one int64 key per point (the row-major index of the
    cell in the bounding grid) when the grid has fewer than 2⁶² cells, which orders the
    cells exactly as ``np.unique(coords, axis=0)`` does at a fraction of its cost.
    """
    coords, dims, key = _cell_keys(x, eps / np.sqrt(x.shape[1]))
    if key is not None:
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
    return _with_borders(x, labels, core, eps)


def pairs_dbscan(
    x: NDArray, eps: float, min_pts: int, tree: cKDTree | None = None,
    cells: tuple[NDArray, ...] | None = None,
) -> NDArray:
    """DBSCAN labels (−1 = noise) from all point pairs within ``eps``: core points by
    neighbour counts, clusters as the connected components of the core–core pairs, border
    points to their nearest core point (as :func:`grid_dbscan`).

    With the compiled kernels and ``d ≤`` :data:`CELL_SCAN_MAX_D`, the pairs are found by
    scanning the ``3^d`` neighbouring cells of side ``eps`` of each point and never stored
    (:func:`gmfloc.numerics.dbscan_kernels.cell_dbscan`); otherwise a KD-tree lists them
    (:meth:`~scipy.spatial.cKDTree.query_pairs`, 16 B a pair: :func:`dbscan` uses this
    path only where at most :data:`MAX_PAIRS` are expected) and SciPy joins them.
    ``tree`` (a KD-tree of ``x``) and ``cells`` (:func:`_cell_lists` of ``x``, ``eps``) save
    building them again."""
    from scipy.spatial import cKDTree

    N = x.shape[0]
    if kernels.ENABLED and x.shape[1] <= CELL_SCAN_MAX_D:
        cells = _cell_lists(x, eps) if cells is None else cells
        if cells is not None:
            order, start, end, nptr, nidx, _, xs = cells
            lab_sorted = dbscan_kernels.cell_dbscan(xs, start, end, nptr, nidx,
                                                    eps * eps, min_pts)
            labels = np.empty(N, dtype=np.intp)
            labels[order] = lab_sorted
            return _relabel_by_first_appearance(labels)
    tree = cKDTree(x) if tree is None else tree
    pairs = tree.query_pairs(eps, output_type="ndarray")
    n_near = 1 + np.bincount(pairs.ravel(), minlength=N)  # itself included, as sklearn
    core = n_near >= min_pts
    labels = np.full(N, -1, dtype=np.intp)
    if not np.any(core):
        return labels
    comp = _components(N, pairs[core[pairs[:, 0]] & core[pairs[:, 1]]])
    labels[core] = comp[core]
    return _with_borders(x, labels, core, eps)


def _cell_lists(x: NDArray, eps: float) -> tuple[NDArray, ...] | None:
    """The grid of :func:`gmfloc.numerics.dbscan_kernels.cell_dbscan`
    (:func:`gmfloc.numerics.dbscan_kernels.cell_lists`: the row order that sorts the points
    by cell of side ``eps``, each occupied cell's rows ``start:end``, its occupied
    neighbouring cells as CSR ``nptr``, ``nidx``, the neighbour counts of the strided
    subset of :func:`expected_pairs`, the sorted points); ``None`` when the padded grid
    has 2⁶² cells or more (a cloud far wider than ``eps``: the KD-tree path then)."""
    return dbscan_kernels.cell_lists(x, eps, _subset_stride(x.shape[0]))


def _subset_stride(N: int) -> int:
    """The stride of the 64 to 127 points whose neighbours estimate the pairs
    (:func:`expected_pairs`)."""
    return max(1, N // 64)


def sklearn_dbscan(x: NDArray, eps: float, min_pts: int) -> NDArray:
    """scikit-learn's :class:`~sklearn.cluster.DBSCAN` with the border rule of the other
    two variants (a border point joins its nearest core point's cluster, where
    scikit-learn's gives it to the cluster that reaches it first, which depends on the
    order of the rows): the three variants give identical labels."""
    from sklearn.cluster import DBSCAN

    fit = DBSCAN(eps=eps, min_samples=min_pts).fit(x)
    core = np.zeros(x.shape[0], dtype=bool)
    core[fit.core_sample_indices_] = True
    labels = np.where(core, fit.labels_, -1).astype(np.intp)
    return _with_borders(x, labels, core, eps)


def _components(N: int, edges: NDArray) -> NDArray:
    """A component number for each of ``N`` nodes under the undirected ``edges`` ``(E, 2)``:
    union–find in a compiled loop when the kernels are enabled, SciPy's otherwise."""
    if kernels.ENABLED:
        return dbscan_kernels.pair_components(N, edges)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    graph = coo_matrix((np.ones(edges.shape[0]), (edges[:, 0], edges[:, 1])), shape=(N, N))
    return connected_components(graph, directed=False)[1]


def _with_borders(x: NDArray, labels: NDArray, core: NDArray, eps: float) -> NDArray:
    """``labels`` (set on the core points) with each non-core point within ``eps`` of a core
    point given its nearest core point's cluster (the border points; the rest stay noise),
    clusters numbered by first appearance."""
    from scipy.spatial import cKDTree

    core_idx, other = np.flatnonzero(core), np.flatnonzero(~core)
    if other.size and core_idx.size:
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
    count of an evenly strided subset of 64 to 127 points (deterministic, no random
    numbers drawn), by KD-tree radius counts."""
    from scipy.spatial import cKDTree

    N = x.shape[0]
    tree = cKDTree(x) if tree is None else tree
    sub = x[:: _subset_stride(N)]
    n_near = tree.query_ball_point(sub, eps, return_length=True)
    return 0.5 * N * (float(np.mean(n_near)) - 1.0)


def neighbouring_cells(x: NDArray, eps: float) -> tuple[int, float]:
    """``(C, Q)``: the number of occupied grid cells of :func:`grid_dbscan` and an estimate
    of the pairs of them it compares (cells whose boxes may hold points within ``eps``):
    ``C/2`` times the mean neighbour count of an evenly strided subset of 64 to 127
    cells (deterministic, as :func:`expected_pairs`)."""
    from scipy.spatial import cKDTree

    cells, _, counts = _cells(x, eps)
    C, d = counts.size, x.shape[1]
    sub = cells[:: max(1, C // 64)]
    n_near = cKDTree(cells).query_ball_point(sub, 2.0 * np.sqrt(d) + 1e-9, return_length=True)
    return C, 0.5 * C * (float(np.mean(n_near)) - 1.0)


def predicted_costs(x: NDArray, eps: float, tree=None) -> dict[str, float]:
    """Predicted seconds of ``"grid"``, ``"pairs"`` (``inf`` beyond :data:`MAX_PAIRS`) and
    ``"sklearn"`` on ``x`` (the model of :data:`COSTS`). The grid's cell pairs are counted
    only where the grid could be the cheapest (its cost is at least ``grid_0 + grid_n·N``;
    ``inf`` otherwise)."""
    return _costs(x, eps, expected_pairs(x, eps, tree))


def _costs(x: NDArray, eps: float, P: float) -> dict[str, float]:
    """:func:`predicted_costs` for ``P`` expected pairs within ``eps``."""
    N, d = x.shape
    c = COSTS
    if kernels.ENABLED and d <= CELL_SCAN_MAX_D:  # the compiled cell scan: no pair stored
        ball = math.pi ** (d / 2) / math.gamma(d / 2 + 1)
        pairs = c["cell_0"] + c["cell_p"] * P * 3**d / ball + c["cell_n"] * N
    elif P <= MAX_PAIRS:
        pairs = c["pairs_0"] + (c["pairs_p"] + c["pairs_pd"] * d) * P + c["pairs_n"] * N
    else:
        pairs = float("inf")
    cost = {
        "pairs": pairs,
        "sklearn": c["sk_0"] + c["sk_p"] * (1 + (d - 2) / 2.5) * P + c["sk_n"] * (d / 2) * N,
    }
    floor = c["grid_0"] + c["grid_n"] * N
    if floor < min(cost.values()):
        C, Q = neighbouring_cells(x, eps)
        cost["grid"] = floor + c["grid_q"] * Q + c["grid_c"] * C
    else:
        cost["grid"] = float("inf")
    return cost


class CostMeter:
    """Measured cost of the DBSCAN variants, relative to :func:`predicted_costs`.

    For each variant, dimension ``d`` and density (the octave of the mean neighbour
    count ``2P/N``: :meth:`key`) it keeps the ratio measured / predicted seconds (an
    exponential average with weight :attr:`ALPHA`), so ``"auto"`` corrects the model on
    the machine it runs on, at every density: a variant that runs slower than predicted
    is chosen less. A variant not yet measured there counts ``1/MARGIN`` times its
    prediction (scikit-learn's: once), so an untried variant must be predicted clearly
    cheaper. Every :attr:`EXPLORE`-th call at a density runs the best of the grid and
    pairs variants not chosen instead when its corrected cost is within
    :attr:`EXPLORE_WITHIN` times the best, so a variant the model over-prices is measured
    too (scikit-learn's model fits its times well, and its first call imports it, ~2 s:
    it is run only when chosen). The first call of each variant in a process is not
    measured: it loads code (scikit-learn's import, numba's compiled kernels, seconds on a
    fresh install), and one such time would price a variant out for good. The variants
    give identical labels, so the choice changes the time, never the result.
    """

    ALPHA = 0.3
    EXPLORE = 25
    EXPLORE_WITHIN = 3.0

    def __init__(self) -> None:
        self.ratio: dict[tuple[str, tuple[int, int]], float] = {}
        self.calls: dict[tuple[int, int], int] = {}
        self.cold = {"grid", "pairs", "sklearn"}  # variants not yet run in this process

    @staticmethod
    def key(N: int, d: int, pairs: float) -> tuple[int, int]:
        """``(d, octave of the mean neighbour count 2P/N)``: the cells the ratios are kept in."""
        return d, int(np.log2(1.0 + 2.0 * pairs / max(N, 1)))

    def corrected(self, cost: dict[str, float], key: tuple[int, int]) -> dict[str, float]:
        """Predicted seconds times each variant's measured ratio (or its prior)."""
        prior = {"sklearn": 1.0}
        return {m: c * self.ratio.get((m, key), prior.get(m, 1.0 / MARGIN))
                for m, c in cost.items()}

    def ranked(self, cost: dict[str, float], key: tuple[int, int]) -> tuple[list[str], dict]:
        """The variants cheapest first by corrected cost (ties by name), and those costs."""
        adj = self.corrected(cost, key)
        return sorted(adj, key=lambda m: (adj[m], m)), adj

    def choose(self, cost: dict[str, float], key: tuple[int, int]) -> str:
        """The variant to run: the cheapest corrected cost, or the runner-up on an
        exploring call."""
        ranked, adj = self.ranked(cost, key)
        n = self.calls.get(key, 0) + 1
        self.calls[key] = n
        if n % self.EXPLORE == 0:
            other = [m for m in ranked[1:] if m != "sklearn"]
            if other and adj[other[0]] <= self.EXPLORE_WITHIN * adj[ranked[0]]:
                return other[0]
        return ranked[0]

    def record(self, method: str, key: tuple[int, int], predicted: float,
               seconds: float) -> None:
        """Fold one measured call into the variant's ratio (the variant's first call in
        the process is left out: a cold start)."""
        if method in self.cold:
            self.cold.discard(method)
            return
        r = seconds / max(predicted, 1e-9)
        old = self.ratio.get((method, key))
        self.ratio[(method, key)] = r if old is None else (1 - self.ALPHA) * old + self.ALPHA * r


#: The process's :class:`CostMeter` (``"auto"`` learns the machine's costs as it runs)
METER = CostMeter()


def choose_method(x: NDArray, eps: float, tree=None) -> str:
    """The variant :func:`dbscan` ``"auto"`` would run on ``x`` now: the cheapest by
    :func:`predicted_costs` corrected by the measured costs (:data:`METER`), without
    counting a call."""
    _, _, P = _density(x, eps, tree)
    return METER.ranked(_costs(x, eps, P), CostMeter.key(x.shape[0], x.shape[1], P))[0][0]


def _density(x: NDArray, eps: float, tree=None) -> tuple[tuple[NDArray, ...] | None, object, float]:
    """``(cells, tree, P)``: the compiled cell lists where :func:`pairs_dbscan` scans cells,
    else (``cells`` ``None``) a KD-tree of ``x``; and the expected pairs within ``eps``
    (:func:`expected_pairs`, its counts taken on the cells when there are cells)."""
    cells = None
    if kernels.ENABLED and x.shape[1] <= CELL_SCAN_MAX_D:
        cells = _cell_lists(x, eps)
    if cells is None:
        from scipy.spatial import cKDTree  # only here: its first import costs milliseconds

        tree = cKDTree(x) if tree is None else tree
        return None, tree, expected_pairs(x, eps, tree)
    return cells, None, 0.5 * x.shape[0] * (float(np.mean(cells[5])) - 1.0)


def dbscan(x: NDArray, eps: float, min_pts: int, method: str = "auto") -> NDArray:
    """DBSCAN labels (−1 = noise): ``method`` ``"pairs"``, ``"grid"``, ``"sklearn"`` or
    ``"auto"``.

    The three variants give identical labels (the same core points, noise and partition
    as scikit-learn's DBSCAN; each border point in its nearest core point's cluster).
    ``"auto"`` runs the one expected to be fastest: the cost model of
    :func:`predicted_costs` (the grid for dense clouds with few neighbouring cells,
    the pairs where few pairs are expected, scikit-learn's elsewhere), corrected by what
    the variants measured in this process (:class:`CostMeter`).
    """
    import time

    if method != "auto":
        if method not in _VARIANTS:
            raise ValueError(f"dbscan: method must be auto, grid, pairs or sklearn, got "
                             f"{method!r}")
        return _VARIANTS[method](x, eps, min_pts)
    cells, tree, P = _density(x, eps)
    cost = _costs(x, eps, P)
    key = CostMeter.key(x.shape[0], x.shape[1], P)
    method = METER.choose(cost, key)
    t0 = time.perf_counter()
    labels = pairs_dbscan(x, eps, min_pts, tree, cells) if method == "pairs" else _VARIANTS[
        method](x, eps, min_pts)
    METER.record(method, key, cost[method], time.perf_counter() - t0)
    return labels


_VARIANTS = {"grid": grid_dbscan, "pairs": pairs_dbscan, "sklearn": sklearn_dbscan}


def _warm_up() -> None:
    """Load the compiled cell lists, cell scan and pair components (numba's cache: tens of
    milliseconds) in :func:`gmfloc.numerics.kernels.warm_up`, not in a timed first call."""
    x = np.linspace(0.0, 1.0, 16).reshape(8, 2)
    pairs_dbscan(x, 1.0, 4)  # d ≤ 4: the cell lists and the cell scan
    pairs_dbscan(np.zeros((8, CELL_SCAN_MAX_D + 1)), 1.0, 4)  # the KD-tree pairs' components


kernels.on_warm_up(_warm_up)
