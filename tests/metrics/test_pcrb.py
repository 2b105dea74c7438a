"""The posterior Cramér–Rao bound: the exact Kalman case, the radio model's Fisher
information against finite differences of its log-likelihood, the tricyclist, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from tests.oracles import F2, H2, MU0, P0, Q2, R2, kalman_reference

from gmfloc.errors import GmflocError, NotPositiveDefiniteError, ShapeError
from gmfloc.metrics import measurement_information, pcrb
from gmfloc.models import RadioContext, RadioSNR, WithOffset
from gmfloc.models.linear import LinearGaussian
from gmfloc.models.protocol import Model
from gmfloc.models.tricyclist import P0 as TRI_P0
from gmfloc.models.tricyclist import X0 as TRI_X0
from gmfloc.models.tricyclist import Tricyclist

K = 25
#: steps without a reading (the bound must only predict there)
GAPS = {3, 4, 5, 11, 17}


def _kalman_covs(F, Q, H, R, P0_, steps, gaps):
    zs = [None] + [None if k in gaps else np.zeros(H.shape[0]) for k in range(1, steps + 1)]
    return kalman_reference(F, Q, H, R, np.zeros(F.shape[0]), P0_, zs, steps)[1]


def test_linear_gaussian_bound_is_the_kalman_covariance():
    model = LinearGaussian(F2, Q2, H2, R2)
    measured = [False] + [k not in GAPS for k in range(1, K + 1)]
    b = pcrb(model, MU0, P0, K, np.random.default_rng(1), n_trajectories=50, measured=measured)
    ref = _kalman_covs(F2, Q2, H2, R2, P0, K, GAPS)
    assert b.cov.shape == (K + 1, 2, 2)
    np.testing.assert_allclose(b.cov[0], P0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.cov[1:], np.array(ref), rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.inv(b.info[5]), b.cov[5], atol=1e-12)
    np.testing.assert_allclose(b.rmse(), np.sqrt(np.trace(b.cov, axis1=1, axis2=2)))
    np.testing.assert_allclose(b.rmse([1]), np.sqrt(b.cov[:, 1, 1]))


def test_singular_process_noise_is_exact_on_a_linear_model():
    """Noise on the velocity only (Q singular): still the Kalman filter covariance."""
    dt = 0.5
    F = np.array([[1.0, dt], [0.0, 1.0]])
    Q = np.array([[0.0, 0.0], [0.0, 0.2]])
    H = np.array([[1.0, 0.0]])
    R = np.array([[0.3]])
    P = np.diag([4.0, 1.0])
    b = pcrb(LinearGaussian(F, Q, H, R), [0.0, 0.0], P, K, np.random.default_rng(2),
             n_trajectories=10)
    np.testing.assert_allclose(b.cov[1:], np.array(_kalman_covs(F, Q, H, R, P, K, set())),
                               rtol=0, atol=1e-9)


def test_the_bound_never_grows_with_a_reading_and_grows_without():
    model = LinearGaussian(F2, Q2, H2, R2)
    rng = np.random.default_rng(3)
    full = pcrb(model, MU0, P0, K, rng, n_trajectories=10)
    none = pcrb(model, MU0, P0, K, rng, n_trajectories=10, measured=[False] * (K + 1))
    assert np.all(full.rmse()[1:] < none.rmse()[1:])


# --- the radio model's Fisher information --------------------------------------------
def _fd_score(model, z, x, k, context, h=1e-5):
    """Central finite differences of log p(z_i | x_i), row by row (the reference)."""
    out = np.empty(x.shape)
    for i in range(x.shape[0]):
        for j in range(x.shape[1]):
            e = np.zeros(x.shape[1])
            e[j] = h
            up = model.log_likelihood(z[i], (x[i] + e)[None], k, context)[0]
            dn = model.log_likelihood(z[i], (x[i] - e)[None], k, context)[0]
            out[i, j] = (up - dn) / (2 * h)
    return out


def _away_from_kinks(model, x, robot):
    """Rows whose distance is clear of d_min and d_th (where π_b and the clamp step)."""
    d = model.distance(x, robot)
    return x[(np.abs(d - model.d_th) > 0.05) & (d > model.d_min + 0.05)]


@pytest.mark.parametrize("params", [{}, {"outlier_prob": 0.0}, {"outlier_prob": 0.3}])
@pytest.mark.parametrize("robot", [np.array([3.0, -2.0]), np.array([1.0, 2.0, 1.5]),
                                   RadioContext([0.0, 1.0], r_scale=2.0)])
def test_radio_score_is_the_gradient_of_the_log_likelihood(params, robot):
    model = RadioSNR(**params)
    rng = np.random.default_rng(4)
    x = _away_from_kinks(model, rng.uniform(-30, 30, (60, 2)), robot)
    z = model.sample_readings(x, 0, robot, rng)
    assert z.shape == (x.shape[0], 1)
    z[:3, 0] = [-150.0, 10.0, 199.0]  # outliers and far tails too
    g = model.score(z, x, 0, robot)
    np.testing.assert_allclose(g, _fd_score(model, z[:, 0], x, 0, robot), rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("wrap", ["offset", "slope", "both"])
@pytest.mark.parametrize("robot", [np.array([3.0, -2.0]), np.array([1.0, 2.0, 1.5])])
def test_the_wrappers_scores_are_the_gradients_of_their_log_likelihoods(wrap, robot):
    """WithOffset / WithSlope / both (the generic radio's state (x, y, a, b)): the score of
    the shifted or turned branches is the gradient of the wrapper's own log-likelihood in
    every state entry, so :func:`pcrb` bounds a radio of unknown power or slope too."""
    from gmfloc.models import WithOffset, WithSlope

    base = RadioSNR()
    model = {"offset": lambda: WithOffset(base), "slope": lambda: WithSlope(base),
             "both": lambda: WithOffset(WithSlope(base))}[wrap]()
    rng = np.random.default_rng(9)
    xy = _away_from_kinks(base, rng.uniform(-30, 30, (50, 2)), robot)
    extra = rng.normal(0.0, [0.2, 5.0][: model.n - 2] if wrap == "both" else
                       (0.2 if wrap == "slope" else 5.0), (xy.shape[0], model.n - 2))
    x = np.column_stack([xy, extra])
    z = model.sample_readings(x, 0, robot, rng)
    assert z.shape == (x.shape[0], 1)
    g = model.score(z, x, 0, robot)
    assert g.shape == x.shape
    np.testing.assert_allclose(g, _fd_score(model, z[:, 0], x, 0, robot), rtol=1e-5, atol=1e-7)


def test_radio_fisher_information_matches_finite_differences():
    """J_z from the analytic score equals the mean outer product of finite-difference
    scores of the log-likelihood at the same readings (the same draws)."""
    model = RadioSNR()
    robot = np.array([2.0, -1.0])
    x = _away_from_kinks(model, np.random.default_rng(5).uniform(-25, 25, (400, 2)), robot)
    J = measurement_information(model, x, 1, robot, np.random.default_rng(6), n_readings=3)
    rng = np.random.default_rng(6)
    ref = np.zeros((2, 2))
    for _ in range(3):
        z = model.sample_readings(x, 1, robot, rng)
        s = _fd_score(model, z[:, 0], x, 1, robot)
        ref += s.T @ s
    np.testing.assert_allclose(J, ref / (3 * x.shape[0]), rtol=1e-6)
    assert np.all(np.linalg.eigvalsh(J) > 0)


def test_radio_fisher_information_of_a_clean_gaussian_branch():
    """One branch everywhere (π_LOS ≈ 1), a constant R (R_min = R_max): J_z → Hᵀ R⁻¹ H."""
    model = RadioSNR(pi_los_near=1 - 1e-12, pi_los_far=1 - 1e-12, R_min=9.0, R_max=9.0,
                     outlier_prob=0.0)
    robot = np.array([0.0, 0.0])
    x = np.tile([[6.0, 8.0]], (20000, 1))
    J = measurement_information(model, x, 1, robot, np.random.default_rng(7))
    H = model.branches(x[:1], 1, robot)[0].H[0]
    np.testing.assert_allclose(J, H.T @ H / 9.0, rtol=0.03)


def test_radio_bound_along_a_route():
    model = RadioSNR()
    route = [np.array([np.cos(0.2 * k), np.sin(0.2 * k)]) * 10.0 for k in range(31)]
    b = pcrb(model, [0.0, 0.0], 25.0 * np.eye(2), 30, np.random.default_rng(8),
             n_trajectories=400, contexts=route)
    r = b.rmse()
    assert r[0] == pytest.approx(np.sqrt(50.0))
    assert 0.1 < r[-1] < r[0]
    again = pcrb(model, [0.0, 0.0], 25.0 * np.eye(2), 30, np.random.default_rng(8),
                 n_trajectories=400, contexts=lambda k: route[k])
    np.testing.assert_array_equal(again.cov, b.cov)  # same seed, same bound


# --- the tricyclist -----------------------------------------------------------------
def test_tricyclist_bound_is_finite_and_below_the_prior():
    b = pcrb(Tricyclist(), TRI_X0, TRI_P0, 40, np.random.default_rng(9), n_trajectories=200)
    r = b.rmse([0, 1])
    assert np.all(np.isfinite(r)) and r[0] == pytest.approx(np.sqrt(TRI_P0[0, 0] + TRI_P0[1, 1]))
    assert np.all(r[1:] < r[0])
    # between readings (none at k = 2, 3) the bound only grows
    assert r[2] > r[1] and r[3] > r[2]


# --- bad input ---------------------------------------------------------------------
class _Drifting(Model):
    """F varies with the state in a noise-free direction: the bound is not finite."""

    n, q, m = 2, 1, 1

    def f(self, x, k, w=None):
        y = np.stack([x[:, 0] + 0.1 * np.sin(x[:, 1]), x[:, 1]], axis=1)
        return y if w is None else y + np.concatenate([np.zeros_like(w), w], axis=1)

    def F(self, x, k):
        F = np.zeros((x.shape[0], 2, 2))
        F[:, 0, 0] = 1.0
        F[:, 0, 1] = 0.1 * np.cos(x[:, 1])
        F[:, 1, 1] = 1.0
        return F

    def Gamma(self, x, k):
        return np.array([[0.0], [1.0]])

    def Q(self, k):
        return np.array([[0.1]])

    def h(self, x, k, context=None):
        return x[:, :1]

    def H(self, x, k, context=None):
        return np.broadcast_to(np.array([[1.0, 0.0]]), (x.shape[0], 1, 2))

    def R(self, k, z, context=None):
        return np.array([[1.0]])


def test_bad_input_is_refused_with_a_clear_error():
    model = LinearGaussian(F2, Q2, H2, R2)
    rng = np.random.default_rng(0)
    with pytest.raises(NotPositiveDefiniteError, match="cov0"):
        pcrb(model, MU0, -P0, 3, rng)
    with pytest.raises(ShapeError, match="mean0"):
        pcrb(model, [0.0], P0, 3, rng)
    with pytest.raises(ShapeError, match="mean0"):
        pcrb(model, [np.nan, 0.0], P0, 3, rng)
    with pytest.raises(ShapeError, match="measured"):
        pcrb(model, MU0, P0, 3, rng, measured=[True])
    with pytest.raises(ShapeError, match="contexts"):
        pcrb(model, MU0, P0, 3, rng, contexts=[None])
    with pytest.raises(GmflocError, match="rng"):
        pcrb(model, MU0, P0, 3, 0)
    with pytest.raises(GmflocError, match="n_trajectories"):
        pcrb(model, MU0, P0, 3, rng, n_trajectories=1)
    with pytest.raises(GmflocError, match="noise does not reach"):
        pcrb(_Drifting(), [0.0, 0.0], np.eye(2), 3, rng, n_trajectories=20)
    class _NoScore(RadioSNR):  # a mixture likelihood without the score hooks
        score = None
        sample_readings = None

    with pytest.raises(GmflocError, match="sample_readings and score"):
        pcrb(_NoScore(), [0.0, 0.0], np.eye(2), 2, rng, n_trajectories=5,
             contexts=[np.array([1.0, 1.0])] * 3)


    with pytest.raises(GmflocError, match="needs a radio model"):  # an offset over no radio
        pcrb(WithOffset(LinearGaussian(np.eye(1), np.eye(1), np.eye(1), np.eye(1))),
             [0.0, 0.0], np.eye(2), 2, rng, n_trajectories=5)
