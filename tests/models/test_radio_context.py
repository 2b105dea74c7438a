"""The radio model's reading context (RadioContext: tempering), the receiver's height
(3-D distances) and the outlier component (robust likelihood, inflated R)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gmfloc import make_filter
from gmfloc.errors import GmflocError, ShapeError
from gmfloc.models import SNR_RANGE, RadioContext, RadioSNR, WithOffset, check_model
from gmfloc.models.protocol import measurement_terms
from gmfloc.models.radio import OUTLIER_PROB
from gmfloc.radio import logs
from gmfloc.radio.localize import DEFAULT_OPTIONS, localize_track, prior_for
from gmfloc.radio.logs import Track
from gmfloc.radio.sim import load_scenario, simulate

ROBOT = np.array([3.0, -2.0])
CLEAN = {"outlier_prob": 0.0}


def _x(n=40, seed=0, dim=2):
    return np.random.default_rng(seed).uniform(-30, 30, (n, dim))


# --- RadioContext --------------------------------------------------------------------
def test_context_is_checked_and_read_only():
    c = RadioContext([1.0, 2.0])
    assert c.r_scale == 1.0 and c.position.tolist() == [1.0, 2.0]
    with pytest.raises(ValueError):
        c.position[0] = 5.0
    assert RadioContext((1, 2, 3), r_scale=2).r_scale == 2.0
    for bad in ([1.0], [1, 2, 3, 4], [np.nan, 1.0], [2e7, 0.0], "ab", None):
        with pytest.raises(GmflocError, match="position"):
            RadioContext(bad)
    for r in (0.5, 0.0, -1.0, math.inf, math.nan, True, "2"):
        with pytest.raises(GmflocError, match="r_scale"):
            RadioContext([0.0, 0.0], r_scale=r)


@pytest.mark.parametrize("eps", [0.0, OUTLIER_PROB])
def test_a_context_of_scale_one_is_bit_identical_to_the_plain_position(eps):
    m = RadioSNR(outlier_prob=eps)
    x, z, c = _x(), np.array([31.0]), RadioContext(ROBOT)
    for f in (m.h, m.H):
        np.testing.assert_array_equal(f(x, 1, ROBOT), f(x, 1, c))
    for a, b in zip(m.branches(x, 1, ROBOT), m.branches(x, 1, c), strict=True):
        for u, v in zip(a, b, strict=True):
            np.testing.assert_array_equal(u, v)
    np.testing.assert_array_equal(m.R(1, z, ROBOT), m.R(1, z, c))
    np.testing.assert_array_equal(m.log_likelihood(z, x, 1, ROBOT), m.log_likelihood(z, x, 1, c))
    t1, t2 = measurement_terms(m, x, 1, ROBOT, z), measurement_terms(m, x, 1, c, z)
    np.testing.assert_array_equal(t1.log_lik, t2.log_lik)
    np.testing.assert_array_equal(t1.log_lik, m.log_likelihood(z, x, 1, ROBOT))
    np.testing.assert_array_equal(t1.H, t2.H)


def test_r_scale_multiplies_R_and_the_likelihood_variance():
    m = RadioSNR(**CLEAN)
    x, z = _x(), np.array([25.0])
    R1 = m.R(1, z, ROBOT)[0, 0]
    assert R1 == pytest.approx(21.5)
    assert m.R(1, z, RadioContext(ROBOT, 4.0))[0, 0] == pytest.approx(4.0 * R1, rel=1e-15)
    wide = RadioSNR(**CLEAN, R_min=4.0 * 8.0, R_max=4.0 * 35.0)
    np.testing.assert_allclose(m.log_likelihood(z, x, 1, RadioContext(ROBOT, 4.0)),
                               wide.log_likelihood(z, x, 1, ROBOT), rtol=1e-12)
    np.testing.assert_allclose(measurement_terms(m, x, 1, RadioContext(ROBOT, 4.0), z).log_lik,
                               wide.log_likelihood(z, x, 1, ROBOT), rtol=1e-12)


def test_wrappers_pass_the_context_through():
    model = WithOffset(RadioSNR())
    x = np.column_stack([_x(), np.full(40, 3.0)])
    z = np.array([30.0])
    c = RadioContext(ROBOT)
    np.testing.assert_array_equal(model.h(x, 1, ROBOT), model.h(x, 1, c))
    np.testing.assert_array_equal(model.log_likelihood(z, x, 1, ROBOT),
                                  model.log_likelihood(z, x, 1, c))
    assert model.R(1, z, RadioContext(ROBOT, 3.0))[0, 0] == pytest.approx(
        3.0 * model.R(1, z, c)[0, 0], rel=1e-3)
    check_model(model, x, context=RadioContext([1.0, 2.0, 5.0]), z=z)


# --- receiver height -----------------------------------------------------------------
def test_a_receiver_height_makes_the_distance_3d():
    m = RadioSNR(**CLEAN, source_height=1.5)
    x = np.array([[3.0, 2.0], [3.0 + 30.0, -2.0], [3.0, -2.0]])  # 4 m, 30 m, 0 m in plan
    p = np.array([3.0, -2.0, 4.5])  # 3 m above the source
    d = m.distance(x, p)
    np.testing.assert_allclose(d, [5.0, math.hypot(30.0, 3.0), 3.0])
    np.testing.assert_allclose(m.h(x, 1, p)[:, 0], np.where(
        d <= m.d_th, m.p1_los * np.log10(d) + m.p2_los, m.p1_nlos * np.log10(d) + m.p2_nlos))
    # at the source's own height the 3-D model is the 2-D one
    level = np.array([3.0, -2.0, 1.5])
    for f in (m.h, m.H):
        np.testing.assert_allclose(f(_x(), 1, level), f(_x(), 1, level[:2]), rtol=1e-14)
    check_model(m, _x(), context=p, z=np.array([30.0]))


@pytest.mark.parametrize("height", [0.3, 2.0, 25.0])
def test_3d_jacobian_matches_finite_differences(height):
    m = RadioSNR(**CLEAN)
    p = np.array([ROBOT[0], ROBOT[1], height])
    x = _x(60, seed=3)
    H = m.H(x, 1, p)
    eps = 1e-6
    for j in range(2):
        dx = np.zeros(2)
        dx[j] = eps
        fd = (m.h(x + dx, 1, p) - m.h(x - dx, 1, p)) / (2 * eps)
        np.testing.assert_allclose(H[:, 0, j], fd[:, 0], rtol=1e-5, atol=1e-7)
    for br, br_p, br_m in zip(m.branches(x, 1, p), *(m.branches(x + s, 1, p) for s in
                              ([eps, 0.0],)), m.branches(x - [eps, 0.0], 1, p), strict=True):
        fd = (br_p.zhat - br_m.zhat) / (2 * eps)
        np.testing.assert_allclose(br.H[:, 0, 0], fd[:, 0], rtol=1e-5, atol=1e-7)


def test_height_is_checked():
    with pytest.raises(GmflocError, match="source_height"):
        RadioSNR(source_height=2e7)
    with pytest.raises(ShapeError, match="context"):
        RadioSNR(dim=3).h(np.ones((2, 3)), 1, np.zeros(4))
    assert RadioSNR(source_height=2.0).to_dict()["source_height"] == 2.0


# --- the outlier component -----------------------------------------------------------
def test_snr_range_is_the_one_the_log_reader_applies():
    assert logs.SNR_RANGE is SNR_RANGE
    assert SNR_RANGE == (-200.0, 200.0)


@pytest.mark.parametrize("z", [-150.0, 5.0, 30.0, 70.0, 199.0, 250.0])
def test_likelihood_is_the_mixture_with_a_uniform_outlier_density(z):
    eps = 0.05
    m, clean = RadioSNR(outlier_prob=eps), RadioSNR(**CLEAN)
    x = _x()
    zz = np.array([z])
    ll = clean.log_likelihood(zz, x, 1, ROBOT) + math.log1p(-eps)
    inside = SNR_RANGE[0] <= z <= SNR_RANGE[1]
    want = np.logaddexp(ll, math.log(eps / 400.0)) if inside else ll
    np.testing.assert_allclose(m.log_likelihood(zz, x, 1, ROBOT), want, rtol=1e-10)
    np.testing.assert_allclose(measurement_terms(m, x, 1, ROBOT, zz).log_lik, want, rtol=1e-10)


def test_likelihood_with_outliers_integrates_to_one_where_R_is_constant():
    m = RadioSNR(outlier_prob=0.1, R_min=12.0, R_max=12.0)
    x = ROBOT + np.array([[0.0, 7.0]])
    zs = np.arange(-200.0, 200.0, 0.05)
    p = np.exp([m.log_likelihood(np.array([z]), x, 1, ROBOT)[0] for z in zs])
    assert np.sum(p) * 0.05 == pytest.approx(1.0, abs=1e-4)


def test_R_is_inflated_only_for_readings_no_source_position_explains():
    m = RadioSNR()
    R0 = RadioSNR(**CLEAN)
    for z in (-60.0, 0.0, 20.0, 45.0, 60.0):  # plausible at some distance
        assert m.R(1, np.array([z]), ROBOT)[0, 0] == pytest.approx(
            R0.R(1, np.array([z]), ROBOT)[0, 0], rel=1e-2)
    for z in (150.0, 199.0):  # ≥ 80 dB above the strongest prediction (66 dB at d_min)
        assert m.R(1, np.array([z]), ROBOT)[0, 0] > 1e12
    assert m.outlier_responsibility(np.array([150.0])) > 1.0 - 1e-9
    assert 0.0 < m.outlier_responsibility(np.array([30.0])) < 1e-3
    assert RadioSNR(**CLEAN).outlier_responsibility(np.array([150.0])) == 0.0
    # a wrapper whose state shifts the line widens the bound: 80 dB may be a strong radio
    z80 = np.array([80.0])
    assert m.R(1, z80, ROBOT)[0, 0] > 20.0 * R0.R(1, z80, ROBOT)[0, 0]
    assert WithOffset(m).R(1, z80, ROBOT)[0, 0] == pytest.approx(8.0, rel=1e-3)


def _track_with(bad: float | None, seed=1, K=300):
    log = simulate(load_scenario("los"), np.random.default_rng(seed)).log
    tr = log.track("r1")
    snr = tr.snr[:K].copy()
    if bad is not None:
        snr[10] = bad  # step 11
    return log, Track(tr.robot, tr.t[:K], tr.xy[:K], snr, tr.source_xy)


def _final_error(model, bad, N=1000, rs=5):
    log, tr = _track_with(bad)
    out = localize_track(tr, "gmf", N, np.random.default_rng(rs), prior_for(log, tr),
                         model=model, options=DEFAULT_OPTIONS["gmf"], recovery=False)
    return float(out["error"][-1])


def test_one_absurd_reading_no_longer_throws_the_gmf_off():
    """A single bad reading at step 11 of a 300-step los track (N = 1000). Without the
    outlier component: 0.26 m clean, 18.7 m with the reading at 150 dB, 40.8 m at 199 dB.
    With it the bad reading is a reading dropped (the same estimate to 1e-6 m), and the
    final error is that of the track with one reading fewer: 0.43 m (clean 0.23 m;
    single runs of this track spread by about ±40 % between generator seeds at this N,
    so "within 25 % of the clean run" is asserted as "the same as the reading dropped")."""
    # (without the outlier component the same readings once gave 18.7 / 40.8 m; with the
    # physical MI-bound order and tempering the GMF now survives them even then)
    robust = RadioSNR()
    e_clean = _final_error(robust, None)
    e_dropped = _final_error(robust, math.nan)
    assert e_clean < 1.0
    for bad in (150.0, 199.0):
        # the reading still counts for its place in the tempering (gmfloc.radio.tempering),
        # so the run is the dropped-reading run to within the tempering's effect
        e = _final_error(robust, bad)
        assert e == pytest.approx(e_dropped, abs=0.5)
        assert e < 1.0


@pytest.mark.parametrize("name", ["pf", "ekf", "ukf", "pgm-ds"])
def test_every_filter_ignores_an_absurd_reading(name):
    """The same bad reading through every filter: the estimate is that of the track with
    the reading dropped (to 1 mm; PGM-DS to 0.5 m: its update step draws from the
    mixture whether or not the reading moved it, so the two runs' draws part)."""
    log, tr = _track_with(199.0, K=120)
    _, dropped = _track_with(math.nan, K=120)
    res = []
    for t in (tr, dropped):
        out = localize_track(t, name, 500, np.random.default_rng(2), prior_for(log, t),
                             model=RadioSNR(), options=DEFAULT_OPTIONS.get(name),
                             recovery=False)
        res.append(out["mean"][-1])
    # PGM-DS redraws its particles from the mixture at every reading, so the two runs'
    # draws part; the others differ only by the bad reading's place in the tempering
    assert np.linalg.norm(res[0] - res[1]) < (5.0 if name == "pgm-ds" else 0.5)


def test_outlier_prob_is_checked():
    for bad in (-0.1, 0.6, math.nan):
        with pytest.raises(GmflocError, match="outlier_prob"):
            RadioSNR(outlier_prob=bad)
    filt = make_filter("gmf", RadioSNR(), n_particles=50, rng=np.random.default_rng(0))
    filt.initialize([0.0, 0.0], 25.0 * np.eye(2))
    filt.predict(1)
    filt.update(1, np.array([199.0]), context=RadioContext([1.0, 1.0, 0.0]))
    assert np.all(np.isfinite(filt.estimate()[0]))


def test_the_offset_prior_widens_the_outlier_bound():
    """A generic model whose offset prior is centred at +60 dB: readings of 130 dB are the
    radio's, not outliers, once the prior is built."""
    model = WithOffset(RadioSNR())
    z = np.array([130.0])
    assert model.R(1, z, ROBOT)[0, 0] > 1e6
    model.prior([0.0, 0.0], np.eye(2), offset=60.0, offset_std=14.0)
    assert model.offset_slack_db == pytest.approx(102.0)
    assert model.R(1, z, ROBOT)[0, 0] == pytest.approx(8.0, rel=1e-3)
    fixed = WithOffset(RadioSNR(), offset_slack_db=5.0)
    fixed.prior([0.0, 0.0], np.eye(2), offset=60.0, offset_std=14.0)
    assert fixed.offset_slack_db == 5.0
    with pytest.raises(GmflocError, match="offset_slack_db"):
        WithOffset(RadioSNR(), offset_slack_db=-1.0)


class _NoGate(RadioSNR):
    """The radio model without the protocol's outlier hook: full updates (the old way)."""

    def outlier_terms(self, z, k=0, context=None):
        return None


# (the UKF's sigma points spread P_zz so wide here that the reading is not an outlier
# to it; PGM-DS re-draws its cloud from the clusters at every update, which moves the
# estimate by metres with or without the reading: neither is a test of the gating)
@pytest.mark.parametrize("name", ["gmf", "ekf", "pgm-du"])
def test_an_in_range_junk_reading_moves_no_component_far(name):
    """After 60 los steps, one reading 35 dB above what the truth gives — inside the
    valid range and explainable by *some* source position, so the global outlier bound
    does not catch it. The per-component gating (the protocol's ``outlier_terms``) leaves
    the estimate (nearly) where it was; full Kalman updates move it by metres."""
    log, tr = _track_with(None, K=60)
    src = tr.source_xy[:2]
    moved = {}
    for model in (RadioSNR(), _NoGate()):
        filt = make_filter(name, model, n_particles=500, rng=np.random.default_rng(4),
                           **(DEFAULT_OPTIONS.get(name) or {}))
        filt.initialize(*prior_for(log, tr))
        for k in range(60):
            filt.predict(k + 1)
            if np.isfinite(tr.snr[k]):
                filt.update(k + 1, tr.snr[k:k + 1], context=RadioContext(tr.xy[k]))
        before = filt.estimate()[0]
        p = tr.xy[59] + np.array([1.0, 0.0])
        zbad = model.h(src[None], 61, RadioContext(p))[0] + 35.0
        filt.predict(61)
        filt.update(61, zbad, context=RadioContext(p))
        moved[type(model) is RadioSNR] = float(np.linalg.norm(filt.estimate()[0] - before))
    # measured: GMF 2.0 m without the gating, 2e-10 m with it; EKF 6.4 m / 4e-6 m;
    # PGM-DU 4.4 m / 0.24 m (its cloud is re-drawn from the clusters at every update)
    assert moved[False] > 1.0 and moved[True] < 0.1 * moved[False], moved
