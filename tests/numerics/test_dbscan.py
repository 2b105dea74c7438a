"""The grid DBSCAN gives scikit-learn's clustering: same core points, noise and partition."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.cluster import DBSCAN

from gmfloc.numerics.dbscan import MAX_PAIRS, dbscan, expected_pairs, grid_dbscan, pairs_dbscan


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
    # the same border rule (nearest core point) as the grid variant: identical labels
    np.testing.assert_array_equal(labels, grid_dbscan(x, 2.0, min_pts))


@pytest.mark.parametrize(("scale", "picked"), [(10.0, "pairs_dbscan"), (1.0, "grid_dbscan")])
def test_auto_picks_grid_for_dense_pairs_for_sparse_and_stays_exact(monkeypatch, scale, picked):
    import gmfloc.numerics.dbscan as mod

    rng = np.random.default_rng(5)
    x = rng.normal(0.0, scale, (3000, 2))
    assert expected_pairs(x, 1.0) <= MAX_PAIRS
    called = []
    real = getattr(mod, picked)

    def spy(*args, **kwargs):
        called.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(mod, picked, spy)
    np.testing.assert_array_equal(mod.dbscan(x, 1.0, 4), pairs_dbscan(x, 1.0, 4))
    assert called, picked
    np.testing.assert_array_equal(dbscan(x, 1.0, 4, "pairs"), grid_dbscan(x, 1.0, 4))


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


def test_auto_chooses_by_predicted_cost():
    """Dense 2-D clouds (few neighbouring cells) take the grid, sparse ones the pairs,
    7-D clouds with many neighbouring cells scikit-learn's, never the grid."""
    from gmfloc.numerics.dbscan import choose_method, neighbouring_cells, predicted_costs

    rng = np.random.default_rng(1)
    dense = rng.normal(0.0, 0.5, (3000, 2))
    sparse = rng.normal(0.0, 16.0, (3000, 2))
    seven = rng.normal(0.0, 1.0, (3000, 7)) * np.array([1, 1, 0.3, 0.5, 0.5, 0.05, 0.05]) * 4
    assert choose_method(dense, 1.0) == "grid"
    assert choose_method(sparse, 1.0) == "pairs"
    assert choose_method(seven, 5.0) == "sklearn"
    _, Q = neighbouring_cells(seven, 5.0)
    assert Q > 1e5 and predicted_costs(seven, 5.0)["grid"] > 10 * predicted_costs(
        seven, 5.0)["sklearn"]
    for x, eps in ((dense, 1.0), (sparse, 1.0)):  # exact whatever the choice
        np.testing.assert_array_equal(dbscan(x, eps, 4), grid_dbscan(x, eps, 4))
