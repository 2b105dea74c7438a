"""Property tests: every filter stays finite, SPD and normalised under hostile input.

Random SPD priors, random gappy measurement sequences, repeated identical
measurements and measurements far outside the model (hypothesis).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import gmfloc
from gmfloc.models import LinearGaussian
from oracles import F2, H2, Q2, R2

ALL = ["ekf", "gmf", "pf", "pgm-ds", "pgm-du", "ukf"]
MODEL = LinearGaussian(F2, Q2, H2, R2)


def spd2(draw):
    a = np.array(draw(st.lists(st.floats(-3, 3), min_size=4, max_size=4))).reshape(2, 2)
    scale = draw(st.sampled_from([1e-6, 1e-4, 1.0, 1e3, 1e6]))
    return scale * (a @ a.T + 0.05 * np.eye(2))


@st.composite
def scenario(draw):
    mean = np.array(draw(st.lists(st.floats(-1e5, 1e5), min_size=2, max_size=2)))
    cov = spd2(draw)
    kinds = draw(st.lists(st.sampled_from(["none", "normal", "repeat", "far"]),
                          min_size=1, max_size=12))
    return mean, cov, kinds


@pytest.mark.parametrize("name", ALL)
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sc=scenario(), seed=st.integers(0, 2**16))
def test_filters_stay_finite_spd_and_normalised(name, sc, seed):
    mean, cov, kinds = sc
    opts = {"eps": 0.5} if name.startswith("pgm") else {}
    filt = gmfloc.make_filter(name, MODEL, n_particles=200, rng=seed, **opts)
    filt.initialize(mean, cov)
    rng = np.random.default_rng(seed)
    last = np.array([0.0])
    for k, kind in enumerate(kinds, start=1):
        filt.predict(k)
        if kind == "normal":
            last = np.array([rng.normal(mean[0], 3.0)])
            filt.update(k, last)
        elif kind == "repeat":
            filt.update(k, last)
        elif kind == "far":
            filt.update(k, np.array([rng.choice([-1e7, 1e7])]))
        else:
            filt.update(k, None)
        m, c = filt.estimate()
        assert np.all(np.isfinite(m)) and np.all(np.isfinite(c))
        np.testing.assert_allclose(c, c.T, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(c).max()))
        assert np.linalg.eigvalsh(c).min() >= -1e-9 * max(1.0, np.abs(c).max())
        b = filt.belief
        assert np.all(np.isfinite(b.log_w)) and np.isclose(b.weights.sum(), 1.0)
        if b.covs is not None:
            assert np.all(np.isfinite(b.covs))
