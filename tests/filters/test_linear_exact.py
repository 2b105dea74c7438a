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


def test_gmf_preset_keeps_the_kalman_covariance_only_with_the_excess_spread(linear2d):
    """The radio preset's GMF (``resample="ess"``, ``mean_noise=False``, ``weight_cov="S"``)
    rarely resamples, so its means contract and the MI bound ``h² Ĉ`` shrinks every
    component with them: 0.71 / 0.42 of the Kalman variances, the mean 15 standard
    errors off. ``mi_excess="spread"`` moves what the bound takes into the means and the
    filter matches the Kalman posterior (measured: variances within 2.4 %, the mean within
    1.3 standard errors)."""
    model, zs, means, covs = linear2d
    preset = {"resample": "ess", "mean_noise": False, "weight_cov": "S"}
    out = {}
    for excess in ("drop", "spread"):
        filt = gmfloc.make_filter("gmf", model, n_particles=3000,
                                  rng=np.random.default_rng(1), mi_excess=excess, **preset)
        out[excess] = estimates_over(filt, zs, 50)[-1]
    assert_close_to_kalman(*out["spread"], means[-1], covs[-1], 3000)
    ratio = np.diag(out["drop"][1]) / np.diag(covs[-1])
    assert ratio.max() < 0.8
