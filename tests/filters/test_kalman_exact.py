"""EKF and UKF are the exact Kalman filter on a linear-Gaussian model (to 1e-9)."""

from __future__ import annotations

import numpy as np
import pytest

import gmfloc
from gmfloc.models import LinearGaussian
from oracles import estimates_over, kalman_reference

F3 = np.array([[1.0, 0.5, 0.0], [0.0, 0.95, 0.3], [0.0, -0.2, 0.9]])
Q3 = np.array([[0.02, 0.0, 0.0], [0.0, 0.1, 0.01], [0.0, 0.01, 0.05]])
H3 = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]])
R3 = np.array([[0.4, 0.1], [0.1, 0.3]])


@pytest.mark.parametrize("name", ["ekf", "ukf"])
def test_gaussian_filters_reproduce_kalman(name):
    model = LinearGaussian(F3, Q3, H3, R3)
    _, z = model.simulate(np.random.default_rng(7), [0.5, -0.3, 1.0], 60)
    # every fifth step has no measurement: predict only
    zs = [None] + [None if k % 5 == 0 else z[k] for k in range(1, 61)]
    mu0, P0 = np.zeros(3), np.diag([4.0, 2.0, 1.0])
    ref_means, ref_covs = kalman_reference(F3, Q3, H3, R3, mu0, P0, zs, 60)
    est = estimates_over(gmfloc.make_filter(name, model), zs, 60, mu0, P0)
    for (m, c), rm, rc in zip(est, ref_means, ref_covs, strict=True):
        np.testing.assert_allclose(m, rm, rtol=0, atol=1e-9)
        np.testing.assert_allclose(c, rc, rtol=0, atol=1e-9)


def test_ukf_with_small_alpha_still_matches_kalman(linear2d):
    model, zs, means, covs = linear2d
    est = estimates_over(gmfloc.make_filter("ukf", model, alpha=0.1, beta=2.0, kappa=1.0), zs, 50)
    np.testing.assert_allclose(est[-1][0], means[-1], atol=1e-9)
    np.testing.assert_allclose(est[-1][1], covs[-1], atol=1e-9)
