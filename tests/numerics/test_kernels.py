"""The compiled kernels (gmfloc[fast], numba) agree with their NumPy references."""

from __future__ import annotations

import numpy as np
import pytest

from gmfloc.numerics import kernels
from gmfloc.numerics.gaussian import (
    _cholesky_pivots_numpy,
    _cluster_moments_numpy,
    congruence,
    make_spd,
)
from gmfloc.numerics.kalman import _ekf_update_scalar_numpy
from support import random_spd

pytestmark = pytest.mark.skipif(not kernels.ENABLED, reason="numba not installed")


@pytest.mark.parametrize("n,m", [(2, 2), (7, 7), (7, 5), (3, 1)])
def test_congruence_stack_matches_matmul(n, m):
    rng = np.random.default_rng(n * 10 + m)
    A = rng.normal(size=(50, m, n))
    P = random_spd(rng, 50, n)
    ref = A @ P @ np.swapaxes(A, 1, 2)
    out = kernels.congruence_stack(A, P)
    assert np.allclose(out, ref, rtol=1e-12, atol=1e-12)
    assert np.array_equal(out, np.swapaxes(out, 1, 2))  # exactly symmetric
    assert np.allclose(congruence(A, P[0]), A @ P[0] @ np.swapaxes(A, 1, 2))  # shared P


@pytest.mark.parametrize("n", [1, 2, 5, 7])
def test_cholesky_pivots_match_the_numpy_reference(n):
    rng = np.random.default_rng(n)
    P = random_spd(rng, 200, n)
    D = P - rng.uniform(0, 2, size=(200, 1, 1)) * np.eye(n)  # some definite, some not
    D[0, 0, 0] = np.nan
    D[1, 0, 0] = -1.0
    ref = _cholesky_pivots_numpy(D)
    out = kernels.cholesky_pivots(D)
    assert np.array_equal(out > 0, ref > 0)  # the same verdict for every matrix
    ok = ref > 1e-9
    assert np.allclose(out[ok], ref[ok], rtol=1e-9)
    assert out[0] == -1.0 and out[1] == -1.0


def test_ekf_update_scalar_matches_the_numpy_reference():
    rng = np.random.default_rng(3)
    N, n = 300, 7
    x = rng.normal(size=(N, n))
    P = make_spd(random_spd(rng, N, n, 0.3))
    H = rng.normal(size=(N, 1, n))
    nu = rng.normal(size=(N, 1))
    R = np.array([[0.05]])
    for a, b in zip(kernels.ekf_update_scalar(x, P, nu, H, R),
                    _ekf_update_scalar_numpy(x, P, nu, H, R), strict=True):
        assert np.allclose(a, b, rtol=1e-10, atol=1e-12)


def test_propagate_cov_matches_the_numpy_formula():
    from gmfloc.numerics.gaussian import propagate_cov

    rng = np.random.default_rng(5)
    N, n, q = 100, 7, 5
    F = np.eye(n) + rng.normal(size=(N, n, n)) * (rng.random((N, n, n)) < 0.2)  # sparse
    G = rng.normal(size=(N, n, q)) * (rng.random((N, n, q)) < 0.3)
    P = random_spd(rng, N, n)
    Q = np.diag([0.05, 0.0, 0.006, 0.006, 0.0])
    ref = F @ P @ np.swapaxes(F, 1, 2) + G @ Q @ np.swapaxes(G, 1, 2)
    out = kernels.propagate_cov(F, P, G, Q)
    assert np.allclose(out, ref, rtol=1e-12, atol=1e-12)
    assert np.allclose(propagate_cov(F, P, G, Q), ref, rtol=1e-12, atol=1e-12)
    assert np.array_equal(out, np.swapaxes(out, 1, 2))


@pytest.mark.parametrize("n", [1, 2, 3, 7])
def test_mi_replace_shared_matches_the_numpy_reference(n):
    rng = np.random.default_rng(10 + n)
    P = 0.3 * random_spd(rng, 400, n)
    B = rng.normal(size=(n, n))
    Pb = B @ B.T + np.eye(n)
    P[0, 0, 0] = np.nan
    out, bad = kernels.mi_replace_shared(P, Pb)
    with np.errstate(invalid="ignore"):
        ref_bad = _cholesky_pivots_numpy(Pb - P) <= 0.0
    assert np.array_equal(bad, ref_bad) and bad[0]
    ref = P.copy()
    ref[ref_bad] = Pb
    assert np.array_equal(out, ref)
    if n == 2:  # the closed-form NumPy path gives the same verdict
        from gmfloc.numerics.mi_bound import _mi_violated_2x2

        assert np.array_equal(_mi_violated_2x2(P, Pb), ref_bad)


