"""The map-aware radio model: the map's walls subtracted from the LOS line."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gmfloc.errors import GmflocError
from gmfloc.models.protocol import generic_measurement_terms
from gmfloc.models.radio import RadioSNR
from gmfloc.models.walls import UNMAPPED_PROB, WithWalls
from gmfloc.radio.localize import localize_track
from gmfloc.radio.sim import FloorPlan, load_scenario, simulate

BOX = (-20.0, -20.0, 20.0, 20.0)
#: one 8 dB wall on x = 0, |y| <= 5
WALL = FloorPlan(walls=np.array([[[0.0, -5.0], [0.0, 5.0]]]), wall_loss_db=[8.0], area=BOX,
                 start_box=BOX, bounds=BOX)


def _points(n=200, seed=0):
    return np.random.default_rng(seed).uniform(-10, 10, (n, 2))


def _nlos_errors(filt, cases, seeds, last=None):
    """The mean error (m) of ``filt`` (N = 500) per case ``name: (model, prior, options)``
    over both robots of the ``nlos`` runs simulated with ``seeds`` (its last ``last`` steps
    only, or the whole track); run ``j``'s filter is seeded ``j``."""
    sc = load_scenario("nlos")
    errs = {name: [] for name in cases}
    for j, seed in enumerate(seeds):
        log = simulate(sc, np.random.default_rng(seed)).log
        for robot in log.robots():
            tr = log.track(robot)
            for name, (model, prior, opts) in cases.items():
                r = localize_track(tr, filt, 500, np.random.default_rng(j), prior, model, opts)
                errs[name].append(float(np.mean(r["error"][-(last or len(tr)):])))
    return {name: float(np.mean(v)) for name, v in errs.items()}


