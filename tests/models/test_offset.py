"""The offset-augmented model (unknown transmit power): exact on a linear
model, the radio likelihood shifted, Jacobians, every filter recovers the offset."""

from __future__ import annotations

import numpy as np
import pytest

from gmfloc import make_filter
from gmfloc.errors import GmflocError
from gmfloc.models import LinearGaussian, RadioSNR, check_model
from gmfloc.models.offset import WithOffset
from gmfloc.radio.localize import DEFAULT_OPTIONS
from oracles import F2, H2, MU0, P0, Q2, R2, kalman_reference

ROBOT = np.array([3.0, -2.0])
#: (position m, offset dB): PGM-DU, the paper's weakest filter, clusters (x, y, b)
#: with one eps for metres and dB and ends between the prior and the truth here
TOLERANCE = {"pgm-du": (5.0, 5.0)}


def test_protocol_shapes_and_jacobian_against_finite_differences():
    model = WithOffset(RadioSNR())
    rng = np.random.default_rng(0)
    x = np.column_stack([rng.uniform(-30, 30, (20, 2)), rng.normal(0, 5, 20)])
    check_model(model, x, context=ROBOT, z=np.array([30.0]))
    H = model.H(x, 1, ROBOT)
    eps = 1e-6
    for j in range(3):
        dx = np.zeros(3)
        dx[j] = eps
        fd = (model.h(x + dx, 1, ROBOT) - model.h(x - dx, 1, ROBOT)) / (2 * eps)
        np.testing.assert_allclose(H[:, 0, j], fd[:, 0], rtol=1e-5, atol=1e-7)
    for br in model.branches(x, 1, ROBOT):  # every branch: ∂ẑ/∂b = 1
        np.testing.assert_array_equal(br.H[:, 0, 2], 1.0)


def test_likelihood_is_the_base_likelihood_of_the_shifted_reading():
    base = RadioSNR(R_min=20.0, R_max=20.0)  # constant R: R(z) = R(z − b)
    model = WithOffset(base)
    rng = np.random.default_rng(1)
    xy = rng.uniform(-40, 40, (50, 2))
    for b in (-12.0, 0.0, 7.5):
        x = np.column_stack([xy, np.full(50, b)])
        z = np.array([35.0])
        np.testing.assert_allclose(model.log_likelihood(z, x, 1, ROBOT),
                                   base.log_likelihood(z - b, xy, 1, ROBOT), rtol=1e-12)
        np.testing.assert_allclose(model.h(x, 1, ROBOT), base.h(xy, 1, ROBOT) + b)


def test_ekf_on_the_augmented_linear_model_is_the_exact_kalman_filter():
    q_off = 0.05
    base = LinearGaussian(F2, Q2, H2, R2)
    model = WithOffset(base, q_offset=q_off)
    Fa = np.block([[F2, np.zeros((2, 1))], [np.zeros((1, 2)), np.eye(1)]])
    Qa = np.zeros((3, 3))
    Qa[:2, :2], Qa[2, 2] = Q2, q_off
    Ha = np.hstack([H2, [[1.0]]])
    mu0, P0a = model.prior(MU0, P0, offset=1.0, offset_std=2.0)
    rng = np.random.default_rng(5)
    zs = [None] + [None if k % 7 == 0 else rng.normal(2.0, 1.0, 1) for k in range(1, 41)]
    means, covs = kalman_reference(Fa, Qa, Ha, R2, mu0, P0a, zs, 40)
    filt = make_filter("ekf", model)
    filt.initialize(mu0, P0a)
    for k in range(1, 41):
        filt.predict(k)
        if zs[k] is not None:
            filt.update(k, zs[k])
        m, P = filt.estimate()
        np.testing.assert_allclose(m, means[k - 1], atol=1e-9)
        np.testing.assert_allclose(P, covs[k - 1], atol=1e-9)


@pytest.mark.parametrize("name", ["gmf", "pf", "pgm-ds", "pgm-du", "ekf", "ukf"])
def test_every_filter_estimates_the_offset(name):
    """Readings 8 dB below the model's (a weaker radio): with the offset state the
    particle and mixture filters find the source and the offset; the unimodal
    EKF/UKF run on the same model (finite, SPD) but may settle in one mode."""
    base = RadioSNR(R_min=9.0, R_max=9.0)
    source, b_true = np.array([12.0, 6.0]), -8.0
    K = 300
    ang = np.linspace(0, 6 * np.pi, K)
    robot = np.column_stack([10 + 14 * np.cos(ang), 5 + 10 * np.sin(0.5 * ang)])
    z = base.simulate_readings(source, robot, np.random.default_rng(12)) + b_true
    model = WithOffset(base)
    filt = make_filter(name, model, n_particles=1500, rng=np.random.default_rng(2),
                       **DEFAULT_OPTIONS.get(name, {}))
    filt.initialize(*model.prior([10.0, 5.0], 100.0 * np.eye(2), 0.0, 10.0))
    for k in range(1, K + 1):
        filt.predict(k)
        filt.update(k, z[k - 1:k], context=robot[k - 1])
    m, P = filt.estimate()
    assert m.shape == (3,) and P.shape == (3, 3)
    assert np.all(np.isfinite(m)) and np.all(np.linalg.eigvalsh(P) > 0)
    if name in ("ekf", "ukf"):
        return
    pos_tol, off_tol = TOLERANCE.get(name, (3.5, 2.5))
    assert np.linalg.norm(m[:2] - source) < pos_tol
    assert abs(m[2] - b_true) < off_tol