@pytest.mark.parametrize("n", [2, 7])
def test_innovation_scalar_and_unrolled_ekf_match_the_numpy_reference(n):
    rng = np.random.default_rng(20 + n)
    N = 300
    x = rng.normal(size=(N, n))
    P = make_spd(random_spd(rng, N, n, 0.3))
    H = rng.normal(size=(N, 1, n))
    nu = rng.normal(size=(N, 1))
    R = np.array([[0.05]])
    h = H[:, 0, :]
    ref_S = np.einsum("ni,nij,nj->n", h, P, h) + R[0, 0]
    assert np.allclose(kernels.innovation_scalar(P, H, R)[:, 0, 0], ref_S, rtol=1e-12)
    for a, b in zip(kernels.ekf_update_scalar(x, P, nu, H, R),
                    _ekf_update_scalar_numpy(x, P, nu, H, R), strict=True):
        assert np.allclose(a, b, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("n", [3, 5, 7])
def test_cholesky_stack_matches_lapack_and_flags_the_bad(n):
    rng = np.random.default_rng(20 + n)
    P = random_spd(rng, 100, n)
    P[:, 0, 1] += 1e-9  # slightly asymmetric: the factor is that of (P + Pᵀ)/2
    L, ok = kernels.cholesky_stack(P)
    ref = np.linalg.cholesky(0.5 * (P + np.swapaxes(P, 1, 2)))
    assert ok.all() and np.allclose(L, ref, rtol=1e-11, atol=1e-13)
    bad = P.copy()
    bad[0, 0, 0] = np.nan
    bad[1] = -np.eye(n)
    bad[2, n - 1, 0] = bad[2, 0, n - 1] = np.inf
    bad[3, 1, 1] = np.inf
    _, ok = kernels.cholesky_stack(bad)
    assert not ok[:4].any() and ok[4:].all()


def test_gmf_cholesky_and_indexed_draws_equal_the_numpy_path():
    from gmfloc.errors import NotPositiveDefiniteError
    from gmfloc.numerics.gaussian import cholesky, sample_gaussian

    rng = np.random.default_rng(8)
    P = random_spd(rng, 60, 7)
    L = cholesky(P)  # the kernel path
    assert np.allclose(L @ np.swapaxes(L, 1, 2), P, rtol=1e-10)
    near = P.copy()
    near[5] = np.outer(np.ones(7), np.ones(7))  # singular: the jitter path still works
    Lj = cholesky(near)
    assert np.all(np.isfinite(Lj)) and np.allclose(Lj[0], L[0])
    with pytest.raises(NotPositiveDefiniteError):
        cholesky(np.where(np.eye(7, dtype=bool), np.nan, P))
    means = rng.normal(size=(200, 7))
    idx = rng.integers(0, 60, 200)
    a = sample_gaussian(np.random.default_rng(1), means, L, index=idx)
    b = sample_gaussian(np.random.default_rng(1), means, np.take(L, idx, axis=0))
    assert np.allclose(a, b, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("d,C", [(1, 1), (3, 4), (4, 60)])
def test_cluster_moments_match_the_numpy_reference(d, C):
    rng = np.random.default_rng(d + C)
    y = rng.normal(size=(500, d)) * [10.0 ** a for a in range(d)] + 1e3
    labels = rng.integers(-1, C, 500)
    labels[labels == C - 1] = -1 if C > 2 else labels[labels == C - 1]  # an empty cluster
    labels[0] = 0
    got = kernels.cluster_moments(y, labels, C)
    ref = _cluster_moments_numpy(y, labels, C)
    for a, b in zip(got, ref, strict=True):
        assert a.shape == b.shape
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)
    counts, means, covs = got
    for c in range(C):  # and against the textbook formula, cluster by cluster
        rows = y[labels == c]
        assert counts[c] == rows.shape[0]
        if rows.shape[0] >= 2:
            np.testing.assert_allclose(means[c], rows.mean(axis=0), rtol=1e-12)
            np.testing.assert_allclose(covs[c], np.cov(rows.T).reshape(d, d), rtol=1e-9,
                                       atol=1e-9)
    assert np.array_equal(covs, np.swapaxes(covs, 1, 2))


@pytest.mark.parametrize("N,d,K", [(3000, 2, 50), (3000, 3, 200), (700, 7, 64), (11, 2, 20),
                                   (100, 1, 7)])
def test_kd_labels_match_the_numpy_reference(N, d, K):
    """The compiled k-d partition (Hoare's selection) gives the reference's cells, numbered
    alike, on continuous data (no ties at a median)."""
    from gmfloc.numerics.reduction import _kd_labels_numpy, kd_labels

    y = np.random.default_rng(N + d).normal(size=(N, d)) * np.geomspace(0.1, 10.0, d)
    got = kd_labels(y, K)
    np.testing.assert_array_equal(got, _kd_labels_numpy(y, K))
    assert got.dtype == np.int64 and got.max() + 1 == min(K, N)
