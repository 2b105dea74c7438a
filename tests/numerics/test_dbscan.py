"""The grid DBSCAN gives scikit-learn's clustering: same core points, noise and partition."""

from __future__ import annotations

import importlib.util
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.cluster import DBSCAN

from gmfloc.numerics.dbscan import (
    CostMeter,
    dbscan,
    expected_pairs,
    grid_dbscan,
    pairs_dbscan,
    sklearn_dbscan,
)


def assert_same_clustering(x, eps, min_pts, labels):
    ref = DBSCAN(eps=eps, min_samples=min_pts).fit(x)
    sk = ref.labels_
    core = np.zeros(len(x), bool)
    core[ref.core_sample_indices_] = True
    np.testing.assert_array_equal(labels < 0, sk < 0)  # the same noise points
    # the same partition of the core points (labels may be permuted)
    pairs = set(zip(sk[core].tolist(), labels[core].tolist(), strict=True))
    assert len(pairs) == len(set(sk[core].tolist())) == len(set(labels[core].tolist()))
    # every border point sits within eps of a core point of its own cluster
    for i in np.flatnonzero(~core & (labels >= 0)):
        same = core & (labels == labels[i])
        assert np.min(np.linalg.norm(x[same] - x[i], axis=1)) <= eps


def blob_cloud(seed: int, d: int, blobs: int, spread: float) -> np.ndarray:
    """``blobs`` Gaussian blobs of 150 points in ``d`` dimensions, plus 30 uniform outliers."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-15, 15, (blobs, d))
    return np.vstack([c + spread * rng.standard_normal((150, d)) for c in centres]
                     + [rng.uniform(-25, 25, (30, d))])


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), d=st.integers(1, 7), blobs=st.integers(1, 4),
       spread=st.floats(0.2, 6.0), min_pts=st.integers(2, 10))
def test_grid_dbscan_matches_sklearn(seed, d, blobs, spread, min_pts):
    x = blob_cloud(seed, d, blobs, spread)
    assert_same_clustering(x, 2.0, min_pts, grid_dbscan(x, 2.0, min_pts))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), d=st.integers(1, 7), blobs=st.integers(1, 4),
       spread=st.floats(0.2, 6.0), min_pts=st.integers(2, 10))
def test_pairs_dbscan_matches_sklearn_and_grid(seed, d, blobs, spread, min_pts):
    x = blob_cloud(seed, d, blobs, spread)
    labels = pairs_dbscan(x, 2.0, min_pts)
    assert_same_clustering(x, 2.0, min_pts, labels)
    # the same border rule (nearest core point) in all three variants: identical labels
    np.testing.assert_array_equal(labels, grid_dbscan(x, 2.0, min_pts))
    np.testing.assert_array_equal(labels, sklearn_dbscan(x, 2.0, min_pts))


def test_components_numpy_and_compiled_agree(monkeypatch):
    """The union–find kernel and SciPy's connected components give the same partition."""
    import gmfloc.numerics.dbscan as mod
    from gmfloc.numerics import kernels

    rng = np.random.default_rng(3)
    edges = rng.integers(0, 400, (300, 2))
    monkeypatch.setattr(kernels, "ENABLED", False)
    ref = mod._components(500, edges)
    if not importlib.util.find_spec("numba"):
        pytest.skip("numba not installed")
    monkeypatch.setattr(kernels, "ENABLED", True)
    got = mod._components(500, edges)
    # the same partition: a bijection between the two numberings
    pairs = set(zip(ref.tolist(), got.tolist(), strict=True))
    assert len(pairs) == len(set(ref.tolist())) == len(set(got.tolist()))
    assert len(pairs) < 500  # the edges joined something


def test_a_bad_method_is_named():
    with pytest.raises(ValueError, match="method must be auto, grid, pairs or sklearn"):
        dbscan(np.zeros((5, 2)), 1.0, 2, "fast")


@pytest.mark.parametrize("method", ["auto", "grid", "pairs", "sklearn"])
def test_dense_tricyclist_like_cloud(method):
    rng = np.random.default_rng(0)
    x = rng.standard_normal((3000, 7)) * [2.5, 2.5, 0.3, 0.5, 0.5, 0.02, 0.02]
    x[:1500, 0] += 14.0  # two groups 14 m apart
    labels = dbscan(x, 5.0, 8, method)
    assert_same_clustering(x, 5.0, 8, labels)
    assert labels.max() + 1 >= 1


def test_all_noise():
    x = np.arange(10.0)[:, None] * 10
    assert np.all(grid_dbscan(x, 1.0, 3) == -1)


