"""Resampling schemes: unbiasedness and offspring-count bounds; log-weight normalisation."""

from __future__ import annotations

import numpy as np
import pytest

from gmfloc.errors import GmflocError
from gmfloc.numerics import resampling as rs

W = np.array([0.31, 0.02, 0.17, 0.0, 0.25, 0.05, 0.2])
N = W.size


def offspring(scheme, rng, M=N, W=W):
    return np.bincount(rs.SCHEMES[scheme](W, M, rng), minlength=W.size)


@pytest.mark.parametrize("scheme", sorted(rs.SCHEMES))
def test_schemes_are_unbiased(scheme):
    rng = np.random.default_rng(0)
    T = 20000
    counts = np.array([offspring(scheme, rng) for _ in range(T)])
    mean, sd = counts.mean(0), counts.std(0) + 1e-12
    # expected offspring = N·w within 5 Monte Carlo standard errors
    assert np.all(np.abs(mean - N * W) <= 5 * sd / np.sqrt(T) + 1e-12), (mean, N * W)
    assert counts[:, 3].max() == 0  # zero weight → never drawn


def test_systematic_counts_between_floor_and_ceil():
    rng = np.random.default_rng(1)
    for _ in range(2000):
        c = offspring("systematic", rng)
        assert np.all(c >= np.floor(N * W)) and np.all(c <= np.ceil(N * W))


def test_residual_keeps_at_least_floor():
    rng = np.random.default_rng(2)
    for _ in range(2000):
        assert np.all(offspring("residual", rng) >= np.floor(N * W))


def test_stratified_counts_within_one_of_floor_and_ceil():
    rng = np.random.default_rng(3)
    for _ in range(2000):
        c = offspring("stratified", rng)
        assert np.all(c >= np.floor(N * W) - 1) and np.all(c <= np.ceil(N * W) + 1)


def test_multinomial_spreads_more_than_systematic():
    rng = np.random.default_rng(4)
    var = {s: np.array([offspring(s, rng) for _ in range(3000)]).var(0).sum()
           for s in ("multinomial", "systematic")}
    assert var["multinomial"] > 3 * var["systematic"]


def test_all_schemes_return_sorted_valid_indices():
    rng = np.random.default_rng(5)
    for s in rs.SCHEMES:
        a = rs.resample(s, np.log(W + 1e-300), rng, M=50)
        assert a.shape == (50,) and np.all(np.diff(a) >= 0) and a.min() >= 0 and a.max() < N


def test_normalize_log_weights_survives_underflow():
    log_w = np.array([-1e6, -1e6 - 1.0, -1e6 - 2.0])
    out = rs.normalize_log_weights(log_w)
    assert np.isclose(np.exp(out).sum(), 1.0) and np.all(np.isfinite(out))
    assert rs.ess(log_w) == pytest.approx(1.0 / np.sum(np.exp(out) ** 2))


def test_normalize_rejects_all_minus_inf_and_nan():
    with pytest.raises(GmflocError, match="-inf"):
        rs.normalize_log_weights(np.full(3, -np.inf))
    with pytest.raises(GmflocError, match="NaN"):
        rs.normalize_log_weights(np.array([0.0, np.nan]))


def test_unknown_scheme_is_named():
    with pytest.raises(ValueError, match="scheme"):
        rs.resample("bogus", np.zeros(3), np.random.default_rng(0))
