"""The bimodal radio SNR model (the paper's eq. 17, adaptive noise, linearisation) and the
filters running on it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import logsumexp
from scipy.stats import norm

import gmfloc
from gmfloc.errors import GmflocError, ShapeError
from gmfloc.models import RadioSNR, check_model
from gmfloc.models.radio import DEFAULTS
from oracles import MU0, P0

# The fitted defaults (p1, p2, d_th, z_lo, z_hi) may be re-fitted; the by-hand checks pin
# round values. π, d_min, R_min, R_max and q_var are the model's defaults; the by-hand
# checks are of the bimodal likelihood itself, without the outlier component.
PINNED = {"p1_los": -20.0, "p2_los": 60.0, "p1_nlos": -30.0, "p2_nlos": 55.0, "d_th": 12.0,
          "z_lo": 5.0, "z_hi": 45.0, "outlier_prob": 0.0}
MODEL = RadioSNR(**PINNED)
DEFAULT = RadioSNR()
ROBOT = np.array([3.0, -2.0])


# --- helpers -----------------------------------------------------------------------
def fd_jacobian(fun, x, eps=1e-5):
    """Central differences of ``fun: (N, a) -> (N, b)``, returning ``(N, b, a)``."""
    cols = []
    for j in range(x.shape[1]):
        d = np.zeros(x.shape[1])
        d[j] = eps
        cols.append((fun(x + d) - fun(x - d)) / (2 * eps))
    return np.stack(cols, axis=-1)


def sources_at(rng, robot, dists):
    """Points at the given distances from ``robot`` in random directions."""
    u = rng.standard_normal((len(dists), robot.shape[0]))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return robot + np.asarray(dists)[:, None] * u


def by_hand_R(z, m=MODEL):
    a = min(max((z - m.z_lo) / (m.z_hi - m.z_lo), 0.0), 1.0)
    return m.R_max - (m.R_max - m.R_min) * a


def spiral(K=150):
    """An outward spiral over the 40 m square [0, 40]², ~1.4 m per step."""
    th = np.linspace(0.0, 6 * np.pi, K)
    r = 2.0 + 16.0 * th / th[-1]
    return 20.0 + np.column_stack([r * np.cos(th), r * np.sin(th)])


# --- Jacobians ---------------------------------------------------------------------
@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("side", ["near", "far"])
def test_H_matches_finite_differences_of_h(dim, side):
    model = RadioSNR(dim=dim, **PINNED)
    rng = np.random.default_rng(10 * dim + (side == "far"))
    robot = rng.uniform(0, 40, dim)
    # away from d_min = 0.5 and the LOS/NLOS switch at d_th = 12
    d = rng.uniform(1.0, 11.0, 40) if side == "near" else rng.uniform(13.0, 80.0, 40)
    x = sources_at(rng, robot, d)
    H = model.H(x, 1, robot)
    J = fd_jacobian(lambda y: model.h(y, 1, robot), x)
    assert H.shape == (40, 1, dim)
    np.testing.assert_allclose(H, J, rtol=1e-6, atol=1e-9)
    # the slope is the branch's p1 / (ln 10 · d) along the line of sight
    p1 = model.p1_los if side == "near" else model.p1_nlos
    np.testing.assert_allclose(np.linalg.norm(H[:, 0], axis=1), abs(p1) / (math.log(10) * d))


@pytest.mark.parametrize("dim", [2, 3])
def test_each_branch_H_matches_finite_differences_of_its_zhat(dim):
    model = RadioSNR(dim=dim, **PINNED)
    rng = np.random.default_rng(3 + dim)
    robot = rng.uniform(0, 40, dim)
    # each branch's zhat is smooth across d_th (only its prior jumps there)
    x = sources_at(rng, robot, rng.uniform(0.8, 70.0, 60))
    branches = model.branches(x, 1, robot)
    assert len(branches) == 2
    for b_idx, b in enumerate(branches):
        J = fd_jacobian(lambda y, b_idx=b_idx: model.branches(y, 1, robot)[b_idx].zhat, x)
        assert b.H.shape == (60, 1, dim) and b.zhat.shape == (60, 1)
        np.testing.assert_allclose(b.H, J, rtol=1e-6, atol=1e-9)


def test_H_and_branch_H_are_zero_inside_d_min():
    rng = np.random.default_rng(1)
    x = np.vstack([ROBOT, sources_at(rng, ROBOT, [0.1, 0.3, 0.49, 0.5])])  # incl. d = 0
    H = MODEL.H(x, 1, ROBOT)
    assert np.all(np.isfinite(H)) and np.all(H == 0.0)
    for b in MODEL.branches(x, 1, ROBOT):
        assert np.all(b.H == 0.0)
    # just outside d_min the slope is the full LOS one
    out = sources_at(rng, ROBOT, [0.51])
    assert np.linalg.norm(MODEL.H(out, 1, ROBOT)) == pytest.approx(20 / (math.log(10) * 0.51))


# --- h and the branches by hand -------------------------------------------------------
def test_h_is_the_dominant_branch_with_d_clamped_at_d_min():
    d = np.array([0.0, 0.2, 0.5, 1.0, 7.0, 12.0, 12.001, 30.0, 400.0])
    x = ROBOT + np.column_stack([d, np.zeros_like(d)])
    dc = np.maximum(d, 0.5)
    expect = np.where(dc <= 12.0, -20.0 * np.log10(dc) + 60.0, -30.0 * np.log10(dc) + 55.0)
    h = MODEL.h(x, 1, ROBOT)
    assert h.shape == (9, 1)
    np.testing.assert_allclose(h[:, 0], expect, rtol=1e-14)
    assert h[0, 0] == h[1, 0] == h[2, 0] == pytest.approx(60.0 + 20.0 * math.log10(2.0))
    assert h[5, 0] == pytest.approx(60.0 - 20.0 * math.log10(12.0))  # d = d_th: still LOS


def test_branches_by_hand():
    d = np.array([0.3, 5.0, 12.0, 20.0])
    x = ROBOT + np.column_stack([np.zeros_like(d), d])
    los, nlos = MODEL.branches(x, 1, ROBOT)
    dc = np.maximum(d, 0.5)
    pi = np.array([0.95, 0.95, 0.95, 0.05])
    np.testing.assert_allclose(los.log_prior, np.log(pi))
    np.testing.assert_allclose(nlos.log_prior, np.log(1 - pi))
    np.testing.assert_allclose(los.zhat[:, 0], 60 - 20 * np.log10(dc))
    np.testing.assert_allclose(nlos.zhat[:, 0], 55 - 30 * np.log10(dc))


# --- likelihood ----------------------------------------------------------------------
@pytest.mark.parametrize("d", [2.0, 8.0, 11.5, 12.5, 25.0, 60.0])
@pytest.mark.parametrize("z", [3.0, 20.0, 33.0, 47.0, 58.0])
def test_log_likelihood_is_the_bimodal_mixture_by_hand(d, z):
    x = ROBOT + np.array([[0.6 * d, 0.8 * d]])
    pi = 0.95 if d <= 12.0 else 0.05
    R = by_hand_R(z)
    zl, zn = 60 - 20 * math.log10(d), 55 - 30 * math.log10(d)
    expect = math.log(
        pi * norm.pdf(z, zl, math.sqrt(R)) + (1 - pi) * norm.pdf(z, zn, math.sqrt(R))
    )
    ll = MODEL.log_likelihood(np.array([z]), x, 1, ROBOT)
    assert ll.shape == (1,)
    assert ll[0] == pytest.approx(expect, rel=1e-12, abs=1e-12)


def test_log_likelihood_uses_configured_priors_on_both_sides_of_d_th():
    m = RadioSNR(**{**PINNED, "d_th": 9.0}, pi_los_near=0.7, pi_los_far=0.2)
    z = 35.0
    for d, pi in ((8.9, 0.7), (9.1, 0.2)):
        x = ROBOT + np.array([[d, 0.0]])
        R = by_hand_R(z, m)
        zl, zn = 60 - 20 * math.log10(d), 55 - 30 * math.log10(d)
        expect = math.log(pi * norm.pdf(z, zl, R**0.5) + (1 - pi) * norm.pdf(z, zn, R**0.5))
        assert m.log_likelihood(np.array([z]), x, 1, ROBOT)[0] == pytest.approx(expect, rel=1e-12)


@pytest.mark.parametrize("z", [1e6, -1e6])
def test_log_likelihood_finite_for_absurd_readings(z):
    rng = np.random.default_rng(2)
    x = rng.uniform(-100, 100, (5000, 2))
    ll = MODEL.log_likelihood(np.array([z]), x, 1, ROBOT)
    assert ll.shape == (5000,) and np.all(np.isfinite(ll))
    # log-sum-exp of the two branches, which a linear-domain sum would lose
    los, nlos = MODEL.branches(x, 1, ROBOT)
    sd = math.sqrt(by_hand_R(z))
    expect = np.logaddexp(
        los.log_prior + norm.logpdf(z, los.zhat[:, 0], sd),
        nlos.log_prior + norm.logpdf(z, nlos.zhat[:, 0], sd),
    )
    np.testing.assert_allclose(ll, expect, rtol=1e-12)
    assert ll.max() < -1e9


@pytest.mark.parametrize("d", [0.2, 3.0, 11.0, 13.0, 40.0, 500.0])
def test_likelihood_integrates_to_one_over_z_with_constant_R(d):
    # with R_min = R_max the noise does not depend on z, so p(z | s) is a density in z
    m = RadioSNR(**PINNED, R_min=12.0, R_max=12.0)
    x = ROBOT + np.array([[d, 0.0]])
    zs = np.arange(-150.0, 150.0, 0.05)
    p = np.exp([m.log_likelihood(np.array([z]), x, 1, ROBOT)[0] for z in zs])
    assert np.sum(p) * 0.05 == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("d", [0.5, 1e4])
def test_default_likelihood_integrates_to_one_where_R_is_constant(d):
    # near the source both branches sit ≥ 6σ above z_hi (R = R_min); very far both sit
    # ≥ 4σ below z_lo (R = R_max). In the blend zone R(z) makes it only ≈ 1 (see report).
    x = ROBOT + np.array([[0.0, d]])
    zs = np.arange(-150.0, 150.0, 0.05)
    p = np.exp([MODEL.log_likelihood(np.array([z]), x, 1, ROBOT)[0] for z in zs])
    assert np.sum(p) * 0.05 == pytest.approx(1.0, abs=1e-5)


# --- adaptive R ----------------------------------------------------------------------
def test_R_blends_linearly_between_R_max_and_R_min():
    def R(z):
        out = MODEL.R(1, np.array([z]), ROBOT)
        assert out.shape == (1, 1)
        return out[0, 0]

    assert R(45.0) == R(60.0) == R(1e6) == 8.0
    assert R(5.0) == R(-20.0) == R(-1e6) == 35.0
    assert R(25.0) == pytest.approx(21.5)  # midpoint of z_lo, z_hi → midpoint of R
    assert R(15.0) == pytest.approx(35.0 - 27.0 * 0.25)
    zs = np.linspace(5.0, 45.0, 9)
    assert np.allclose(np.diff([R(z) for z in zs], 2), 0.0)  # linear
    m = RadioSNR(R_min=2.0, R_max=10.0, z_lo=0.0, z_hi=10.0, outlier_prob=0.0)
    assert m.R(1, np.array([7.5]), ROBOT)[0, 0] == pytest.approx(4.0)


# --- dynamics and the protocol -----------------------------------------------------
@pytest.mark.parametrize("dim", [2, 3])
def test_random_walk_dynamics(dim):
    m = RadioSNR(dim=dim)
    x = np.random.default_rng(0).normal(size=(7, dim))
    w = np.random.default_rng(1).normal(size=(7, dim))
    assert np.array_equal(m.F(x, 3), np.eye(dim)) and np.array_equal(m.Gamma(x, 3), np.eye(dim))
    assert np.array_equal(m.Q(3), 0.5 * np.eye(dim))
    assert np.array_equal(RadioSNR(dim=dim, q_var=2.0).Q(1), 2.0 * np.eye(dim))
    y = m.f(x, 3, None)
    assert np.array_equal(y, x) and y is not x
    assert np.array_equal(m.f(x, 3, w), x + w)
    assert m.n == m.q == dim and m.m == 1


@pytest.mark.parametrize("dim", [2, 3])
def test_check_model_passes(dim):
    m = RadioSNR(dim=dim)
    x = np.random.default_rng(dim).uniform(-30, 30, (25, dim))
    x[0] = 0.0  # one row inside d_min of the robot
    check_model(m, x, k=1, context=np.zeros(dim))
    check_model(m, x, k=1, z=np.array([30.0]), context=np.zeros(dim))


@pytest.mark.parametrize(
    "context",
    [None, [1.0], [1.0, 2.0, 3.0, 4.0], [[1.0, 2.0]], [np.nan, 1.0], [1.0, np.inf], "ab", {"x": 1}],
)
def test_bad_context_is_a_shape_error_naming_context(context):
    x = np.ones((4, 2))
    for call in (
        lambda: MODEL.h(x, 1, context),
        lambda: MODEL.H(x, 1, context),
        lambda: MODEL.branches(x, 1, context),
        lambda: MODEL.log_likelihood(np.array([30.0]), x, 1, context),
    ):
        with pytest.raises(ShapeError, match="context") as info:
            call()
        assert isinstance(info.value, ValueError)


def test_dim3_rejects_a_2d_context():
    with pytest.raises(ShapeError, match="context"):
        check_model(RadioSNR(dim=3), np.ones((3, 3)), context=np.zeros(2))


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"p3_los": 1.0}, "p3_los"),
        ({"d_th": float("nan")}, "d_th"),
        ({"p1_los": float("inf")}, "p1_los"),
        ({"R_min": "8"}, "R_min"),
        ({"q_var": True}, "q_var"),
        ({"d_min": 0.0}, "d_min"),
        ({"d_th": -3.0}, "d_th"),
        ({"q_var": -0.1}, "q_var"),
        ({"R_min": 40.0, "R_max": 35.0}, "R_min"),
        ({"R_min": 5.0, "R_max": 4.0}, "R_max"),
        ({"z_lo": 45.0, "z_hi": 45.0}, "z_lo"),
        ({"z_lo": 10.0, "z_hi": 9.0}, "z_hi"),
        ({"pi_los_near": 1.0}, "pi_los_near"),
        ({"pi_los_near": 0.0}, "pi_los_near"),
        ({"pi_los_far": 1.5}, "pi_los_far"),
        ({"pi_los_far": -0.1}, "pi_los_far"),
        ({"dim": 4}, "dim"),
        ({"dim": 1}, "dim"),
        ({"dim": [2]}, "dim"),
        # absurd but finite values (a model file of gmfloc radio localize --model)
        ({"R_max": 1e300}, "R_max"),
        ({"R_min": 1e-300, "R_max": 1e-300}, "R_min"),
        ({"p1_los": 1e300}, "p1_los"),
        ({"p1_nlos": -1e300}, "p1_nlos"),
        ({"p2_los": 1e300}, "p2_los"),
        ({"p2_nlos": 1e4}, "p2_nlos"),
        ({"d_min": 1e-300}, "d_min"),
        ({"d_th": 1e300}, "d_th"),
        ({"q_var": 1e300}, "q_var"),
        ({"q_var": 1e-300}, "q_var"),
        ({"z_lo": -1e300}, "z_lo"),
        ({"z_hi": 1e300}, "z_hi"),
    ],
)
def test_bad_parameters_name_the_parameter(kwargs, name):
    with pytest.raises(GmflocError, match=name):
        RadioSNR(**kwargs)


def test_repr_and_to_dict_round_trip():
    assert repr(RadioSNR()) == "RadioSNR()"
    m = RadioSNR(d_th=9.5, pi_los_far=0.1, R_min=6.0)
    r = repr(m)
    assert r.startswith("RadioSNR(") and "d_th=9.5" in r and "pi_los_far=0.1" in r
    assert "p1_los" not in r  # unchanged parameters are left out
    assert eval(r, {"RadioSNR": RadioSNR}).params == m.params
    for model in (RadioSNR(), m, RadioSNR(dim=3, p1_nlos=-27.25, q_var=0.125)):
        d = model.to_dict()
        assert set(d) == {"dim", *DEFAULTS}
        back = RadioSNR(**d)
        assert back.params == model.params and back.n == model.n
    assert "dim=3" in repr(RadioSNR(dim=3))


def test_spec_fixed_defaults():
    p = DEFAULT.params
    assert (p["pi_los_near"], p["pi_los_far"], p["d_min"]) == (0.95, 0.05, 0.5)
    assert (p["R_min"], p["R_max"], p["q_var"]) == (8.0, 35.0, 0.5)
    assert p["d_th"] > p["d_min"] and p["z_lo"] < p["z_hi"]
    assert DEFAULT.n == 2 and set(p) == set(DEFAULTS)


# --- simulate_readings ---------------------------------------------------------------
def test_simulate_readings_branch_fraction_matches_prior():
    # LOS and NLOS readings ~90 dB apart, so each reading's branch is unambiguous
    m = RadioSNR(**{**PINNED, "p2_los": 120.0, "p2_nlos": 30.0})
    rng = np.random.default_rng(7)
    K = 4000
    near = np.array([20.0, 20.0]) + sources_at(rng, np.zeros(2), rng.uniform(1.0, 11.0, K))
    far = np.array([20.0, 20.0]) + sources_at(rng, np.zeros(2), rng.uniform(13.0, 60.0, K))
    src = np.array([20.0, 20.0])
    for robots, pi in ((near, 0.95), (far, 0.05)):
        z = m.simulate_readings(src, robots, np.random.default_rng(11))
        assert z.shape == (K,)
        los = z > 70.0
        se = math.sqrt(pi * (1 - pi) / K)
        assert abs(los.mean() - pi) < 5 * se
    # noise variance: R at the predicted reading (R_min for these LOS readings above z_hi)
    d = np.linalg.norm(near - src, axis=1)
    z = m.simulate_readings(src, near, np.random.default_rng(12))
    res = (z - (120.0 - 20.0 * np.log10(d)))[z > 70.0]
    assert res.var() == pytest.approx(8.0, rel=0.1) and abs(res.mean()) < 0.2


def test_simulate_readings_needs_a_generator_and_is_reproducible():
    robots = spiral(20)
    for bad in (1, None, np.random.RandomState(1)):
        with pytest.raises(GmflocError, match="rng"):
            MODEL.simulate_readings([25.0, 10.0], robots, bad)
    a = MODEL.simulate_readings([25.0, 10.0], robots, np.random.default_rng(3))
    b = MODEL.simulate_readings([25.0, 10.0], robots, np.random.default_rng(3))
    assert np.array_equal(a, b) and a.shape == (20,) and np.all(np.isfinite(a))


# --- filters on the radio model ------------------------------------------------------
def run_localisation(name, N, seed, **opts):
    """Spiral over the 40 m square, model readings (every 7th missing), broad prior."""
    src = np.array([28.0, 13.0]) if seed % 2 == 0 else np.array([12.0, 30.0])
    robots = spiral(150)
    z = DEFAULT.simulate_readings(src, robots, np.random.default_rng(seed))
    filt = gmfloc.make_filter(name, DEFAULT, N, rng=seed + 10, **opts)
    filt.initialize([20.0, 20.0], 400.0 * np.eye(2))
    err = []
    for k in range(1, 151):
        filt.predict(k)
        filt.update(k, None if k % 7 == 0 else z[k - 1], context=robots[k - 1])
        err.append(np.linalg.norm(filt.estimate()[0] - src))
    assert filt.n_components == (1 if name == "ekf" else N)
    return float(np.mean(err[-20:]))  # time average over the last 20 steps


# The shipped (fitted) defaults. Margins checked over 60 seeds (20 triplets), for these
# defaults and for PINNED: worst triplet mean 3.1 m (GMF), 2.4 m (PF), 3.3 m (split);
# worst single run 4.9, 3.5, 5.2 m.
@pytest.mark.parametrize(
    "name, N, opts",
    [("gmf", 1000, {}), ("pf", 2000, {}), ("gmf", 1000, {"branches": "split"})],
    ids=["gmf", "pf", "gmf-split"],
)
def test_filters_localise_the_source(name, N, opts):
    errs = [run_localisation(name, N, seed, **opts) for seed in (0, 1, 2)]
    assert np.mean(errs) < 4.5, errs
    assert max(errs) < 8.0, errs


def test_ekf_error_is_reported(record_property):
    errs = [run_localisation("ekf", 1, seed) for seed in (0, 1, 2)]
    record_property("ekf_last20_error_m", errs)
    assert np.all(np.isfinite(errs)) and np.mean(errs) < 10.0, errs  # loose: a baseline


def test_missing_reading_is_predict_only_covariance_grows_by_Q():
    Q = MODEL.Q(1)
    # EKF: exactly P + Q, mean unchanged
    ekf = gmfloc.make_filter("ekf", MODEL)
    ekf.initialize([20.0, 20.0], 9.0 * np.eye(2))
    ekf.predict(1)
    ekf.update(1, 40.0, context=ROBOT)
    m0, P0_ = ekf.estimate()
    ekf.predict(2)
    ekf.update(2, None, context=ROBOT)
    m1, P1 = ekf.estimate()
    assert np.array_equal(m1, m0) and np.allclose(P1, P0_ + Q, rtol=1e-14)
    # GMF, classic Gaussian-sum propagation: every component and the estimate grow by Q
    gmf = gmfloc.make_filter("gmf", MODEL, 500, rng=1, mean_noise=False, mi_bound="off")
    gmf.initialize([20.0, 20.0], 25.0 * np.eye(2))
    b0 = gmf.belief
    _, c0 = gmf.estimate()
    gmf.predict(1)
    gmf.update(1, None, context=ROBOT)
    b1 = gmf.belief
    assert np.array_equal(b1.means, b0.means) and np.allclose(b1.covs, b0.covs + Q)
    assert np.allclose(gmf.estimate()[1], c0 + Q)
    # GMF as in the paper: P_i + Q (no MI violation under a broad prior), means diffuse by Q
    gmf = gmfloc.make_filter("gmf", MODEL, 4000, rng=2, mi_bound_order="paper")
    gmf.initialize([20.0, 20.0], 25.0 * np.eye(2))
    b0 = gmf.belief
    gmf.predict(1)
    gmf.update(1, None)
    b1 = gmf.belief
    assert gmf.last_mi_violations == 0 and np.allclose(b1.covs, b0.covs + Q)
    step = b1.means - b0.means
    assert np.allclose(np.cov(step.T), Q, atol=0.05)
    # PF: particle spread grows by Q
    pf = gmfloc.make_filter("pf", MODEL, 4000, rng=3)
    pf.initialize([20.0, 20.0], 25.0 * np.eye(2))
    x0 = pf.belief.means.copy()
    pf.predict(1)
    pf.update(1, None, context=ROBOT)
    assert np.allclose(np.cov((pf.belief.means - x0).T), Q, atol=0.05)
    assert np.array_equal(pf.belief.log_w, np.full(4000, -math.log(4000)))


# --- rings -----------------------------------------------------------------------------
FAR_ROBOT = np.array([-5.0, -5.0])  # 35 m from the prior mean (20, 20)
Z_8M = 60.0 - 20.0 * math.log10(8.0)  # the LOS reading of a source 8 m away


def test_gmf_single_reading_gives_a_ring_around_the_robot():
    m = RadioSNR(**PINNED, R_min=2.0, R_max=2.0)  # σ = 1.4 dB: a ring ~15 % wide
    for seed in (0, 1):
        gmf = gmfloc.make_filter("gmf", m, 2000, rng=seed)
        gmf.initialize([20.0, 20.0], 400.0 * np.eye(2))
        gmf.predict(1)
        gmf.update(1, Z_8M, context=FAR_ROBOT)
        b = gmf.belief
        w, rel = b.weights, b.means - FAR_ROBOT
        d = np.linalg.norm(rel, axis=1)
        mu = w @ d
        sd = math.sqrt(w @ (d - mu) ** 2)
        assert 7.0 < mu < 10.0 and sd < 0.25 * mu  # observed sd/mu ≈ 0.14
        ang = np.arctan2(rel[:, 1], rel[:, 0])
        circ_var = 1.0 - abs(w @ np.exp(1j * ang))
        assert circ_var > 0.4  # observed ≈ 0.6–0.7 (a point mass gives 0)
        a = np.sort(ang[w > 0.1 / len(w)])
        largest_gap = np.max(np.diff(np.r_[a, a[0] + 2 * np.pi]))
        assert largest_gap < np.pi / 2  # components all round the robot: > 270° covered


def grid_posterior():
    """Exact posterior after predict + one reading at FAR_ROBOT, on a 0.1 m grid."""
    g = np.arange(-45.0, 35.0, 0.1) + 0.05
    X, Y = np.meshgrid(g, g)
    pts = np.column_stack([X.ravel(), Y.ravel()])
    lp = -0.5 * np.sum((pts - 20.0) ** 2, axis=1) / (400.0 + MODEL.q_var)
    lp += MODEL.log_likelihood(np.array([Z_8M]), pts, 1, FAR_ROBOT)
    w = np.exp(lp - logsumexp(lp))
    d = np.linalg.norm(pts - FAR_ROBOT, axis=1)
    assert w[d > 35.0].sum() < 1e-3  # the grid holds the posterior
    Ed = w @ d
    return Ed, math.sqrt(w @ (d - Ed) ** 2), w @ pts


@pytest.mark.parametrize(
    "name, opts",
    [("gmf", {"resample": None}), ("gmf", {"branches": "split"}), ("pf", {})],
    ids=["gmf", "gmf-split", "pf"],
)
def test_single_reading_ring_matches_grid_posterior(name, opts):
    # default model: ESS ≈ 150 of 4000, so MC errors ≈ 0.2 m (distance), 0.5 m (mean)
    Ed, sd, mean = grid_posterior()
    assert 8.5 < Ed < 9.5 and 2.0 < sd < 2.8  # (the grid: 8.93, 2.37)
    filt = gmfloc.make_filter(name, MODEL, 4000, rng=5, **opts)
    filt.initialize([20.0, 20.0], 400.0 * np.eye(2))
    filt.predict(1)
    filt.update(1, Z_8M, context=FAR_ROBOT)
    b = filt.belief
    d = np.linalg.norm(b.means - FAR_ROBOT, axis=1)
    e = b.weights @ d
    assert abs(e - Ed) < 0.5
    assert 0.8 * sd < math.sqrt(b.weights @ (d - e) ** 2) < 1.25 * sd
    assert np.linalg.norm(filt.estimate()[0] - mean) < 1.5


# --- GMF weights -------------------------------------------------------------------------
def test_gmf_weight_cov_S_on_linear_model_is_textbook_gaussian_sum(linear2d):
    model, zs, _, _ = linear2d
    gmf = gmfloc.make_filter("gmf", model, 300, rng=4, weight_cov="S", resample=None)
    gmf.initialize(MU0, P0)
    gmf.predict(1)
    pred = gmf.belief
    gmf.update(1, zs[1])
    H, R = model.H(pred.means, 1)[0], model.R(1, zs[1])
    nu = zs[1][0] - pred.means @ H[0]
    S = np.einsum("j,njk,k->n", H[0], pred.covs, H[0]) + R[0, 0]
    lw = pred.log_w - 0.5 * (nu**2 / S + np.log(2 * np.pi * S))
    np.testing.assert_allclose(gmf.belief.log_w, lw - logsumexp(lw), rtol=1e-12, atol=1e-12)
    # the components are Kalman-updated, one by one
    K = np.einsum("njk,k->nj", pred.covs, H[0]) / S[:, None]
    np.testing.assert_allclose(gmf.belief.means, pred.means + K * nu[:, None], rtol=1e-12)


def _radio_gmf_one_step(**opts):
    # the paper's order: the components carry h² I + Q, so S differs from R
    opts.setdefault("mi_bound_order", "paper")
    gmf = gmfloc.make_filter("gmf", MODEL, 400, rng=9, resample=None, **opts)
    gmf.initialize([8.0, 4.0], 100.0 * np.eye(2))
    gmf.predict(1)
    pred = gmf.belief
    gmf.update(1, 38.0, context=ROBOT)
    return gmf, pred


def test_gmf_weight_cov_R_on_radio_is_full_likelihood_at_predicted_mean():
    gmf, pred = _radio_gmf_one_step()
    R = by_hand_R(38.0)
    los, nlos = MODEL.branches(pred.means, 1, ROBOT)
    ll = np.logaddexp(
        los.log_prior + norm.logpdf(38.0, los.zhat[:, 0], R**0.5),
        nlos.log_prior + norm.logpdf(38.0, nlos.zhat[:, 0], R**0.5),
    )
    lw = pred.log_w + ll
    np.testing.assert_allclose(gmf.belief.log_w, lw - logsumexp(lw), rtol=1e-12, atol=1e-12)


def test_gmf_weight_cov_S_on_radio_uses_each_branch_innovation_variance():
    gmf, pred = _radio_gmf_one_step(weight_cov="S")
    R = by_hand_R(38.0)
    terms = []
    for b in MODEL.branches(pred.means, 1, ROBOT):
        S = np.einsum("nj,njk,nk->n", b.H[:, 0], pred.covs, b.H[:, 0]) + R
        terms.append(b.log_prior + norm.logpdf(38.0, b.zhat[:, 0], np.sqrt(S)))
    lw = pred.log_w + np.logaddexp(*terms)
    np.testing.assert_allclose(gmf.belief.log_w, lw - logsumexp(lw), rtol=1e-12, atol=1e-12)
    assert np.all(pred.covs[:, 0, 0] > 0.5)  # S really differs from R here


# --- branches="split" ---------------------------------------------------------------------
def test_split_always_resamples_back_to_N_with_uniform_weights():
    N = 700
    gmf = gmfloc.make_filter("gmf", MODEL, N, rng=3, branches="split", resample=None)
    gmf.initialize([20.0, 20.0], 100.0 * np.eye(2))
    for k, robot in enumerate(spiral(5), start=1):
        gmf.predict(k)
        gmf.update(k, 30.0, context=robot)
        assert gmf.n_components == N
        assert np.array_equal(gmf.belief.log_w, np.full(N, -math.log(N)))
        assert np.all(np.isfinite(gmf.belief.means)) and gmf.belief.covs.shape == (N, 2, 2)


@pytest.mark.parametrize("pi_near", [1.0 - 1e-12, 0.999999])
def test_split_with_certain_los_equals_dominant_gmf(pi_near):
    """With π_NLOS ≈ 0 inside d_th the NLOS children carry a total normalised weight of
    order π_NLOS, and the LOS children are exactly the dominant GMF's components with the
    same S-form weights. Systematic resampling draws one uniform; both filters draw the
    same random numbers, so the ancestors (and then everything) agree unless a cumulative
    weight moves across a stratum point — a chance of order N² · π_NLOS: ~1e-6 for
    π_NLOS = 1e-12 (exact), a few particles for π_NLOS = 1e-6 (agree within MC error)."""
    m = RadioSNR(**PINNED, pi_los_near=pi_near, pi_los_far=1e-6)
    robot = np.zeros(2)
    N = 1000
    filts = [
        gmfloc.make_filter("gmf", m, N, rng=21, branches="split", resample=None),
        gmfloc.make_filter("gmf", m, N, rng=21, weight_cov="S"),
    ]
    for f in filts:
        f.initialize([5.0, 0.0], np.eye(2))
        f.predict(1)
        assert np.linalg.norm(f.belief.means - robot, axis=1).max() < m.d_th - 1.0
    z = 60.0 - 20.0 * math.log10(5.0)
    for f in filts:
        f.update(1, z, context=robot)
    split, dom = (f.belief for f in filts)
    assert len(split) == len(dom) == N
    same = np.all(np.abs(split.means - dom.means) < 1e-9, axis=1)
    if pi_near > 0.9999999:
        assert same.all()
        np.testing.assert_allclose(split.covs, dom.covs, rtol=1e-9)
    else:
        assert same.mean() > 0.98
        # MC error of the mean ≈ 1 m / √N ≈ 0.03 m; the few differing particles move it less
        assert np.linalg.norm(filts[0].estimate()[0] - filts[1].estimate()[0]) < 0.03


# --- the fused measurement terms (an optimisation, never part of the protocol) ----------
class _ProtocolOnly:
    """The radio model seen through the protocol methods only (no fused method)."""

    def __init__(self, model):
        self._m = model
        self.n, self.q, self.m = model.n, model.q, model.m

    def __getattr__(self, name):
        if name == "measurement_terms":
            raise AttributeError(name)
        return getattr(self._m, name)


def test_fused_measurement_terms_equal_the_protocol_methods():
    from gmfloc.models.protocol import generic_measurement_terms, measurement_terms

    rng = np.random.default_rng(8)
    x = rng.normal(0.0, 20.0, (500, 2))
    x[0] = ROBOT
    for z in (np.array([5.0]), np.array([33.0])):
        fused = MODEL.measurement_terms(x, 1, ROBOT, z)
        generic = generic_measurement_terms(MODEL, x, 1, ROBOT, z)
        via = measurement_terms(_ProtocolOnly(MODEL), x, 1, ROBOT, z)
        for t in (generic, via):
            np.testing.assert_array_equal(fused.zhat, t.zhat)
            np.testing.assert_array_equal(fused.H, t.H)
            np.testing.assert_array_equal(fused.log_lik, t.log_lik)
            for a, b in zip(fused.branches, t.branches, strict=True):
                for u, v in zip(a, b, strict=True):
                    np.testing.assert_array_equal(u, v)


def test_subclass_overriding_h_gets_the_generic_path():
    class Shifted(RadioSNR):
        def h(self, x, k, context=None):
            return super().h(x, k, context) + 1.0

    m = Shifted()
    x = np.random.default_rng(9).normal(0.0, 10.0, (50, 2))
    np.testing.assert_array_equal(m.measurement_terms(x, 1, ROBOT).zhat, m.h(x, 1, ROBOT))


@pytest.mark.parametrize("opts", [{}, {"weight_cov": "S", "resample": "ess", "mean_noise": False},
                                  {"weight_cov": "R"}])
def test_gmf_same_with_and_without_the_fused_path(opts, monkeypatch):
    """The fused ``measurement_terms`` gives the generic path's numbers bit for bit (the
    compiled radio update switched off), and the compiled update agrees to round-off."""
    from gmfloc.filters import gmf

    K = 6
    robot = 20.0 * np.column_stack([np.cos(np.arange(1, K + 1) / 9.0),
                                    np.sin(np.arange(1, K + 1) / 9.0)])
    zs = MODEL.simulate_readings(np.array([6.0, -4.0]), robot, np.random.default_rng(2))

    def run(model):
        f = gmfloc.make_filter("gmf", model, 300, rng=5, **opts)
        f.initialize(robot[0], 30.0**2 * np.eye(2))
        for k in range(K):
            f.step(k + 1, np.array([zs[k]]), context=robot[k])
        return f.estimate()

    compiled = run(MODEL)
    with monkeypatch.context() as m:
        m.setattr(gmf, "radio_update", lambda *args: None)
        out = [run(MODEL), run(_ProtocolOnly(MODEL))]
    np.testing.assert_array_equal(out[0][0], out[1][0])
    np.testing.assert_array_equal(out[0][1], out[1][1])
    np.testing.assert_allclose(compiled[0], out[0][0], rtol=1e-9)
    np.testing.assert_allclose(compiled[1], out[0][1], rtol=1e-7, atol=1e-9)
