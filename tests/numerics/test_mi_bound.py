"""The MI bound of eq. 8 (gmfloc.numerics.mi_bound): h² Ĉ, the test, replace / project."""

from __future__ import annotations

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gmfloc.numerics import mi_bound as mb
from support import random_spd


def test_scaled_sample_covariance_is_eq8_and_guards_collapse():
    rng = np.random.default_rng(5)
    x = rng.standard_normal((1000, 2)) * [2.0, 0.5]
    h = 1000 ** -0.2
    np.testing.assert_allclose(mb.scaled_sample_covariance(x, h), h**2 * np.cov(x.T), rtol=1e-9)
    collapsed = np.ones((10, 2))  # all means equal: Ĉ = 0
    P = mb.scaled_sample_covariance(collapsed, h)
    assert np.linalg.eigvalsh(P).min() > 0


# --- MI bound: property tests ------------------------------------------------------------

def spd_stacks(n):
    """Hypothesis strategy: (N, n, n) SPD matrices with a wide range of scales."""
    return st.integers(1, 12).flatmap(
        lambda N: arrays(np.float64, (N, n, n), elements=st.floats(-3, 3))
    ).map(lambda A: A @ np.swapaxes(A, -1, -2) + 1e-2 * np.eye(n))


def spd_matrix(n):
    return arrays(np.float64, (n, n), elements=st.floats(-2, 2)).map(
        lambda A: A @ A.T + 0.05 * np.eye(n))


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 4).flatmap(lambda n: st.tuples(spd_stacks(n), spd_matrix(n))))
def test_mi_project_leaves_every_component_below_the_bound(args):
    P, Pb = args
    out, violated = mb.mi_project(P, Pb)
    scale = np.abs(Pb).max() + np.abs(P).max()
    # P_bound − P_new is PSD: the bound holds for every component
    assert np.linalg.eigvalsh(Pb - out).min() >= -1e-9 * scale
    # projection only shrinks: P − P_new is PSD too, and it stays symmetric PD
    assert np.linalg.eigvalsh(P - out).min() >= -1e-9 * scale
    np.testing.assert_array_equal(out[~violated], P[~violated])
    np.testing.assert_allclose(out, np.swapaxes(out, -1, -2))


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 4).flatmap(lambda n: st.tuples(spd_stacks(n), spd_matrix(n))))
def test_mi_replace_replaces_exactly_the_violating(args):
    P, Pb = args
    gap = np.linalg.eigvalsh(Pb - P).min(axis=-1)  # < 0 ⇔ P ≰ P_bound
    assume(np.all(np.abs(gap) > 1e-8 * (np.abs(Pb).max() + 1)))  # off the boundary
    out, violated = mb.mi_replace(P, Pb)
    np.testing.assert_array_equal(violated, gap < 0)
    np.testing.assert_array_equal(out[violated], np.broadcast_to(Pb, out[violated].shape))
    np.testing.assert_array_equal(out[~violated], P[~violated])


def test_mi_ratio_is_generalised_eigenvalue():
    Pb = np.diag([4.0, 1.0])
    P = np.array([np.diag([2.0, 0.5]), np.diag([8.0, 0.1])])
    np.testing.assert_allclose(mb.mi_ratio(P, Pb), [0.5, 2.0])


def test_mi_violated_agrees_with_mi_ratio():
    rng = np.random.default_rng(9)
    P = random_spd(rng, 400, 7, scale=0.05)
    Pb = random_spd(rng, 1, 7)[0]
    ratio = mb.mi_ratio(P, Pb)
    assert 0 < (ratio > 1).sum() < 400  # both kinds present
    np.testing.assert_array_equal(mb.mi_violated(P, Pb), ratio > 1)
