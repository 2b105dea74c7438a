"""Behaviour every filter shares: registry, options, reproducibility, robustness, bad input."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

import gmfloc
from gmfloc.models import LinearGaussian
from gmfloc.numerics.mi_bound import scaled_sample_covariance
from oracles import F2, H2, MU0, P0, Q2, R2, estimates_over

ALL = ["ekf", "gmf", "pf", "pgm-ds", "pgm-du", "ukf"]
STOCHASTIC = ["gmf", "pf", "pgm-ds", "pgm-du"]
PGM = {"eps": 0.5}


def opts(name):
    return PGM if name.startswith("pgm") else {}


def make(name, model, N=300, seed=0, **kw):
    return gmfloc.make_filter(name, model, n_particles=N, rng=np.random.default_rng(seed),
                              **{**opts(name), **kw})


def test_registry_lists_all_six():
    assert gmfloc.available_filters() == ALL


def test_every_spec_option_exists_with_its_default():
    o = gmfloc.filter_options
    assert {k: o("gmf")[k] for k in ("init_cov", "mean_noise", "mi_bound", "weight_cov",
                                     "resample", "scheme", "ess_threshold")} == {
        "init_cov": "identity", "mean_noise": True, "mi_bound": "replace", "weight_cov": "R",
        "resample": "always", "scheme": "systematic", "ess_threshold": 0.5}
    assert o("gmf")["mi_bound_order"] == "physical"
    assert o("pf") == {"ess_threshold": 0.5, "scheme": "systematic", "roughen": 0.0}
    assert o("pgm-ds")["innovation"] == "consistent"
    for name in ("pgm-ds", "pgm-du"):
        d = o(name)
        assert (d["eps"], d["min_pts"], d["merge_threshold"], d["weight_cov"], d["refine"]) == (
            5.0, 8, None, "R", None)
    assert (o("pgm-du")["alpha"], o("pgm-du")["beta"], o("pgm-du")["kappa"]) == (0.01, 2.0, 0.0)


@pytest.mark.parametrize("name", ALL)
def test_same_seed_bit_identical_different_seed_differs(name, linear2d):
    model, zs, _, _ = linear2d
    a = estimates_over(make(name, model, seed=5), zs, 12)
    b = estimates_over(make(name, model, seed=5), zs, 12)
    for (ma, ca), (mb, cb) in zip(a, b, strict=True):
        assert np.array_equal(ma, mb) and np.array_equal(ca, cb)
    if name in STOCHASTIC:
        c = estimates_over(make(name, model, seed=6), zs, 12)
        assert not np.array_equal(a[-1][0], c[-1][0])


@pytest.mark.parametrize("name", ALL)
def test_hopeless_measurement_keeps_weights_finite_and_normalised(name, linear2d):
    """z = 1e6 with R = 0.5: every likelihood is ≈ exp(−10¹²), zero in linear space."""
    model, zs, _, _ = linear2d
    filt = make(name, model)
    estimates_over(filt, zs, 3)
    filt.predict(4)
    filt.update(4, np.array([1e6]))
    b = filt.belief
    assert np.all(np.isfinite(b.log_w)) and np.isclose(b.weights.sum(), 1.0)
    mean, cov = filt.estimate()
    assert np.all(np.isfinite(mean)) and np.all(np.isfinite(cov))
    filt.predict(5)
    filt.update(5, zs[5])
    assert np.all(np.isfinite(filt.estimate()[0]))


@pytest.mark.parametrize("name", ALL)
def test_missing_measurement_means_predict_only(name, linear2d):
    model, _zs, _, _ = linear2d
    f1, f2 = make(name, model, seed=2), make(name, model, seed=2)
    for f in (f1, f2):
        f.initialize(MU0, P0)
        f.predict(1)
    f1.update(1, None)  # f2 gets no update call at all
    np.testing.assert_array_equal(f1.estimate()[0], f2.estimate()[0])
    mean_pred = F2 @ MU0
    assert np.allclose(f1.estimate()[0], mean_pred, atol=0.3)


@pytest.mark.parametrize("name", ALL)
def test_belief_shapes_and_components(name, linear2d):
    model, zs, _, _ = linear2d
    filt = make(name, model, N=200)
    estimates_over(filt, zs, 4)
    b = filt.belief
    C = filt.n_components
    assert b.means.shape == (C, 2) and b.log_w.shape == (C,)
    if b.covs is not None:
        assert b.covs.shape == (C, 2, 2)
        np.linalg.cholesky(b.covs)  # every component covariance SPD
    expected = {"gmf": 200, "pf": 200, "ekf": 1, "ukf": 1}
    if name in expected:
        assert C == expected[name]
    else:
        assert 1 <= C < 200
        assert filt.particles.means.shape == (200, 2)


def test_gmf_project_keeps_components_below_the_bound_after_predict(linear2d):
    model, zs, _, _ = linear2d
    filt = make("gmf", model, N=400, mi_bound="project", init_cov="prior",
                mi_bound_order="paper")
    estimates_over(filt, zs, 3)
    filt.predict(4)
    b = filt.belief
    P_bound = scaled_sample_covariance(b.means, filt.h, b.weights)
    gap = np.linalg.eigvalsh(P_bound - b.covs).min(axis=-1)
    assert gap.min() >= -1e-10 * np.abs(P_bound).max()
    assert filt.last_mi_violations > 0  # the bound was active, not vacuous


def test_gmf_physical_order_adds_the_process_noise_after_the_bound(linear2d):
    """mean_noise=False, physical order: P_i = bound(F P_i Fᵀ) + Q, so every component
    carries at least Q and at most P_bound + Q."""
    model, zs, _, _ = linear2d
    filt = make("gmf", model, N=400, mean_noise=False, resample="ess")
    estimates_over(filt, zs, 3)
    filt.predict(4)
    b = filt.belief
    P_bound = scaled_sample_covariance(b.means, filt.h, b.weights)
    above_q = np.linalg.eigvalsh(b.covs - Q2).min(axis=-1)
    below = np.linalg.eigvalsh(P_bound + Q2 - b.covs).min(axis=-1)
    assert above_q.min() >= -1e-12 and below.min() >= -1e-10
    assert filt.last_mi_violations > 0


def test_gmf_mi_off_keeps_propagated_covariances(linear2d):
    model, _zs, _, _ = linear2d
    filt = make("gmf", model, N=50, mi_bound="off", mean_noise=False)
    filt.initialize(MU0, P0)
    P_before = filt.belief.covs.copy()
    filt.predict(1)
    np.testing.assert_allclose(filt.belief.covs, F2 @ P_before @ F2.T + Q2)


def test_gaussian_sum_mode_is_exact_bayes_for_its_own_mixture_prior(linear2d):
    """GMF(mi_bound="off", resample=None, mean_noise=False, weight_cov="S") is the
    Gaussian-sum filter: on a linear model, a bank of exact Kalman filters with weights
    ∝ N(ν; 0, S)."""
    model, zs, _, _ = linear2d
    filt = make("gmf", model, N=20, mi_bound="off", resample=None, mean_noise=False,
                weight_cov="S", init_cov="prior")
    filt.initialize(MU0, P0)
    x = filt.belief.means.copy()
    P = filt.belief.covs.copy()
    log_w = np.full(20, -np.log(20))
    for k in range(1, 11):
        filt.predict(k)
        filt.update(k, zs[k])
        for i in range(20):  # the independent reference: one KF per component
            x[i] = F2 @ x[i]
            P[i] = F2 @ P[i] @ F2.T + Q2
            S = H2 @ P[i] @ H2.T + R2
            nu = zs[k] - H2 @ x[i]
            log_w[i] += -0.5 * (nu @ np.linalg.solve(S, nu) + np.log(np.linalg.det(S))
                                + np.log(2 * np.pi))
            K = P[i] @ H2.T @ np.linalg.inv(S)
            x[i] = x[i] + K @ nu
            P[i] = (np.eye(2) - K @ H2) @ P[i]
    log_w -= np.logaddexp.reduce(log_w)
    b = filt.belief
    np.testing.assert_allclose(b.means, x, atol=1e-9)
    np.testing.assert_allclose(b.covs, P, atol=1e-9)
    np.testing.assert_allclose(b.log_w, log_w, atol=1e-9)


def test_gmf_ess_policy_resamples_less_often(linear2d):
    model, zs, _, _ = linear2d
    filt = make("gmf", model, N=300, resample="ess", ess_threshold=0.01)
    estimates_over(filt, zs, 5)
    assert np.ptp(filt.belief.log_w) > 0  # weights not reset: no resampling happened


class SpyModel(LinearGaussian):
    """Records the batch size of every model call."""

    def __init__(self):
        super().__init__(F2, Q2, H2, R2)
        self.calls = Counter()

    def _rec(self, name, x):
        self.calls[(name, x.shape[0])] += 1

    def f(self, x, k, w=None):
        self._rec("f", x)
        return super().f(x, k, w)

    def F(self, x, k):
        self._rec("F", x)
        return super().F(x, k)

    def h(self, x, k, context=None):
        self._rec("h", x)
        return super().h(x, k, context)

    def H(self, x, k, context=None):
        self._rec("H", x)
        return super().H(x, k, context)

    def log_likelihood(self, z, x, k, context=None):
        self._rec("ll", x)
        return super().log_likelihood(z, x, k, context)


@pytest.mark.parametrize("name", STOCHASTIC)
def test_no_python_loop_over_particles(name, linear2d):
    """The number of model calls per step does not grow with N, and the PF/GMF
    call the model on the whole batch at once."""
    _, zs, _, _ = linear2d
    totals = {}
    for N in (60, 600):
        spy = SpyModel()
        estimates_over(make(name, spy, N=N, eps=5.0) if name.startswith("pgm")
                   else make(name, spy, N=N), zs, 6)
        totals[N] = sum(spy.calls.values())
        if name in ("gmf", "pf"):
            assert {size for (_, size) in spy.calls} == {N}
    assert totals[60] == totals[600]


# --- bad input ---------------------------------------------------------------------------

@pytest.fixture
def model():
    return LinearGaussian(F2, Q2, H2, R2)


def test_unknown_filter_name(model):
    with pytest.raises(ValueError, match="unknown filter 'gmm'"):
        gmfloc.make_filter("gmm", model)


@pytest.mark.parametrize("name", ALL)
def test_unknown_option_is_named(name, model):
    with pytest.raises(ValueError, match="bogus"):
        gmfloc.make_filter(name, model, rng=0, bogus=1)


@pytest.mark.parametrize(("name", "kw", "word"), [
    ("gmf", {"mi_bound": "clip"}, "mi_bound"),
    ("gmf", {"init_cov": "eye"}, "init_cov"),
    ("gmf", {"weight_cov": "Q"}, "weight_cov"),
    ("gmf", {"resample": "never"}, "resample"),
    ("gmf", {"scheme": "magic"}, "scheme"),
    ("pf", {"ess_threshold": 1.5}, "ess_threshold"),
    ("pgm-ds", {"eps": -1.0}, "eps"),
    ("pgm-du", {"min_pts": 0}, "min_pts"),
    ("pgm-du", {"alpha": 0.0}, "alpha"),
    ("pgm-ds", {"refine": "gmm"}, "refine"),
])
def test_bad_option_values_are_named(name, kw, word, model):
    with pytest.raises(ValueError, match=word):
        gmfloc.make_filter(name, model, rng=0, **kw)


@pytest.mark.parametrize("N", [0, -3, 2.5, True])
def test_bad_particle_counts(N, model):
    with pytest.raises(ValueError, match="n_particles"):
        gmfloc.make_filter("pf", model, n_particles=N, rng=0)


def test_missing_rng_for_a_stochastic_filter(model):
    with pytest.raises(ValueError, match="rng"):
        gmfloc.make_filter("gmf", model)


@pytest.mark.parametrize("name", ALL)
def test_initialize_rejects_bad_mean_and_cov(name, model):
    filt = make(name, model)
    with pytest.raises(ValueError, match="mean"):
        filt.initialize(np.zeros(3), P0)
    with pytest.raises(ValueError, match="mean"):
        filt.initialize(np.array([0.0, np.nan]), P0)
    with pytest.raises(ValueError, match="cov"):
        filt.initialize(MU0, np.eye(3))
    with pytest.raises(ValueError, match=r"cov.*positive definite"):
        filt.initialize(MU0, np.diag([1.0, -1.0]))
    with pytest.raises(ValueError, match=r"cov.*symmetric"):
        filt.initialize(MU0, np.array([[1.0, 0.5], [0.0, 1.0]]))


@pytest.mark.parametrize("name", ALL)
def test_update_rejects_bad_z(name, model):
    filt = make(name, model)
    filt.initialize(MU0, P0)
    filt.predict(1)
    with pytest.raises(ValueError, match=r"z.*shape"):
        filt.update(1, np.array([1.0, 2.0]))
    with pytest.raises(ValueError, match=r"z.*NaN"):
        filt.update(1, np.array([np.nan]))
    with pytest.raises(ValueError, match="z"):
        filt.update(1, "abc")


def test_calling_before_initialize(model):
    filt = make("gmf", model)
    with pytest.raises(ValueError, match="initialize"):
        filt.predict(1)


def test_linear_gaussian_validates_matrices():
    with pytest.raises(ValueError, match="F"):
        LinearGaussian(np.ones((2, 3)), Q2, H2, R2)
    with pytest.raises(ValueError, match="H"):
        LinearGaussian(F2, Q2, np.ones((1, 3)), R2)
    with pytest.raises(ValueError, match=r"R.*positive definite"):
        LinearGaussian(F2, Q2, H2, np.array([[0.0]]))
    with pytest.raises(ValueError, match="Q"):
        LinearGaussian(F2, -np.eye(2), H2, R2)


def test_gmf_iterated_update_is_the_plain_one_on_a_linear_model(linear2d):
    model, zs, _, _ = linear2d
    out = []
    for it in (1, 4):
        filt = make("gmf", model, N=30, iterations=it)
        filt.initialize(MU0, P0)
        for k in range(1, 6):
            filt.predict(k)
            filt.update(k, zs[k])
        out.append(filt.belief)
    np.testing.assert_allclose(out[1].means, out[0].means, atol=1e-10)
    np.testing.assert_allclose(out[1].covs, out[0].covs, atol=1e-10)


def test_gmf_iterated_update_reaches_each_component_s_map():
    """On a range measurement (the radio model) the iterated EKF is Gauss–Newton on each
    component's MAP cost: at its fixed point P⁻¹(x⁺ − x) = H(x⁺)ᵀ R⁻¹ (z − h(x⁺)); the plain
    EKF (one iteration) is far from it."""
    from gmfloc.models import RadioSNR

    model = RadioSNR(outlier_prob=0.0)
    robot = np.array([0.0, 0.0])
    z = np.array([20.0])
    gap = {}
    for it in (1, 12):
        filt = make("gmf", model, N=40, iterations=it, mi_bound="off", resample=None,
                    mean_noise=False, init_cov="prior")
        filt.initialize([6.0, 4.0], 4.0 * np.eye(2))
        filt.predict(1)
        before = filt.belief
        filt.update(1, z, robot)
        x_post = filt.belief.means
        H = model.H(x_post, 1, robot)[:, 0, :]
        R = model.R(1, z, robot)[0, 0]
        lhs = np.linalg.solve(before.covs, (x_post - before.means)[..., None])[..., 0]
        rhs = H * ((z[0] - model.h(x_post, 1, robot)[:, 0]) / R)[:, None]
        gap[it] = float(np.max(np.abs(lhs - rhs)))
    assert gap[12] < 1e-4 * gap[1] and gap[1] > 1e-2, gap


def test_noise_component_keeps_the_unclustered_points():
    from gmfloc.filters.pgm import noise_component

    labels = np.array([0, -1, 1, -1, 0, -1])
    out, C = noise_component(labels, 2)
    assert C == 3 and out.tolist() == [0, 2, 1, 2, 0, 2] and labels[1] == -1  # a copy
    one = np.array([0, 0, -1])
    assert noise_component(one, 1)[1] == 1  # one point is no component: dropped as before


@pytest.mark.parametrize("name", ["pgm-ds", "pgm-du"])
def test_a_dense_spot_in_a_wide_cloud_does_not_take_the_whole_belief(name):
    """A wide belief (sd 100) with 5 % of the particles in one tight spot (sd 0.1), then an
    uninformative reading: DBSCAN (eps 1) clusters only the spot. The paper's rule drops the
    rest as noise and the belief collapses onto the spot (sd ≈ 0.1); with
    ``noise="component"`` it keeps the cloud's spread."""
    model = LinearGaussian(np.eye(2), 1e-6 * np.eye(2), np.array([[1.0, 0.0]]),
                           np.array([[1e8]]))
    sd = {}
    for noise in ("drop", "component"):
        f = gmfloc.make_filter(name, model, n_particles=3000, rng=np.random.default_rng(3),
                               eps=1.0, min_pts=4, noise=noise)
        f.initialize(np.zeros(2), 100.0**2 * np.eye(2))
        f.rejuvenate(0.05, np.array([50.0, 50.0]), 0.01 * np.eye(2))
        f.predict(1)
        f.update(1, np.array([0.0]))
        sd[noise] = float(np.sqrt(np.linalg.eigvalsh(f.estimate()[1]).min()))
    assert sd["drop"] < 0.5
    assert 80.0 < sd["component"] < 120.0
