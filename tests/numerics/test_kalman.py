"""The batched Kalman kernels beyond the exact-filter tests: the outlier-gated update."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gmfloc.numerics.gaussian import mixture_moments
from gmfloc.numerics.kalman import ekf_update, outlier_gated
from support import random_spd


def _batch(rng, N=5, n=3):
    x = rng.normal(size=(N, n))
    P = random_spd(rng, N, n)
    H = rng.normal(size=(N, 1, n))
    nu = rng.normal(scale=3.0, size=(N, 1))
    R = np.array([[2.0]])
    x1, P1, S = ekf_update(x, P, nu, H, R)
    log_clean = -0.5 * (nu[:, 0] ** 2 / S[:, 0, 0] + np.log(2 * np.pi * S[:, 0, 0]))
    return x, P, x1, P1, log_clean


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), eps=st.floats(1e-4, 0.5), u=st.floats(1e-4, 1.0))
def test_gated_update_is_the_moments_of_the_two_part_posterior(seed, eps, u):
    """Each component's result is the mean and covariance of ``(1 − ρ) N(x_post, P_post)
    + ρ N(x, P)``, ``ρ = ε U / ((1 − ε) p + ε U)``, and the returned density is that
    mixture's predictive ``(1 − ε) p + ε U``."""
    x, P, x1, P1, log_clean = _batch(np.random.default_rng(seed))
    terms = (math.log1p(-eps), math.log(eps * u))
    xg, Pg, log_mixed = outlier_gated(x, P, x1, P1, log_clean, terms)
    p = np.exp(log_clean)
    np.testing.assert_allclose(np.exp(log_mixed), (1 - eps) * p + eps * u, rtol=1e-10)
    rho = eps * u / ((1 - eps) * p + eps * u)
    for i in range(x.shape[0]):
        lw = np.log([1 - rho[i], rho[i]]) if 0 < rho[i] < 1 else None
        if lw is None:
            continue
        m, C = mixture_moments(lw, np.stack([x1[i], x[i]]), np.stack([P1[i], P[i]]))
        np.testing.assert_allclose(xg[i], m, atol=1e-10)
        np.testing.assert_allclose(Pg[i], C, atol=1e-10)
        assert np.all(np.linalg.eigvalsh(Pg[i]) > 0)


def test_a_clean_reading_is_the_plain_update_and_a_hopeless_one_no_update():
    x, P, x1, P1, log_clean = _batch(np.random.default_rng(3))
    xg, Pg, _ = outlier_gated(x, P, x1, P1, log_clean, (0.0, -1e6))  # ε U → 0
    assert xg is x1 and Pg is P1
    xg, Pg, _ = outlier_gated(x, P, x1, P1, log_clean - 1e4, (math.log(0.5), 0.0))  # p → 0
    np.testing.assert_allclose(xg, x, atol=1e-9)
    np.testing.assert_allclose(Pg, P, atol=1e-9)
