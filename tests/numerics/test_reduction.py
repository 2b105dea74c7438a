"""The k-d partition behind the GMF's mixture reduction (gmfloc.numerics.reduction)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gmfloc.numerics.reduction import kd_labels, reduce_mixture


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), N=st.integers(1, 300), d=st.integers(1, 4),
       K=st.integers(1, 80))
def test_kd_cells_partition_the_rows_into_boxes(seed, N, d, K):
    """At most K cells, numbered 0 … M−1 by their first row, none empty; the cells are
    disjoint boxes (the partition of a k-d tree: for every two cells an axis on which one
    lies entirely at or below the other), and each is split until there are K of them or
    no cell has a spread (distinct rows: min(K, N) cells)."""
    rng = np.random.default_rng(seed)
    y = rng.normal(size=(N, d))
    labels = kd_labels(y, K)
    M = int(labels.max()) + 1
    assert labels.shape == (N,) and M == min(K, N)
    assert np.all(np.bincount(labels, minlength=M) > 0)
    firsts = [int(np.flatnonzero(labels == c)[0]) for c in range(M)]
    assert firsts == sorted(firsts)
    lo = np.array([y[labels == c].min(axis=0) for c in range(M)])
    hi = np.array([y[labels == c].max(axis=0) for c in range(M)])
    for a in range(M):
        for b in range(a + 1, M):
            assert np.any((hi[a] <= lo[b]) | (hi[b] <= lo[a])), (a, b)


def test_kd_splits_the_costliest_cell_at_its_median():
    """Two cells of a 1-D cloud: the ⌊N/2⌋ smallest values and the rest; the costliest
    cell (n · range²) is split next, so a wide sparse tail is cut before a dense core."""
    y = np.arange(10.0)[:, None]
    np.testing.assert_array_equal(kd_labels(y, 2), [0] * 5 + [1] * 5)
    y = np.concatenate([np.linspace(0.0, 1.0, 90), np.linspace(50.0, 100.0, 10)])[:, None]
    labels = kd_labels(y, 3)  # 1st split at the median (inside the core): [0, 0.56] and
    # [0.57, 100]; that cell (50 rows × 100² span) is split again, the core half is not
    assert np.bincount(labels).tolist() == [50, 25, 25]


def test_kd_of_equal_rows_is_one_cell_and_deterministic():
    assert np.all(kd_labels(np.ones((50, 3)), 10) == 0)
    y = np.random.default_rng(3).normal(size=(400, 2))
    np.testing.assert_array_equal(kd_labels(y, 37), kd_labels(y.copy(), 37))


def test_a_shared_covariance_merges_as_the_stack():
    """Equal weights and one covariance (the GMF's draws after resampling) give what the
    general merge gives on the stacked covariances, to round-off."""
    rng = np.random.default_rng(5)
    x = rng.normal(size=(600, 3)) * [1.0, 5.0, 0.2]
    P = np.diag([0.1, 0.3, 0.02])
    shared = reduce_mixture(np.zeros(600), x, P, 40)
    stacked = reduce_mixture(np.zeros(600), x, np.broadcast_to(P, (600, 3, 3)).copy(), 40)
    for a, b in zip(shared, stacked, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-12)
