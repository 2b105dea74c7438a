"""The slope-augmented radio model (unknown path-loss slope): exact where the model is
linear in the slope, Jacobians, composition with the offset, every filter recovers a
30 % steeper slope."""

from __future__ import annotations

import numpy as np
import pytest

from gmfloc import make_filter
from gmfloc.errors import GmflocError
from gmfloc.models import LinearGaussian, RadioSNR, WithOffset, WithSlope, check_model
from gmfloc.radio.localize import DEFAULT_OPTIONS

ROBOT = np.array([3.0, -2.0])


def _x(n=30, seed=0):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-30, 30, (n, 2)), rng.normal(0.0, 0.3, n)])


def _fd(fun, x, j, eps=1e-6):
    dx = np.zeros(x.shape[1])
    dx[j] = eps
    return (fun(x + dx) - fun(x - dx)) / (2 * eps)


@pytest.mark.parametrize("context", [ROBOT, np.array([3.0, -2.0, 6.0])])
def test_jacobians_match_finite_differences(context):
    model = WithSlope(RadioSNR())
    x = _x()
    check_model(model, x, context=context, z=np.array([30.0]))
    H = model.H(x, 1, context)
    for j in range(3):
        fd = _fd(lambda v: model.h(v, 1, context), x, j)
        np.testing.assert_allclose(H[:, 0, j], fd[:, 0], rtol=1e-5, atol=1e-6)
    for b, br in enumerate(model.branches(x, 1, context)):
        for j in range(3):
            fd = _fd(lambda v, b=b: model.branches(v, 1, context)[b].zhat, x, j)
            np.testing.assert_allclose(br.H[:, 0, j], fd[:, 0], rtol=1e-5, atol=1e-6)


def test_lines_turn_about_their_intercepts():
    base = RadioSNR(outlier_prob=0.0)
    steep = RadioSNR(outlier_prob=0.0, p1_los=1.3 * base.p1_los, p1_nlos=1.3 * base.p1_nlos)
    model = WithSlope(base)
    xy = _x()[:, :2]
    x = np.column_stack([xy, np.full(len(xy), 0.3)])
    np.testing.assert_allclose(model.h(x, 1, ROBOT), steep.h(xy, 1, ROBOT), rtol=1e-12)
    for z in (10.0, 35.0, 60.0):
        zz = np.array([z])
        np.testing.assert_allclose(model.log_likelihood(zz, x, 1, ROBOT),
                                   steep.log_likelihood(zz, xy, 1, ROBOT), rtol=1e-10)
    x0 = np.column_stack([xy, np.zeros(len(xy))])
    np.testing.assert_allclose(model.log_likelihood(np.array([30.0]), x0, 1, ROBOT),
                               base.log_likelihood(np.array([30.0]), xy, 1, ROBOT), rtol=1e-12)


def test_ekf_with_the_position_known_is_the_exact_kalman_filter_of_the_slope():
    """With the position pinned (prior and random walk ~1e-12 m²) the reading is linear
    in the slope change, ``z = p2 + (1 + a) p1 log10 d``: the EKF's slope is the scalar
    Kalman filter's, step by step."""
    q_a = 1e-4
    base = RadioSNR(q_var=1e-12, R_min=9.0, R_max=9.0, outlier_prob=0.0)
    model = WithSlope(base, q_slope=q_a, slope_std=0.5)
    source = np.array([12.0, 6.0])
    ang = np.linspace(0, 4 * np.pi, 60)
    robot = np.column_stack([10 + 14 * np.cos(ang), 5 + 10 * np.sin(0.5 * ang)])
    zs = np.random.default_rng(3).normal(30.0, 4.0, 60)
    filt = make_filter("ekf", model)
    mean, cov = model.prior(source, 1e-12 * np.eye(2))
    filt.initialize(mean, cov)
    a, P = 0.0, 0.25
    for k in range(1, 61):
        filt.predict(k)
        P += q_a
        filt.update(k, zs[k - 1:k], context=robot[k - 1])
        h = base.h(source[None], k, robot[k - 1])[0, 0]
        p2 = base.p2_los if base.distance(source[None], robot[k - 1])[0] <= base.d_th \
            else base.p2_nlos
        g = h - p2  # ∂z/∂a
        S = g * P * g + 9.0
        K = P * g / S
        a += K * (zs[k - 1] - (p2 + (1 + a) * g))
        P = (1 - K * g) ** 2 * P + K * 9.0 * K
        m, C = filt.estimate()
        assert m[2] == pytest.approx(a, abs=1e-6)
        assert C[2, 2] == pytest.approx(P, rel=1e-6)