def test_auto_chooses_by_predicted_cost(monkeypatch):
    """A fresh meter follows the cost model: dense 2-D clouds (few neighbouring cells) take
    the grid, sparse ones the pairs, a dense 7-D cloud with many neighbouring cells
    scikit-learn's, never the grid; the labels are the same whatever the choice."""
    import gmfloc.numerics.dbscan as mod
    from gmfloc.numerics.dbscan import choose_method, neighbouring_cells, predicted_costs

    monkeypatch.setattr(mod, "METER", CostMeter())
    rng = np.random.default_rng(1)
    dense = rng.normal(0.0, 0.5, (3000, 2))
    sparse = rng.normal(0.0, 16.0, (3000, 2))
    seven = rng.normal(0.0, 0.75, (7000, 7)) * np.array([1, 1, 0.3, 0.5, 0.5, 0.05, 0.05]) * 4
    assert choose_method(dense, 1.0) == "grid"
    assert choose_method(sparse, 1.0) == "pairs"
    assert choose_method(seven, 5.0) == "sklearn"
    _, Q = neighbouring_cells(seven, 5.0)
    cost = predicted_costs(seven, 5.0)
    assert Q > 1e5 and cost["grid"] > cost["sklearn"] and cost["pairs"] > cost["sklearn"]
    for x in (dense, sparse):
        np.testing.assert_array_equal(dbscan(x, 1.0, 4), grid_dbscan(x, 1.0, 4))


def test_the_meter_learns_a_variant_is_slower_than_predicted():
    """Measured costs override the model: a variant that keeps taking 10× its prediction
    loses the choice; an over-priced grid or pairs variant is tried on an exploring call
    and wins once measured cheap; scikit-learn is never run just to explore."""
    meter = CostMeter()
    meter.cold.clear()  # every variant has run once in this process
    key = CostMeter.key(3000, 2, 1e5)
    cost = {"pairs": 0.01, "sklearn": 0.03, "grid": 0.05}
    assert meter.choose(cost, key) == "pairs"
    for _ in range(3):
        meter.record("pairs", key, cost["pairs"], 0.1)  # 10× its prediction
    assert meter.choose(cost, key) == "sklearn"
    # sklearn runs at its prediction; the grid, predicted 0.05 s (×1/MARGIN untried),
    # is within EXPLORE_WITHIN of it and is run on the next exploring call
    meter.record("sklearn", key, cost["sklearn"], 0.03)
    picks = [meter.choose(cost, key) for _ in range(CostMeter.EXPLORE)]
    assert "grid" in picks and picks.count("sklearn") == CostMeter.EXPLORE - 1
    meter.record("grid", key, cost["grid"], 0.005)
    assert meter.choose(cost, key) == "grid"
    # other dimensions and densities keep their own ratios
    assert meter.choose(cost, CostMeter.key(3000, 7, 1e5)) == "pairs"
    assert meter.choose(cost, CostMeter.key(3000, 2, 1e7)) == "pairs"
    # pairs chosen and right: the exploring calls try the grid, never scikit-learn
    fresh = CostMeter()
    cheap = {"pairs": 0.002, "sklearn": 0.006, "grid": 0.005}  # sklearn the runner-up
    picks = [fresh.choose(cheap, key) for _ in range(2 * CostMeter.EXPLORE)]
    assert "sklearn" not in picks and picks.count("grid") == 2


def test_auto_is_exact_whatever_the_meter_says(monkeypatch):
    import gmfloc.numerics.dbscan as mod

    x = blob_cloud(7, 3, 3, 1.0)
    ref = pairs_dbscan(x, 2.0, 4)
    for method in ("grid", "pairs", "sklearn"):
        meter = CostMeter()
        monkeypatch.setattr(meter, "choose", lambda cost, key, m=method: m)
        monkeypatch.setattr(mod, "METER", meter)
        for _ in range(2):  # the first call is a cold start, not measured
            np.testing.assert_array_equal(dbscan(x, 2.0, 4), ref)
        assert (method, CostMeter.key(*x.shape, expected_pairs(x, 2.0))) in meter.ratio


