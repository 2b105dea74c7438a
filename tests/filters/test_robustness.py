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


# --- bad input through the API: a clear GmflocError, never NaN or a deep traceback -------
def test_an_unhashable_filter_name_is_a_clear_error():
    from gmfloc.errors import OptionError

    for name in (["gmf"], {"gmf": 1}, None, 3):
        with pytest.raises(OptionError, match="unknown filter"):
            gmfloc.make_filter(name, MODEL, n_particles=10, rng=0)


def test_a_huge_bandwidth_is_refused():
    from gmfloc.errors import OptionError

    for bw in (1e200, 11.0, float("inf")):
        with pytest.raises(OptionError, match=r"gmf\.bandwidth"):
            gmfloc.make_filter("gmf", MODEL, n_particles=10, rng=0, bandwidth=bw)
    gmfloc.make_filter("gmf", MODEL, n_particles=10, rng=0, bandwidth=10.0)  # the bound


@pytest.mark.parametrize("name", ALL)
@pytest.mark.parametrize(("mean", "cov"), [
    ([1e300, 0.0], np.eye(2)),
    ([0.0, 0.0], 1e200 * np.eye(2)),
    ([0.0, 0.0], [[1.0, 2.0], [2.0, 1.0]]),
    ([0.0, 0.0], np.zeros((2, 2))),
    ([0.0, 0.0], [[1.0, 0.5], [0.0, 1.0]]),
])
def test_absurd_priors_are_refused_at_initialisation(name, mean, cov):
    from gmfloc.errors import GmflocError

    filt = gmfloc.make_filter(name, MODEL, n_particles=20, rng=0)
    with pytest.raises(GmflocError):
        filt.initialize(mean, cov)


class _NaNMeasurement(LinearGaussian):
    """A model whose measurement function returns NaN."""

    def h(self, x, k, context=None):
        return np.full((x.shape[0], 1), np.nan)

    def log_likelihood(self, z, x, k, context=None):
        return np.full(x.shape[0], np.nan)


@pytest.mark.parametrize("name", ALL)
def test_a_model_returning_nan_raises_rather_than_estimating_nan(name):
    from gmfloc.errors import GmflocError

    filt = gmfloc.make_filter(name, _NaNMeasurement(F2, Q2, H2, R2), n_particles=50, rng=0)
    filt.initialize(np.zeros(2), np.eye(2))
    filt.predict(1)
    with pytest.raises(GmflocError):
        filt.update(1, np.array([1.0]))
        filt.estimate()


@pytest.mark.parametrize("name", ["ekf", "ukf"])
def test_kalman_filters_keep_their_state_when_an_update_gives_nan(name):
    from gmfloc.errors import GmflocError

    filt = gmfloc.make_filter(name, _NaNMeasurement(F2, Q2, H2, R2))
    filt.initialize(np.zeros(2), np.eye(2))
    filt.predict(1)
    before = filt.estimate()
    with pytest.raises(GmflocError, match="not finite"):
        filt.update(1, np.array([1.0]))
    after = filt.estimate()
    np.testing.assert_array_equal(before[0], after[0])
    np.testing.assert_array_equal(before[1], after[1])


@pytest.mark.parametrize("seed", range(5))
def test_pf_covariance_stays_spd_after_readings_of_plus_minus_1e7(seed):
    from gmfloc.models.radio import RadioSNR

    for model, context in ((MODEL, None), (RadioSNR(), np.array([5.0, 0.0]))):
        filt = gmfloc.make_filter("pf", model, n_particles=500, rng=seed)
        filt.initialize(np.zeros(2), 900.0 * np.eye(2))
        for k in range(1, 21):
            filt.step(k, np.array([1e7 * (-1) ** k]), context)
            _, cov = filt.estimate()
            np.linalg.cholesky(cov)  # SPD
            assert np.linalg.eigvalsh(cov)[0] > 0
