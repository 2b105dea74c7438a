"""Sampling filters (N = 5000) against the exact Kalman posterior on a 2-D linear model.

Acceptance: after 50 steps the posterior mean is within 3 standard errors
``sqrt(diag(P_KF) / N)`` of the Kalman mean and the covariance within 15 %
(relative Frobenius norm), with a fixed seed.
"""

from __future__ import annotations

import numpy as np
import pytest

import gmfloc
from oracles import F2, H2, MU0, P0, Q2, R2, estimates_over, kalman_reference

N = 5000
# eps is in state units: the prior cloud has σ ≈ 1.4, so 0.5 gives DBSCAN a real job
PGM = {"eps": 0.5, "min_pts": 8}
CASES = {
    "gmf": {},
    "pf": {},
    "pgm-ds": {**PGM, "innovation": "consistent"},
    "pgm-du": PGM,
}


def assert_close_to_kalman(mean, cov, kf_mean, kf_cov, n):
    se = np.sqrt(np.diag(kf_cov) / n)
    z = np.abs(mean - kf_mean) / se
    assert np.all(z < 3.0), f"mean off by {z} standard errors"
    rel = np.linalg.norm(cov - kf_cov) / np.linalg.norm(kf_cov)
    assert rel < 0.15, f"covariance off by {rel:.1%}"


@pytest.mark.parametrize("name", list(CASES))
def test_sampling_filters_match_kalman(name, linear2d):
    model, zs, means, covs = linear2d
    filt = gmfloc.make_filter(name, model, n_particles=N, rng=np.random.default_rng(1),
                              **CASES[name])
    est = estimates_over(filt, zs, 50)
    assert_close_to_kalman(*est[-1], means[-1], covs[-1], N)


def test_pgm_ds_reference_form_counts_R_twice(linear2d):
    """The reference PGM-DS (noisy ζ and P_zz += R) is the Kalman filter with 2R.

    It is therefore *not* the Bayes filter (shown against the true posterior),
    which is why ``innovation="consistent"`` is the default.
    """
    model, zs, _means, covs = linear2d
    filt = gmfloc.make_filter("pgm-ds", model, n_particles=N, rng=np.random.default_rng(1),
                              innovation="reference", **PGM)
    mean, cov = estimates_over(filt, zs, 50)[-1]
    m2, c2 = kalman_reference(F2, Q2, H2, 2 * R2, MU0, P0, zs, 50)
    assert_close_to_kalman(mean, cov, m2[-1], c2[-1], N)
    rel_true = np.linalg.norm(cov - covs[-1]) / np.linalg.norm(covs[-1])
    assert rel_true > 0.15


def test_gmf_is_consistent_over_time(linear2d):
    """Every step, not only the last: mean within 0.2 posterior σ, covariance within 25 %."""
    model, zs, means, covs = linear2d
    est = estimates_over(gmfloc.make_filter("gmf", model, n_particles=2000, rng=3), zs, 50)
    for (m, c), km, kc in zip(est, means, covs, strict=True):
        assert np.all(np.abs(m - km) < 0.2 * np.sqrt(np.diag(kc)))
        assert np.linalg.norm(c - kc) / np.linalg.norm(kc) < 0.25