def test_a_cold_first_call_does_not_price_a_variant_out():
    """The first call of a variant loads code (an import, a numba compilation): seconds
    that say nothing of its cost. It is not measured, so the variant stays chosen."""
    meter = CostMeter()
    key = CostMeter.key(3000, 3, 1e5)
    cost = {"pairs": 0.002, "sklearn": 0.02, "grid": float("inf")}
    assert meter.choose(cost, key) == "pairs"
    meter.record("pairs", key, cost["pairs"], 5.0)  # compiled on first use: 2500× its cost
    assert meter.choose(cost, key) == "pairs"
    meter.record("pairs", key, cost["pairs"], 0.002)
    assert meter.ratio[("pairs", key)] == pytest.approx(1.0)
    assert meter.cold == {"grid", "sklearn"}


@pytest.mark.skipif(not importlib.util.find_spec("numba"), reason="numba not installed")
@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), d=st.integers(1, 4), blobs=st.integers(1, 4),
       spread=st.floats(0.2, 6.0), min_pts=st.integers(2, 10))
def test_the_compiled_cell_scan_equals_the_kd_tree_path(seed, d, blobs, spread, min_pts):
    from gmfloc.numerics import kernels

    x = blob_cloud(seed, d, blobs, spread)
    was = kernels.ENABLED
    try:
        kernels.ENABLED = True
        fast = pairs_dbscan(x, 2.0, min_pts)
        kernels.ENABLED = False
        ref = pairs_dbscan(x, 2.0, min_pts)
    finally:
        kernels.ENABLED = was
    np.testing.assert_array_equal(fast, ref)


def test_a_cloud_too_wide_for_the_cell_grid_takes_the_kd_tree():
    """2⁶² cells or more: the cell lists are refused and the KD-tree path runs (same labels)."""
    import gmfloc.numerics.dbscan as mod

    rng = np.random.default_rng(2)
    x = np.vstack([rng.normal(0.0, 0.1, (50, 4)), rng.normal(1e16, 0.1, (50, 4))])
    if importlib.util.find_spec("numba"):  # the cell lists are compiled code
        assert mod._cell_lists(x, 0.5) is None
    labels = pairs_dbscan(x, 0.5, 3)
    assert labels.max() == 1 and np.all(labels[:50] == 0) and np.all(labels[50:] == 1)


@pytest.mark.skipif(not importlib.util.find_spec("numba"), reason="numba not installed")
@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), d=st.integers(1, 4), blobs=st.integers(1, 3),
       spread=st.floats(0.2, 6.0))
def test_the_compiled_cell_lists_are_the_grid_and_the_kd_counts(seed, d, blobs, spread):
    """Each cell's neighbour list is every occupied cell within one step on every axis
    (brute force over the cells), and the strided counts are the KD-tree's (so ``auto``
    chooses on the same density as without the cells)."""
    from scipy.spatial import cKDTree

    import gmfloc.numerics.dbscan as mod

    x = blob_cloud(seed, d, blobs, spread)
    eps = 2.0
    order, start, end, nptr, nidx, n_near, xs = mod.dbscan_kernels.cell_lists(x, eps, 7)
    np.testing.assert_array_equal(xs[:, :d], x[order])
    coords = np.floor((x - x.min(axis=0)) / eps).astype(int)[order]
    cell = coords[start]  # each occupied cell's integer coordinates
    assert np.all(np.diff(start) > 0) and end[-1] == len(x)
    for c in range(start.size):
        np.testing.assert_array_equal(coords[start[c]:end[c]], np.broadcast_to(
            cell[c], (end[c] - start[c], d)))
        near = np.flatnonzero(np.abs(cell - cell[c]).max(axis=1) <= 1)
        np.testing.assert_array_equal(nidx[nptr[c]:nptr[c + 1]], near)
    np.testing.assert_array_equal(
        n_near, cKDTree(x).query_ball_point(x[::7], eps, return_length=True))


@pytest.mark.skipif(not importlib.util.find_spec("numba"), reason="numba not installed")
def test_warm_up_loads_the_dbscan_kernels_before_a_first_call():
    # a fresh process: kernels.warm_up() leaves each compiled DBSCAN kernel with a loaded
    # signature, so a filter's first timed PGM step does not pay numba's cache load
    import subprocess
    import sys

    code = ("from gmfloc.numerics import dbscan, dbscan_kernels, kernels\n"
            "k = dbscan_kernels._compiled()\n"
            "names = ('cell_lists', 'cell_dbscan', 'pair_components')\n"
            "before = [len(getattr(k, n).signatures) for n in names]\n"
            "kernels.warm_up()\n"
            "print(before, [len(getattr(k, n).signatures) for n in names])\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={**os.environ, "GMFLOC_KERNELS": "numba"}).stdout
    assert out.strip() == "[0, 0, 0] [1, 1, 1]", out
