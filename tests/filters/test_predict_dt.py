"""``Filter.predict(k, dt)``: a variable time step for variable-rate streams."""

from __future__ import annotations

import numpy as np
import pytest

import gmfloc
from gmfloc.errors import GmflocError
from gmfloc.models import LinearGaussian, RadioSNR
from gmfloc.models.offset import WithOffset
from gmfloc.models.slope import WithSlope


def _ekf(model, n):
    f = gmfloc.make_filter("ekf", model)
    f.initialize(np.zeros(n), np.eye(n))
    return f


@pytest.mark.parametrize("dt", [0.25, 1.0, 3.0])
def test_ekf_random_walk_grows_by_q_times_dt(dt):
    f = _ekf(RadioSNR(q_var=0.5), 2)
    f.predict(1, dt=dt)
    np.testing.assert_allclose(f.estimate()[1], (1.0 + 0.5 * dt) * np.eye(2), rtol=1e-12)
    assert f.k == 1 and f.model.q_var == 0.5  # the filter's own model is unchanged


def test_two_half_steps_are_one_step_and_no_dt_is_one_step():
    a, b, c = (_ekf(RadioSNR(), 2) for _ in range(3))
    a.predict(1, dt=0.5)
    a.predict(2, dt=0.5)
    b.predict(1, dt=1.0)
    c.predict(1)
    np.testing.assert_allclose(a.estimate()[1], b.estimate()[1], rtol=1e-12)
    np.testing.assert_allclose(c.estimate()[1], b.estimate()[1], rtol=1e-12)


def test_augmented_models_scale_every_walk():
    f = _ekf(WithOffset(RadioSNR(q_var=0.5), q_offset=0.01), 3)
    f.predict(1, dt=4.0)
    np.testing.assert_allclose(np.diag(f.estimate()[1]), [3.0, 3.0, 1.04], rtol=1e-12)
    g = _ekf(WithSlope(RadioSNR(q_var=0.5), q_slope=0.001), 3)
    g.predict(1, dt=2.0)
    np.testing.assert_allclose(np.diag(g.estimate()[1]), [2.0, 2.0, 1.002], rtol=1e-12)


@pytest.mark.parametrize("name", ["gmf", "pf", "pgm-ds", "ukf"])
def test_every_filter_spreads_by_dt(name):
    """The sample covariance after a long step is about ``P0 + q dt I`` (MC error)."""
    f = gmfloc.make_filter(name, RadioSNR(q_var=0.5), n_particles=4000, rng=1)
    f.initialize(np.zeros(2), np.eye(2))
    f.predict(1, dt=10.0)
    np.testing.assert_allclose(np.diag(f.estimate()[1]), [6.0, 6.0], rtol=0.1)


@pytest.mark.parametrize("dt", [0.0, -1.0, float("nan"), float("inf"), True, "1", 1e9])
def test_bad_dt_is_refused_and_changes_nothing(dt):
    f = _ekf(RadioSNR(), 2)
    with pytest.raises(GmflocError, match="dt"):
        f.predict(1, dt=dt)
    assert f.k == 0
    np.testing.assert_array_equal(f.estimate()[1], np.eye(2))


def test_a_model_with_a_fixed_step_refuses_dt():
    model = LinearGaussian(F=np.eye(2), Q=np.eye(2), H=np.eye(2), R=np.eye(2))
    f = _ekf(model, 2)
    with pytest.raises(GmflocError, match="fixed time step"):
        f.predict(1, dt=0.5)
    assert f.k == 0
