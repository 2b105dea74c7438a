"""The GMF's compiled radio update (gmfloc.filters.fused) agrees with the generic path."""

from __future__ import annotations

import numpy as np
import pytest

from gmfloc.filters import fused, gmf
from gmfloc.filters.registry import make_filter
from gmfloc.models.offset import WithOffset
from gmfloc.models.radio import RadioContext, RadioSNR
from gmfloc.models.slope import WithSlope
from gmfloc.models.walls import WithWalls
from gmfloc.numerics import kernels
from gmfloc.radio.sim import FloorPlan

pytestmark = pytest.mark.skipif(not kernels.ENABLED, reason="numba not installed")

_BOX = (-100.0, -100.0, 100.0, 100.0)
#: a grid of walls over the test's sources (N(0, 30²) m): most paths cross a few
_PLAN = FloorPlan(
    walls=np.array([[[x, -90.0], [x, 90.0]] for x in (-40.0, -10.0, 12.0, 35.0)]
                   + [[[-90.0, y], [90.0, y]] for y in (-25.0, 0.5, 30.0)]),
    wall_loss_db=[6.0, 12.0, 4.0, 8.0, 6.0, 10.0, 5.0], area=_BOX, start_box=_BOX, bounds=_BOX)

CASES = {
    "radio 2-D": (lambda: RadioSNR(), [4.0, -3.0]),
    "radio, no outliers": (lambda: RadioSNR(outlier_prob=0.0), [4.0, -3.0]),
    "radio 3-D": (lambda: RadioSNR(dim=3), [4.0, -3.0, 1.5]),
    "radio, receiver height": (lambda: RadioSNR(source_height=1.0), [4.0, -3.0, 40.0]),
    "offset": (lambda: WithOffset(RadioSNR()), [4.0, -3.0]),
    "offset 3-D": (lambda: WithOffset(RadioSNR(dim=3)), [4.0, -3.0, 0.5]),
    "walls": (lambda: WithWalls(_PLAN), [4.0, -3.0]),
    "walls, receiver height": (lambda: WithWalls(_PLAN, source_height=1.0), [4.0, -3.0, 3.0]),
    "walls + offset": (lambda: WithOffset(WithWalls(_PLAN, unmapped_prob=0.2)), [4.0, -3.0]),
}


def _pair(model, weight_cov, seed=3):
    out = []
    for _ in range(2):
        f = make_filter("gmf", model, 400, np.random.default_rng(seed),
                        weight_cov=weight_cov, resample="ess", mean_noise=False)
        n = model.n
        f.initialize(np.zeros(n), np.diag([400.0] * (n - 1) + [25.0 if n > 2 else 400.0]))
        out.append(f)
    return out


@pytest.mark.parametrize("weight_cov", ["S", "R"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_fused_update_equals_the_generic_update(monkeypatch, case, weight_cov):
    make, robot0 = CASES[case]
    model = make()
    assert fused._radio_base(model) is not None
    a, b = _pair(model, weight_cov)
    taken = []

    def spy(*args):
        out = fused.radio_update(*args)
        taken.append(out is not None)
        return out

    monkeypatch.setattr(gmf, "radio_update", spy)
    rng = np.random.default_rng(11)
    readings = [-30.0, -55.0, -80.0, 10.0, -119.0, -45.0, -60.0, -95.0]  # incl. junk-like
    for k, z in enumerate(readings):
        robot = np.array(robot0) + rng.normal(size=len(robot0)) * 3.0
        ctx = RadioContext(robot, r_scale=1.0 + k % 3)
        for f in (a, b):
            f.predict(k)
        a.update(k, np.array([z]), ctx)  # fused
        with monkeypatch.context() as m:
            m.setattr(gmf, "radio_update", lambda *args: None)
            b.update(k, np.array([z]), ctx)  # generic
        np.testing.assert_allclose(a.log_evidence, b.log_evidence, rtol=1e-9, atol=1e-9)
        for name in ("log_w", "means", "covs"):
            np.testing.assert_allclose(getattr(a.belief, name), getattr(b.belief, name),
                                       rtol=1e-8, atol=1e-8)
        # the two filters go on from identical states (round-off must not accumulate)
        b._x, b._P, b._log_w = a._x.copy(), a._P.copy(), a._log_w.copy()
        b.rng.bit_generator.state = a.rng.bit_generator.state
    assert all(taken) and len(taken) == len(readings)  # every update took the fused pass


def test_other_models_take_the_generic_path():
    class Mine(RadioSNR):
        pass

    assert fused._radio_base(Mine()) is None
    assert fused._radio_base(WithSlope(RadioSNR())) is None
    assert fused._radio_base(WithOffset(Mine())) is None
    f = make_filter("gmf", RadioSNR(), 50, np.random.default_rng(0), iterations=3)
    f.initialize(np.zeros(2), 100.0 * np.eye(2))
    f.predict(0)
    f.update(0, np.array([-50.0]), np.array([1.0, 2.0]))  # iterated: generic, still works
    assert np.all(np.isfinite(f.belief.means))


@pytest.mark.parametrize("case", sorted(CASES))
def test_fused_likelihood_equals_the_model(case):
    make, robot0 = CASES[case]
    model = make()
    rng = np.random.default_rng(2)
    x = rng.normal(size=(500, model.n)) * 30.0
    x[:5, :2] = robot0[:2]  # a few sources under the receiver: within d_min
    for z in (-40.0, -90.0, 25.0, -500.0):  # the last two outside the valid SNR range
        ctx = RadioContext(robot0, r_scale=2.0)
        got = fused.radio_log_likelihood(model, np.array([z]), x, 0, ctx)
        np.testing.assert_allclose(got, model.log_likelihood(np.array([z]), x, 0, ctx),
                                   rtol=1e-11, atol=1e-11)


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("with_covs", [True, False])
def test_fused_predictive_cdf_equals_the_numpy_sum(case, with_covs):
    from scipy.special import ndtr

    from gmfloc.numerics.kalman import innovation_covariance
    from support import random_spd

    make, robot0 = CASES[case]
    model = make()
    rng = np.random.default_rng(4)
    N = 300
    x = rng.normal(size=(N, model.n)) * 20.0
    x[:3, :2] = robot0[:2]
    covs = random_spd(rng, N, model.n) if with_covs else None
    log_w = rng.normal(size=N)
    ctx = RadioContext(robot0, r_scale=1.5)
    for z in (-35.0, -70.0, -100.0):
        zz = np.array([z])
        got = fused.radio_predictive_cdf(model, zz, 0, ctx, log_w, x, covs)
        w = np.exp(log_w - np.logaddexp.reduce(log_w))
        R = model.R(0, zz, ctx)
        ref = 0.0
        for br in model.branches(x, 0, ctx):
            S = R[0, 0] if covs is None else innovation_covariance(br.H, covs, R)[:, 0, 0]
            ref += np.sum(w * np.exp(br.log_prior) * ndtr((z - br.zhat[:, 0]) / np.sqrt(S)))
        assert 0.0 < got < 1.0
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-14)
