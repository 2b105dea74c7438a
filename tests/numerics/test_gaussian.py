"""Numerics of gmfloc.numerics.gaussian: densities, Cholesky, SPD repair, moments, MI bound."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.stats import multivariate_normal

from gmfloc.errors import NotPositiveDefiniteError
from gmfloc.numerics import gaussian as g
from support import random_spd


def test_log_gaussian_matches_scipy():
    rng = np.random.default_rng(0)
    S = random_spd(rng, 5, 3)
    r = rng.standard_normal((5, 3))
    got = g.log_gaussian(r, S)
    want = [multivariate_normal(np.zeros(3), S[i]).logpdf(r[i]) for i in range(5)]
    np.testing.assert_allclose(got, want, rtol=1e-12)
    shared = g.log_gaussian(r, S[0])
    np.testing.assert_allclose(shared, multivariate_normal(np.zeros(3), S[0]).logpdf(r))


def test_log_gaussian_never_underflows():
    ll = g.log_gaussian(np.array([[1e8]]), np.array([[1e-4]]))
    assert np.isfinite(ll).all() and ll[0] < -1e19


def test_mixture_log_pdf_matches_direct_sum():
    rng = np.random.default_rng(1)
    means, covs = rng.standard_normal((3, 2)), random_spd(rng, 3, 2)
    log_w = np.log([0.2, 0.5, 0.3])
    x = rng.standard_normal((4, 2))
    want = np.log(sum(np.exp(log_w[c]) * multivariate_normal(means[c], covs[c]).pdf(x)
                      for c in range(3)))
    np.testing.assert_allclose(g.mixture_log_pdf(x, log_w, means, covs), want, rtol=1e-10)


def test_cholesky_jitter_only_touches_bad_matrices():
    rng = np.random.default_rng(2)
    P = random_spd(rng, 4, 3)
    v = np.array([1.0, 2.0, 3.0])
    P[2] = np.outer(v, v)  # rank one: PSD, not PD
    L = g.cholesky(P)
    np.testing.assert_allclose(L[0] @ L[0].T, P[0], rtol=1e-12)
    np.testing.assert_allclose(L[2] @ L[2].T, P[2], rtol=1e-8, atol=1e-8)
    assert np.all(np.isfinite(L))


def test_cholesky_rejects_indefinite_and_nan():
    with pytest.raises(NotPositiveDefiniteError):
        g.cholesky(np.diag([1.0, -1.0]))
    with pytest.raises(NotPositiveDefiniteError):
        g.cholesky(np.array([[np.nan, 0.0], [0.0, 1.0]]))


def test_make_spd_repairs_indefinite_and_keeps_good():
    rng = np.random.default_rng(3)
    P = random_spd(rng, 3, 2)
    bad = np.array([[1.0, 2.0], [2.0, 1.0]])  # eigenvalues 3, −1
    P[1] = bad
    out = g.make_spd(P)
    np.testing.assert_array_equal(out[0], g.symmetrize(P[0]))
    assert np.linalg.eigvalsh(out[1]).min() > 0
    np.linalg.cholesky(out)


def test_weighted_mean_cov_is_unbiased_sample_cov_for_uniform_weights():
    rng = np.random.default_rng(4)
    x = rng.standard_normal((50, 3))
    mean, cov = g.weighted_mean_cov(x)
    np.testing.assert_allclose(mean, x.mean(0))
    np.testing.assert_allclose(cov, np.cov(x.T, ddof=1))
    w = rng.random(50)
    w /= w.sum()
    mean_w, cov_w = g.weighted_mean_cov(x, w)
    np.testing.assert_allclose(mean_w, np.average(x, axis=0, weights=w))
    np.testing.assert_allclose(cov_w, np.cov(x.T, aweights=w, ddof=1))


def test_mixture_moments_law_of_total_covariance():
    means = np.array([[0.0, 0.0], [2.0, 0.0]])
    covs = np.array([np.eye(2), 3 * np.eye(2)])
    mean, cov = g.mixture_moments(np.log([0.5, 0.5]), means, covs)
    np.testing.assert_allclose(mean, [1.0, 0.0])
    np.testing.assert_allclose(cov, np.diag([2.0 + 1.0, 2.0]))


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 7).flatmap(
    lambda n: arrays(np.float64, (5, n, n), elements=st.floats(-3, 3))))
def test_cholesky_pivots_decide_definiteness_like_eigenvalues(A):
    S = 0.5 * (A + np.swapaxes(A, -1, -2))
    lam_min = np.linalg.eigvalsh(S)[:, 0]
    scale = np.abs(S).max() + 1e-300
    assume(np.all(np.abs(lam_min) > 1e-6 * scale))  # away from the boundary
    np.testing.assert_array_equal(g.cholesky_pivots(S) > 0, lam_min > 0)


@pytest.mark.parametrize("n", [2, 7])
def test_indexed_draws_are_the_gathered_draws(n):
    """sample_gaussian(..., index=i) uses L[i_k] for draw k: the same numbers as gathering."""
    rng = np.random.default_rng(n)
    A = rng.normal(size=(30, n, n))
    L = np.linalg.cholesky(A @ np.swapaxes(A, 1, 2) + np.eye(n))
    means = rng.normal(size=(90, n))
    idx = rng.integers(0, 30, 90)
    a = g.sample_gaussian(np.random.default_rng(4), means, L, index=idx)
    b = g.sample_gaussian(np.random.default_rng(4), means, L[idx])
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.sampled_from([1, 2, 3]),
       scale=st.floats(1e-6, 1e6), zero=st.booleans())
def test_psd_part_root_factors_the_psd_part(seed, n, scale, zero):
    """``R Rᵀ`` is the eigen-clipped PSD part of each symmetric ``D`` (closed form for
    n = 2, ``eigh`` otherwise), for indefinite, semi-definite and diagonal matrices."""
    rng = np.random.default_rng(seed)
    D = scale * rng.normal(size=(40, n, n))
    D = D + np.swapaxes(D, 1, 2)
    if zero:
        D[:5] = 0.0
        D[5:10] *= np.eye(n)  # diagonal
    R = g.psd_part_root(D)
    lam, V = np.linalg.eigh(D)
    ref = (V * np.maximum(lam, 0.0)[:, None, :]) @ np.swapaxes(V, 1, 2)
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), ref, atol=1e-12 * scale * (1 + n))


@pytest.mark.parametrize("shape", ["identity", "shared", "stacked"])
def test_propagate_cov_without_q_is_the_zero_q_update(shape):
    """``Q = None`` (the GMF's physical MI-bound order: ``F P Fᵀ`` alone) gives exactly the
    values of a zero ``Q`` on every path: ``F = I`` shared, a shared ``F``, stacked Jacobians
    (the compiled kernel when numba is there)."""
    rng = np.random.default_rng(11)
    N, n, q = 40, 3, 2
    P = random_spd(rng, N, n)
    F = {"identity": np.eye(n), "shared": np.eye(n) + 0.3 * rng.normal(size=(n, n)),
         "stacked": np.eye(n) + 0.3 * rng.normal(size=(N, n, n))}[shape]
    G = rng.normal(size=(N, n, q)) if shape == "stacked" else rng.normal(size=(n, q))
    got = g.propagate_cov(F, P, G, None)
    np.testing.assert_array_equal(got, g.propagate_cov(F, P, G, np.zeros((q, q))))
    np.testing.assert_allclose(got, F @ P @ np.swapaxes(F, -1, -2), rtol=1e-12, atol=1e-12)


# --- the eigenvalue floor in closed form (2×2) -------------------------------------------
@settings(max_examples=300, deadline=None)
@given(arrays(np.float64, (2, 2), elements=st.floats(-1e3, 1e3)),
       st.integers(-6, 6), st.sampled_from(["spd", "rank1", "symmetric"]),
       st.sampled_from([(1e-10, 1e-12), (1e-12, 1e-300), (0.0, 1e-3)]))
def test_the_2x2_floor_equals_the_eigendecomposition(A, scale, kind, floors):
    """One matrix (Python floats) and a stack (NumPy) agree with eigh's V max(Λ, f) Vᵀ to
    round-off, whether the floor binds (singular, indefinite) or not (then the symmetrised
    matrix is returned unchanged)."""
    A = A * 10.0**scale
    P = {"spd": A @ A.T + 10.0**scale * np.eye(2), "rank1": np.outer(A[0], A[0]),
         "symmetric": A + A.T}[kind]
    ref = g._floor_by_eigh(P, *floors)
    tol = 1e-12 * max(float(np.abs(ref).max()), float(np.abs(P).max()), 1e-300)
    one = g.floor_eigenvalues(P, *floors)
    stack = g.floor_eigenvalues(np.stack([P, 2.0 * P, np.eye(2)]), *floors)
    assert np.abs(one - ref).max() <= tol
    assert np.abs(stack[0] - ref).max() <= tol
    assert np.abs(stack[1] - g._floor_by_eigh(2.0 * P, *floors)).max() <= 2 * tol
    assert np.array_equal(stack[2], np.eye(2))
    lam = np.linalg.eigvalsh(one)
    assert lam[0] >= (1 - 1e-9) * max(floors[1], floors[0] * abs(lam[-1])) - tol


def test_the_2x2_floor_keeps_a_well_conditioned_matrix_exactly():
    P = np.array([[2.0, 0.3], [0.3000000000000001, 1.0]])
    assert np.array_equal(g.floor_eigenvalues(P), g.symmetrize(P))
    assert np.array_equal(g.floor_eigenvalues(P[None])[0], g.symmetrize(P))
    assert np.array_equal(g.floor_eigenvalues(np.zeros((2, 2)), 1e-10, 1e-12), 1e-12 * np.eye(2))
    # non-finite input takes the LAPACK path, as before (NaN stays NaN: callers check)
    assert np.isnan(g.floor_eigenvalues(np.array([[np.nan, 0.0], [0.0, 1.0]]))).any()