def test_lines_are_the_paper_los_line_minus_the_walls_and_its_nlos_line():
    m, paper = WithWalls(WALL), RadioSNR()
    x, p = _points(), np.array([3.0, 1.0])
    mapped, unmapped = m.branches(x, 0, p)
    los, nlos = paper.branches(x, 0, p)
    loss = np.where((x[:, 0] < 0) & (np.abs(p[1] + (x[:, 1] - p[1]) * (0 - p[0])
                                             / (x[:, 0] - p[0])) < 5), 8.0, 0.0)
    np.testing.assert_allclose(mapped.zhat[:, 0], los.zhat[:, 0] - loss, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(unmapped.zhat, nlos.zhat)
    np.testing.assert_array_equal(mapped.H, los.H)
    np.testing.assert_allclose(np.exp(mapped.log_prior), 1 - UNMAPPED_PROB)
    np.testing.assert_allclose(np.exp(unmapped.log_prior), UNMAPPED_PROB)
    # the dominant branch is the mapped one
    np.testing.assert_array_equal(m.h(x, 0, p), mapped.zhat)
    np.testing.assert_array_equal(m.H(x, 0, p), mapped.H)


def test_jacobian_against_finite_differences_away_from_walls():
    m = WithWalls(WALL)
    p = np.array([6.0, 1.0])
    x = np.random.default_rng(1).uniform([-9, -9], [-2, 9], (50, 2))
    x = x[np.abs(x[:, 1]) > 7]  # paths that stay clear of the wall's ends
    eps = 1e-6
    fd = np.stack([(m.h(x + eps * e, 0, p) - m.h(x - eps * e, 0, p))[:, 0] / (2 * eps)
                   for e in np.eye(2)], axis=1)
    np.testing.assert_allclose(m.H(x, 0, p)[:, 0, :], fd, rtol=1e-6, atol=1e-8)


def test_fused_terms_equal_the_protocol_methods_and_the_likelihood_formula():
    m = WithWalls(WALL, outlier_prob=0.02)
    x, p, z = _points(), np.array([3.0, -2.0]), np.array([31.0])
    t, g = m.measurement_terms(x, 0, p, z), generic_measurement_terms(m, x, 0, p, z)
    np.testing.assert_array_equal(t.zhat, g.zhat)
    np.testing.assert_array_equal(t.H, g.H)
    np.testing.assert_allclose(t.log_lik, g.log_lik, rtol=1e-12)
    R = m.noise_var(z)
    mapped, unmapped = m.branches(x, 0, p)
    clean = sum(np.exp(b.log_prior) * np.exp(-0.5 * (z[0] - b.zhat[:, 0]) ** 2 / R)
                / math.sqrt(2 * math.pi * R) for b in (mapped, unmapped))
    want = np.log(0.98 * clean + 0.02 / 400.0)
    np.testing.assert_allclose(m.log_likelihood(z, x, 0, p), want, rtol=1e-10)


def test_outlier_bound_covers_the_walls_and_still_flags_junk():
    # a reading the mapped line explains at 2 m behind 12 dB of walls (27 dB) is as clean
    # as the LOS line's own readings; one 100 dB above every line is still junk
    plan = FloorPlan(walls=np.array([[[0.0, -5.0], [0.0, 5.0]]] * 2), wall_loss_db=[6.0, 6.0],
                     area=BOX, start_box=BOX, bounds=BOX)
    m = WithWalls(plan, outlier_prob=0.02)
    x, p = np.array([[-1.0, 0.0]]), np.array([1.0, 0.0])
    z = m.h(x, 0, p)[0]
    rho = m.outlier_responsibility(z, p)
    clean = math.exp(m.log_likelihood(z, x, 0, p)[0])  # the best source explains it
    assert rho <= 0.02 / 400 / (0.02 / 400 + 0.98 * clean * 0.98)
    assert m.outlier_responsibility(np.array([170.0]), p) > 0.99


def test_time_step_dict_and_bad_input():
    m = WithWalls(WALL, unmapped_prob=0.1, q_var=0.2)
    m2 = m.for_time_step(0.5)
    assert isinstance(m2, WithWalls) and m2.walls is WALL and m2.q_var == pytest.approx(0.1)
    assert m2.unmapped_prob == 0.1
    d = m.to_dict()
    assert d["walls"] == {"n_walls": 1, "total_loss_db": 8.0} and d["unmapped_prob"] == 0.1
    assert "1 walls" in repr(m)
    with pytest.raises(GmflocError, match="walls: expected a map"):
        WithWalls([[0, 0, 1, 1]])
    for bad in (0.0, 0.7, True, "x"):
        with pytest.raises(GmflocError, match="unmapped_prob"):
            WithWalls(WALL, unmapped_prob=bad)
    with pytest.raises(GmflocError, match="unknown parameter"):
        WithWalls(WALL, p3=1.0)


def test_a_radio_behind_walls_is_found_where_the_paper_model_misplaces_it():
    # nlos: the radios are in closed rooms; the particle filter on the map-aware model
    # ends within a few metres, on the paper's model much farther (5 runs' mean: measured
    # 3.6 vs 7.5 m final at N = 1000)
    sc = load_scenario("nlos")
    prior = (sc.prior_mean(), sc.prior_cov())
    errs = _nlos_errors("pf", {"paper": (RadioSNR(), prior, {}),
                               "walls": (WithWalls(sc.floorplan), prior, {})},
                        seeds=(100, 101), last=50)
    assert errs["walls"] < 0.6 * errs["paper"]
    assert errs["walls"] < 5.0


def test_the_gmf_runs_narrow_on_the_map_aware_model():
    from gmfloc.radio.localize import DEFAULT_OPTIONS, WALLS_GMF, validate_setup

    on = validate_setup(["gmf", "pf"], 100, {}, WithWalls(WALL))
    assert on["gmf"] == {**DEFAULT_OPTIONS["gmf"], **WALLS_GMF} and on["pf"] == {}
    assert "bandwidth" not in validate_setup(["gmf"], 100, {}, RadioSNR())["gmf"]
    assert validate_setup(["gmf"], 100, {"gmf": {"bandwidth": 0.2}},
                          WithWalls(WALL))["gmf"]["bandwidth"] == 0.2
    from gmfloc.models import WithOffset
    from gmfloc.models.walls import WithLossScale

    for wrapped in (WithOffset(WithWalls(WALL)), WithLossScale(WithWalls(WALL))):
        assert validate_setup(["gmf"], 100, {}, wrapped)["gmf"]["bandwidth"] == 0.05
    assert "bandwidth" not in validate_setup(["gmf"], 100, {}, WithOffset(RadioSNR()))["gmf"]


def test_the_tracker_runs_online_on_the_map_aware_model():
    from gmfloc.radio.tracking import Tracker

    sc = load_scenario("nlos")
    tr = simulate(sc, np.random.default_rng(3)).log.track("r1")
    t = Tracker("gmf", 300, model=WithWalls(sc.floorplan), rng=1,
                prior=(sc.prior_mean(), sc.prior_cov()), area=sc.floorplan.area)
    assert t.options["bandwidth"] == 0.05  # the map-aware default
    for k in range(len(tr)):
        z = tr.snr[k]
        est = t.step(float(tr.t[k]), float(tr.xy[k, 0]), float(tr.xy[k, 1]),
                     float(z) if np.isfinite(z) else None)
    # measured 0.85–1.0 m with seeds 1–4
    assert np.hypot(*(np.asarray(est.mean)[:2] - tr.source_xy)) < 2.5
    goal = t.next_waypoint(map=sc, policy="info")
    assert goal.shape == (2,) and np.all(np.isfinite(goal))


def test_loss_scale_state():
    from gmfloc.models.protocol import generic_measurement_terms
    from gmfloc.models.walls import WithLossScale

    base = WithWalls(WALL, outlier_prob=0.02)
    m = WithLossScale(base)
    x2, p = _points(300, seed=5), np.array([3.0, 1.0])
    c = np.random.default_rng(6).normal(0.0, 0.5, (300, 1))
    x = np.hstack([x2, c])
    # c = 0 is the base model; c scales the walls' loss
    zero = np.hstack([x2, np.zeros((300, 1))])
    np.testing.assert_allclose(m.h(zero, 0, p), base.h(x2, 0, p), rtol=0, atol=1e-12)
    los = base.paper.branches(x2, 0, p)[0].zhat[:, 0]
    loss = los - base.h(x2, 0, p)[:, 0]  # the LOS line minus the mapped one: 0 or 8 dB
    assert set(np.round(loss, 9)) == {0.0, 8.0}
    want = los - (1 + c[:, 0]) * loss
    np.testing.assert_allclose(m.h(x, 0, p)[:, 0], want, rtol=0, atol=1e-9)
    # the Jacobian against finite differences (rows whose paths stay clear of the wall ends)
    clear = np.abs(x2[:, 1]) > 6.5
    xs, eps = x[clear], 1e-6
    fd = np.stack([(m.h(xs + eps * e, 0, p) - m.h(xs - eps * e, 0, p))[:, 0] / (2 * eps)
                   for e in np.eye(3)], axis=1)
    np.testing.assert_allclose(m.H(xs, 0, p)[:, 0, :], fd, rtol=1e-6, atol=1e-8)
    # fused terms = the protocol methods; the likelihood of c = 0 is the base's
    z = np.array([31.0])
    t, g = m.measurement_terms(x, 0, p, z), generic_measurement_terms(m, x, 0, p, z)
    np.testing.assert_array_equal(t.H, g.H)
    np.testing.assert_allclose(t.log_lik, g.log_lik, rtol=1e-12)
    np.testing.assert_allclose(m.log_likelihood(z, zero, 0, p), base.log_likelihood(z, x2, 0, p),
                               rtol=1e-12)
    mean, cov = m.prior(np.zeros(2), np.eye(2))
    assert mean.shape == (3,) and cov[2, 2] == 0.25 and m.scale_index == 2
    assert m.for_time_step(2.0).q_scale == pytest.approx(2e-5)
    with pytest.raises(GmflocError, match="map-aware"):
        WithLossScale(RadioSNR())
    with pytest.raises(GmflocError, match="scale_std"):
        WithLossScale(base, scale_std=0.0)


def test_loss_scale_recovers_a_map_whose_losses_are_wrong():
    # the map's losses 1.5 x the truth: the GMF on the map as given ends metres off; with
    # the loss scale in the state it is back near the exact map's error (measured on 4 runs
    # x 2 robots, N = 1000: 6.68 -> 3.42 m, exact map 3.34 m; scripts/walls_map_errors.py)
    import dataclasses

    from gmfloc.models.walls import WithLossScale
    from gmfloc.radio.localize import validate_setup

    sc = load_scenario("nlos")
    wrong = dataclasses.replace(sc.floorplan, wall_loss_db=sc.floorplan.wall_loss_db * 1.5)
    prior = (sc.prior_mean(), sc.prior_cov())
    base = WithWalls(wrong)
    opts = validate_setup(["gmf"], 500, {}, base)["gmf"]
    scaled = WithLossScale(base)
    errs = _nlos_errors("gmf", {"as given": (base, prior, opts),
                                "scale": (scaled, scaled.prior(*prior), opts)},
                        seeds=(300, 301))
    assert errs["scale"] < 0.75 * errs["as given"]
