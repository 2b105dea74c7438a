"""The GMF's mixture reduction (``reduce = K``, gmfloc.filters.gmf.reduce_mixture)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import gmfloc
from gmfloc.errors import GmflocError
from gmfloc.filters.gmf import reduce_mixture
from gmfloc.models import RadioSNR
from gmfloc.numerics.gaussian import mixture_moments
from oracles import estimates_over


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 4), K=st.integers(1, 60),
       N=st.integers(2, 400), scale=st.floats(1e-3, 1e3))
def test_reduction_keeps_the_mixture_moments(seed, n, K, N, scale):
    """West's merge of each k-means group keeps the weight, mean and covariance of the
    whole mixture (to round-off), whatever the units; at most K components, each SPD."""
    rng = np.random.default_rng(seed)
    x = scale * rng.normal(size=(N, n)) * rng.uniform(0.1, 3.0, size=n)
    A = rng.normal(size=(N, n, n)) * 0.1 * scale
    P = A @ np.swapaxes(A, 1, 2) + 1e-3 * scale**2 * np.eye(n)
    log_w = rng.normal(size=N)
    lw, xc, Pc = reduce_mixture(log_w, x, P, K)
    assert xc.shape[0] == lw.shape[0] == Pc.shape[0] <= min(K, N)
    assert float(np.logaddexp.reduce(lw)) == pytest.approx(0.0, abs=1e-12)
    m0, C0 = mixture_moments(log_w, x, P)
    m1, C1 = mixture_moments(lw, xc, Pc)
    tol = 1e-9 * (np.abs(C0).max() + np.abs(m0).max() ** 2 + 1e-300)
    np.testing.assert_allclose(m1, m0, atol=np.sqrt(tol) + 1e-12 * scale)
    np.testing.assert_allclose(C1, C0, atol=tol)
    assert np.all(np.linalg.eigvalsh(Pc) > 0)


def test_reduced_gmf_matches_the_kalman_filter(linear2d):
    """On the 2-D linear-Gaussian model, the paper's GMF reduced to 200 components
    (N = 3000 draws at each resampling, after every reading) ends within 3 standard
    errors sqrt(diag P / 200) of the Kalman mean and 20 % of its covariance (measured,
    seeds 1–3: 10–14 %; 50 components: 23–47 %, the sampled mean noise of eq. 6 on so few
    components); never more than 200 components."""
    model, zs, means, covs = linear2d
    filt = gmfloc.make_filter("gmf", model, n_particles=3000, rng=np.random.default_rng(1),
                              reduce=200)
    est = estimates_over(filt, zs, 50)
    mean, cov = est[-1]
    z = np.abs(mean - means[-1]) / np.sqrt(np.diag(covs[-1]) / 200)
    assert np.all(z < 3.0), z
    assert np.linalg.norm(cov - covs[-1]) / np.linalg.norm(covs[-1]) < 0.2
    assert filt.n_components == 200


def test_reduction_is_seeded_and_validated(linear2d):
    model, zs, _means, _covs = linear2d
    runs = [estimates_over(gmfloc.make_filter("gmf", model, n_particles=500,
                                              rng=np.random.default_rng(7), reduce=20),
                           zs, 10)[-1][0] for _ in range(2)]
    np.testing.assert_array_equal(runs[0], runs[1])
    for bad in (0, -3, 2.5, True):
        with pytest.raises(GmflocError, match="reduce"):
            gmfloc.make_filter("gmf", model, n_particles=100, rng=1, reduce=bad)


def test_reduced_gmf_localises_a_radio_with_recovery():
    """The radio preset with ``reduce = 50`` through the localisation (the compiled radio
    update, the guard's score, recovery re-drawing half of the 50 components): a simulated
    los walk ends within 3 m of the source, never with more than 50 components; the
    rejuvenation replaces ⌈fraction · M⌉ of the M components, not of N."""
    from gmfloc.radio.localize import localize_track, validate_setup
    from gmfloc.radio.sim import load_scenario, simulate

    sc = load_scenario("los")
    log = simulate(sc, np.random.default_rng(1)).log
    tr = log.track(log.robots()[0])
    opts = {**validate_setup(["gmf"], 1000)["gmf"], "reduce": 50}
    res = localize_track(tr, "gmf", 1000, np.random.default_rng(3),
                         (sc.prior_mean(), sc.prior_cov()), None, opts)
    assert res["error"][-1] < 3.0 and res["n_components"].max() <= 50
    filt = gmfloc.make_filter("gmf", RadioSNR(), n_particles=1000,
                              rng=np.random.default_rng(4), reduce=50)
    filt.initialize(np.zeros(2), 100.0 * np.eye(2))
    before = filt.belief.means.copy()
    filt.rejuvenate(0.5, np.array([50.0, 50.0]), np.eye(2), weight=0.1)
    moved = np.any(filt.belief.means != before, axis=1)
    assert filt.n_components == 50 and moved.sum() == 25


def test_reduction_of_a_collapsed_or_flat_cloud():
    """All means equal (Ĉ = 0) merge into one component; a cloud flat in one axis (Ĉ
    singular) still gives K SPD components."""
    P = np.broadcast_to(np.eye(3), (100, 3, 3)).copy()
    lw, xc, Pc = reduce_mixture(np.zeros(100), np.ones((100, 3)), P, 10)
    assert xc.shape == (1, 3) and np.allclose(Pc[0], np.eye(3)) and abs(lw[0]) < 1e-12
    x = np.random.default_rng(1).normal(size=(100, 3))
    x[:, 2] = 0.0
    _, xc, Pc = reduce_mixture(np.zeros(100), x, P, 10)
    assert xc.shape[0] == 10 and np.all(np.linalg.eigvalsh(Pc) > 0)


def _resamplings(reduce, steps=150):
    """Resamplings of the radio preset's GMF (N = 3000) on a robot circling a source."""
    from gmfloc.radio.localize import DEFAULT_OPTIONS

    model = RadioSNR()
    ang = 2 * np.pi * np.arange(1, steps + 1) / 60.0
    robot = 20.0 * np.column_stack([np.cos(ang), np.sin(ang)])
    zs = model.simulate_readings(np.array([6.0, -4.0]), robot, np.random.default_rng(1))
    filt = gmfloc.make_filter("gmf", model, n_particles=3000, rng=np.random.default_rng(2),
                              **{**DEFAULT_OPTIONS["gmf"], "reduce": reduce})
    count = [0]
    resample = filt._resample

    def counted(W=None):
        count[0] += 1
        resample(W)

    filt._resample = counted
    filt.initialize(robot[0], 900.0 * np.eye(2))
    for k in range(steps):
        filt.predict(k + 1)
        filt.update(k + 1, np.array([zs[k]]), robot[k])
    return count[0]


def test_a_reduced_mixture_resamples_when_its_draws_degenerate():
    """The merged weights are the cells' shares of the draws, unequal by construction: the
    reduced GMF resamples when the draws it stands for degenerate (``1 / Σ W²/W0 < τ``),
    about as often as the full GMF (measured: 10 of 150 steps full, 12 with K = 50 and
    200), not when ``N_eff < τ M`` of its unequal merged weights (that rule: 36 and 29)."""
    full = _resamplings(None)
    for K in (50, 200):
        assert _resamplings(K) <= 2 * full + 2, K