def test_without_the_offset_state_the_same_data_mislead_the_filter():
    """The control of the test above: the PF on the base model, which assumes the
    radio's nominal power, ends far from the source (without the outlier component,
    which would discount the worst of the shifted readings)."""
    base = RadioSNR(R_min=9.0, R_max=9.0, outlier_prob=0.0)
    source = np.array([12.0, 6.0])
    ang = np.linspace(0, 6 * np.pi, 300)
    robot = np.column_stack([10 + 14 * np.cos(ang), 5 + 10 * np.sin(0.5 * ang)])
    z = base.simulate_readings(source, robot, np.random.default_rng(12)) - 8.0
    filt = make_filter("pf", base, n_particles=1500, rng=np.random.default_rng(2))
    filt.initialize([10.0, 5.0], 100.0 * np.eye(2))
    for k in range(1, 301):
        filt.predict(k)
        filt.update(k, z[k - 1:k], context=robot[k - 1])
    assert np.linalg.norm(filt.estimate()[0] - source) > 5.0


def test_prior_and_bad_input():
    model = WithOffset(RadioSNR())
    m, P = model.prior([1.0, 2.0], np.eye(2), offset=-3.0, offset_std=4.0)
    np.testing.assert_array_equal(m, [1.0, 2.0, -3.0])
    np.testing.assert_array_equal(P, np.diag([1.0, 1.0, 16.0]))
    assert model.n == 3 and model.q == 3 and model.m == 1
    np.testing.assert_array_equal(model.Q(1), np.diag([0.5, 0.5, model.q_offset]))
    with pytest.raises(GmflocError, match="offset prior"):
        model.prior([0.0, 0.0], np.eye(2), offset_std=0.0)
    with pytest.raises(GmflocError, match="prior"):
        model.prior([0.0, 0.0, 0.0], np.eye(2))
    with pytest.raises(GmflocError, match="already"):
        WithOffset(model)
    with pytest.raises(GmflocError, match="one measurement channel"):
        WithOffset(LinearGaussian(np.eye(2), np.eye(2), np.eye(2), np.eye(2)))
    with pytest.raises(GmflocError, match="q_offset"):
        WithOffset(RadioSNR(), q_offset=-1.0)
    for q in (1e300, float("nan"), True, "1"):
        with pytest.raises(GmflocError, match="q_offset"):
            WithOffset(RadioSNR(), q_offset=q)
    for kw in ({"offset_std": 1e200}, {"offset_std": 1e-300}, {"offset": 1e300},
               {"offset": float("nan")}, {"offset": "0"}, {"offset_std": True}):
        with pytest.raises(GmflocError, match="offset prior"):
            model.prior([0.0, 0.0], np.eye(2), **kw)
    with pytest.raises(GmflocError, match="Model"):
        WithOffset("radio")


@pytest.mark.parametrize("base", [RadioSNR(), RadioSNR(outlier_prob=0.02),
                                  LinearGaussian(F2, Q2, H2, R2)])
def test_fused_measurement_terms_equal_the_protocol_methods(base):
    """One base geometry for h, H and the branches: the same values as the three protocol
    methods (the radio base's fused terms; a base without them through the generic path)."""
    from gmfloc.models.protocol import generic_measurement_terms
    from gmfloc.models.radio import RadioContext

    m = WithOffset(base)
    rng = np.random.default_rng(4)
    x = np.column_stack([rng.normal(0.0, 20.0, (300, 2)), rng.normal(0.0, 5.0, 300)])
    ctx = RadioContext(np.array([3.0, -2.0])) if isinstance(base, RadioSNR) else None
    for z in (None, np.array([12.0])):
        fused = m.measurement_terms(x, 1, ctx, z)
        generic = generic_measurement_terms(m, x, 1, ctx, z)
        np.testing.assert_array_equal(fused.zhat, generic.zhat)
        np.testing.assert_array_equal(fused.H, generic.H)
        if z is not None:
            np.testing.assert_array_equal(fused.log_lik, generic.log_lik)
        for a, b in zip(fused.branches, generic.branches, strict=True):
            for u, v in zip(a, b, strict=True):
                np.testing.assert_array_equal(u, v)