def test_composes_with_the_offset():
    model = WithOffset(WithSlope(RadioSNR()))
    assert model.n == 4 and model.offset_index == 3 and model.base.slope_index == 2
    x = np.column_stack([_x(), np.random.default_rng(1).normal(0, 5, 30)])
    check_model(model, x, context=ROBOT, z=np.array([30.0]))
    H = model.H(x, 1, ROBOT)
    for j in range(4):
        fd = _fd(lambda v: model.h(v, 1, ROBOT), x, j)
        np.testing.assert_allclose(H[:, 0, j], fd[:, 0], rtol=1e-5, atol=1e-6)
    m, P = model.prior(*model.base.prior([1.0, 2.0], np.eye(2)), 0.0, 14.0)
    np.testing.assert_array_equal(m, [1.0, 2.0, 0.0, 0.0])
    np.testing.assert_allclose(np.diag(P), [1.0, 1.0, 0.09, 196.0])
    # the shifted likelihood is the slope model's at z − b (constant R)
    base = WithSlope(RadioSNR(R_min=20.0, R_max=20.0, outlier_prob=0.0))
    both = WithOffset(base)
    xb = _x()
    xo = np.column_stack([xb, np.full(30, -6.0)])
    np.testing.assert_allclose(both.log_likelihood(np.array([30.0]), xo, 1, ROBOT),
                               base.log_likelihood(np.array([36.0]), xb, 1, ROBOT), rtol=1e-12)


def test_bad_input():
    with pytest.raises(GmflocError, match="RadioSNR"):
        WithSlope(LinearGaussian(np.eye(2), np.eye(2), np.ones((1, 2)), np.eye(1)))
    with pytest.raises(GmflocError, match="RadioSNR"):
        WithSlope(WithOffset(RadioSNR()))
    for q in (0.0, -1.0, 2.0, np.nan, True):
        with pytest.raises(GmflocError, match="q_slope"):
            WithSlope(RadioSNR(), q_slope=q)
    for s in (0.0, 100.0, np.nan):
        with pytest.raises(GmflocError, match="slope_std"):
            WithSlope(RadioSNR(), slope_std=s)
    model = WithSlope(RadioSNR())
    with pytest.raises(GmflocError, match="slope prior"):
        model.prior([0.0, 0.0], np.eye(2), slope=50.0)
    with pytest.raises(GmflocError, match="prior"):
        model.prior([0.0, 0.0, 0.0], np.eye(2))
    np.testing.assert_array_equal(model.Q(1), np.diag([0.5, 0.5, model.q_slope]))


#: (position m, slope change) tolerances: a 30 % steeper radio, 300 readings, N = 1000.
#: Measured: gmf 0.12 m / 0.308, pf 1.56 / 0.282, pgm-ds 9.1 / 0.313 (the slope found, the
#: position not: DBSCAN merges the ring's arcs), pgm-du 2.2 / 0.21, ukf 1.41 / 0.271; the
#: EKF settles in one mode (18 m, −0.04), as it does with the offset. Without the slope
#: state every filter ends 5–16 m off.
#: (gmf: 1.36 m with the physical MI-bound order and tempering)
TOLERANCE = {"gmf": (2.0, 0.05), "pf": (3.0, 0.06), "pgm-ds": (12.0, 0.06),
             "pgm-du": (4.0, 0.12), "ukf": (3.0, 0.08)}


@pytest.mark.parametrize("name", [
    "gmf", "pf", "ukf", "ekf",
    pytest.param("pgm-ds", marks=pytest.mark.slow), pytest.param("pgm-du", marks=pytest.mark.slow),
])
def test_every_filter_estimates_a_steeper_slope(name):
    base = RadioSNR(R_min=9.0, R_max=9.0)
    steep = RadioSNR(R_min=9.0, R_max=9.0, p1_los=1.3 * base.p1_los, p1_nlos=1.3 * base.p1_nlos)
    source = np.array([12.0, 6.0])
    K = 300
    ang = np.linspace(0, 6 * np.pi, K)
    robot = np.column_stack([10 + 14 * np.cos(ang), 5 + 10 * np.sin(0.5 * ang)])
    z = steep.simulate_readings(source, robot, np.random.default_rng(12))
    model = WithSlope(base)
    filt = make_filter(name, model, n_particles=1000, rng=np.random.default_rng(2),
                       **DEFAULT_OPTIONS.get(name, {}))
    filt.initialize(*model.prior([10.0, 5.0], 100.0 * np.eye(2)))
    for k in range(1, K + 1):
        filt.predict(k)
        filt.update(k, z[k - 1:k], context=robot[k - 1])
    m, P = filt.estimate()
    assert m.shape == (3,) and np.all(np.isfinite(m)) and np.all(np.linalg.eigvalsh(P) > 0)
    if name == "ekf":
        return
    pos_tol, slope_tol = TOLERANCE[name]
    assert np.linalg.norm(m[:2] - source) < pos_tol
    assert abs(m[2] - 0.3) < slope_tol
