"""The search area, divergence recovery and rate-independent (tempered) updates of
localize_track and the Tracker."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gmfloc.errors import GmflocError
from gmfloc.models import RadioSNR
from gmfloc.radio.guard import Recovery
from gmfloc.radio.localize import (
    area_for,
    check_area,
    default_area,
    localize_track,
    summarize_localization,
    validate_setup,
)
from gmfloc.radio.logs import RadioLog, Track
from gmfloc.radio.sim import load_scenario, simulate
from gmfloc.radio.tempering import Tempering, information, reading_scales
from gmfloc.radio.tracking import Tracker

N = 500


@pytest.fixture
def radio_context():
    """The model's RadioContext (gmfloc.models.radio), which tempering passes."""


@pytest.fixture(scope="module")
def los_track() -> Track:
    log = simulate(load_scenario("los"), np.random.default_rng(1)).log
    return log.track(log.robots()[0])


def _repeat(tr: Track, K: int, rate: int, rng: np.random.Generator, fresh: float = 2.0
            ) -> Track:
    """``tr`` looped to ``K`` rows at ``rate`` Hz: rows between two 1 Hz rows at
    interpolated times, positions and readings, every copy but the first with fresh
    ``N(0, fresh²)`` dB fading."""
    t0, xy0, z0 = tr.t, tr.xy, tr.snr
    n, dur = len(tr), tr.t[-1] - tr.t[0] + 1.0
    T, XY, Z = [], [], []
    for r in range(math.ceil(K / (n * rate))):
        for i in range(n):
            j = (i + 1) % n
            for q in range(rate):
                f = q / rate
                T.append(r * dur + t0[i] + f)
                XY.append(xy0[i] + f * (xy0[j] - xy0[i]) if j else xy0[i])
                both = j and np.isfinite(z0[j]) and np.isfinite(z0[i])
                zi = z0[i] + f * (z0[j] - z0[i]) if both else z0[i]
                Z.append(zi + (rng.normal(0, fresh) if (r or q) else 0.0))
    return Track(tr.robot, np.array(T)[:K], np.array(XY)[:K], np.array(Z)[:K], tr.source_xy)


def _nees(res, tr: Track) -> np.ndarray:
    e = res["mean"] - tr.source_xy[None, :2]
    return np.einsum("ki,kij,kj->k", e, np.linalg.inv(res["cov"]), e)


# --- the area ------------------------------------------------------------------------
def test_check_area_refuses_bad_boxes():
    np.testing.assert_array_equal(check_area([0, 1, 2, 3]), [0.0, 1.0, 2.0, 3.0])
    for bad in ([0, 0, 0, 1], [0, 1, 2], [0, 0, np.inf, 1], "x", [2, 0, 1, 1], [0, 0, 1e8, 1]):
        with pytest.raises(GmflocError, match="area"):
            check_area(bad)


def test_default_area_holds_a_source_beyond_the_path_s_end():
    """A 30 m straight walk: the box grows by max(20 m, 50 % of the diagonal) = 20 m, so a
    radio 10 m past the end (and 10 m to the side) is inside."""
    xy = np.column_stack([np.linspace(0, 30, 31), np.zeros(31)])
    np.testing.assert_allclose(default_area(xy), [-20, -20, 50, 20])
    a = default_area(xy)
    for src in ([40.0, 0.0], [40.0, 10.0], [-10.0, -10.0]):
        assert a[0] <= src[0] <= a[2] and a[1] <= src[1] <= a[3]
    long = np.column_stack([np.linspace(0, 100, 101), np.zeros(101)])
    np.testing.assert_allclose(default_area(long), [-50, -50, 150, 50])  # 50 % of 100 m


def test_area_for_prefers_the_given_then_the_side_file_then_the_scenario(los_track):
    log = RadioLog(los_track.t, np.full(len(los_track), "r1"), los_track.xy, los_track.snr,
                   {"prior": {"mean": [30.0, 20.0], "cov": [[100.0, 0.0], [0.0, 25.0]]}})
    np.testing.assert_allclose(area_for(log, los_track), [20, 15, 40, 25])
    np.testing.assert_allclose(area_for(log, los_track, [0, 0, 1, 1]), [0, 0, 1, 1])
    log.meta["area"] = [1, 2, 3, 4]
    np.testing.assert_allclose(area_for(log, los_track), [1, 2, 3, 4])
    log.meta["area"] = [1, 2]
    with pytest.raises(GmflocError, match="side-file area"):
        area_for(log, los_track)
    np.testing.assert_allclose(area_for(None, los_track), default_area(los_track.xy))


@pytest.mark.parametrize("name", ["gmf", "pf", "ekf"])
def test_the_estimate_never_leaves_the_area(los_track, name):
    """An area that leaves the truth out: every estimate is inside it."""
    tr = Track("r1", los_track.t[:120], los_track.xy[:120], los_track.snr[:120],
               los_track.source_xy)
    s = tr.source_xy
    area = [s[0] + 3.0, s[1] - 10.0, s[0] + 20.0, s[1] + 10.0]
    opts = validate_setup([name], N)[name]
    res = localize_track(tr, name, N, np.random.default_rng(1), (tr.xy[0], 900 * np.eye(2)),
                         None, opts, area=area)
    m = res["mean"]
    assert np.all((m[:, 0] >= area[0] - 1e-9) & (m[:, 0] <= area[2] + 1e-9))
    assert np.all((m[:, 1] >= area[1] - 1e-9) & (m[:, 1] <= area[3] + 1e-9))
    assert np.min(m[:, 0]) == pytest.approx(area[0], abs=0.5)  # pressed against the edge
    assert summarize_localization(res)["area"] == area


def test_the_tracker_s_area_grows_with_the_path():
    t = Tracker("pf", 50, rng=1, warm_up=False)
    t.step(0.0, 0.0, 0.0, 40.0)
    np.testing.assert_allclose(t.summary()["area"], [-20, -20, 20, 20])
    t.step(1.0, 30.0, 0.0, 40.0)
    np.testing.assert_allclose(t.summary()["area"], [-20, -20, 50, 20])
    t.step(2.0, 10.0, 0.0, 40.0)  # inside the box seen: unchanged
    np.testing.assert_allclose(t.summary()["area"], [-20, -20, 50, 20])
    fixed = Tracker("pf", 50, rng=1, warm_up=False, area=[0, 0, 5, 5])
    est = fixed.step(0.0, 100.0, 100.0, 40.0)
    assert fixed.summary()["area"] == [0, 0, 5, 5]
    assert 0 <= est.mean[0] <= 5 and 0 <= est.mean[1] <= 5
    with pytest.raises(GmflocError, match="area"):
        Tracker("pf", 50, rng=1, warm_up=False, area=[0, 0, -1, 1])


# --- tempering -----------------------------------------------------------------------
def test_information_and_the_scales_of_a_pause():
    """Standing still: the n-th reading at 1 Hz is worth I(n) − I(n−1) of an independent
    one (ρ = 0.5: 1, 1/3, 1/6, …), a 60 s pause at most 1/ρ = 2 readings; at 10 Hz the
    rows within 0.95 s of the last used one are merged (inf) and the used ones weigh the
    same as at 1 Hz."""
    np.testing.assert_allclose(information([0, 1, 2, 3, 1e9], 0.5), [0, 1, 4 / 3, 1.5, 2],
                               rtol=1e-8)
    s1 = reading_scales(np.arange(60.0), np.zeros((60, 2)))
    np.testing.assert_allclose(s1[:3], [1.0, 3.0, 6.0])
    assert np.sum(1 / s1) == pytest.approx(float(information(60, 0.5)))
    assert np.sum(1 / s1) < 2.0
    t10 = np.arange(600) / 10.0
    s10 = reading_scales(t10, np.zeros((600, 2)))
    used = np.isfinite(s10)
    assert used.sum() == 60 and np.all(used[::10])
    np.testing.assert_allclose(s10[used], s1)
    # moving 2 m per row (a new place): every reading used, each cell's first worth 1
    walk = reading_scales(np.arange(10.0) / 10,
                          np.column_stack([2.0 * np.arange(10), np.zeros(10)]))
    np.testing.assert_allclose(walk, 1.0)
    off = reading_scales(np.arange(5.0), np.zeros((5, 2)), rho=0.0, window_s=0.0)
    np.testing.assert_allclose(off, 1.0)
    with pytest.raises(GmflocError, match="rho"):
        Tempering(rho=1.5)


def test_cells_grow_with_the_range():
    """``cell_angle``: the cell's side is max(cell_m, cell_angle · range), rounded to
    cell_m · 2^L; a walk of 1 m steps at 1 km (cell_angle 0.1: 100 m → 128 m cells) is
    worth at most 1/ρ = 2 readings per cell, the same walk at 5 m range one reading per
    2 m cell; cell_angle 0 is the fixed cell whatever the range."""
    temp = Tempering(cell_angle=0.1)
    assert [temp.level(r) for r in (None, 5.0, 20.0, 40.0, 1000.0, 1e9)] == [0, 0, 0, 1, 6, 12]
    assert Tempering(cell_angle=0.0).level(1000.0) == 0 and Tempering().level(1000.0) == 6
    t = np.arange(60.0)
    walk = np.column_stack([t + 0.5, np.full(60, 0.5)])  # 1 m/s along x, within one 64 m cell
    far = reading_scales(t, walk, cell_angle=0.1, range_m=np.full(60, 1000.0))
    near = reading_scales(t, walk, cell_angle=0.1, range_m=np.full(60, 5.0))
    fixed = reading_scales(t, walk, cell_angle=0.0, range_m=np.full(60, 1000.0))
    np.testing.assert_allclose(near, fixed)
    assert np.sum(1 / near) == pytest.approx(30 * float(information(2, 0.5)))
    assert np.sum(1 / far) == pytest.approx(float(information(60, 0.5))) and np.sum(1 / far) < 2
    # nested counting: readings taken at a fine level still count in the coarse cell
    temp = Tempering(cell_angle=0.1)
    for k in range(10):
        temp.scale(float(k), [k + 0.5, 0.5], range_m=5.0)
    assert 1 / temp.scale(10.0, [10.5, 0.5], range_m=1000.0) == pytest.approx(
        float(information(11, 0.5) - information(10, 0.5)))
    with pytest.raises(GmflocError, match="cell_angle"):
        Tempering(cell_angle=-0.1)


def test_worth_is_what_scale_would_give_and_changes_nothing():
    """``Tempering.worth``: the look-ahead of the next readings' weights — the same numbers
    as :meth:`scale` on the same readings 1 s apart (near and far ranges, revisits of
    cells read before), and the cells untouched."""
    rng = np.random.default_rng(4)
    temp = Tempering()
    for k in range(30):  # a history: a walk that comes back on itself
        temp.scale(float(k), [abs(15 - k) * 0.7, 1.0 + 0.1 * k], range_m=8.0)
    # ten readings over the old walk at ranges up to 400 m (coarse cells), ten new places
    pos = np.column_stack([np.r_[np.linspace(0, 12, 10), np.arange(20.5, 40, 2)],
                           np.full(20, 2.5)])
    rng_m = np.r_[rng.uniform(3, 400, 10), np.full(10, 5.0)]
    w = temp.worth(pos, rng_m)
    assert np.array_equal(temp.worth(pos, rng_m), w)  # the cells did not change
    want = [1.0 / temp.scale(30.0 + j, p, range_m=r)
            for j, (p, r) in enumerate(zip(pos, rng_m, strict=True))]
    np.testing.assert_allclose(w, want, rtol=1e-12)
    assert w[:10].max() < 0.2 and np.all(w[10:] == 1.0)  # read-out places, new ones
    # a fresh tempering: the readings of one 2 m cell add I(1), I(2) − I(1), …
    np.testing.assert_allclose(Tempering().worth([[0.5, 0.5]] * 3, 5.0),
                               np.diff(information(np.arange(4), 0.5)))


def test_the_localisation_sizes_cells_by_the_belief_range():
    """A walk 1 km from the source (1 m/s, 120 s, prior sd 1 km): the guard gives the
    tempering the belief's range, so the cells of tens of metres count the walk as ~13
    readings (the fixed 2 m cells as 80) and the belief stays broader (trace 1.2e4 vs 3.8e3
    m²); a walk within 10 m of the source (prior sd 5 m) is the same run with both."""
    opts = validate_setup(["gmf"], N)["gmf"]
    t = np.arange(120.0)
    out = {}
    for far in (True, False):
        xy = np.column_stack([t if far else 54 + 0.1 * t, np.zeros(120)])
        src = np.array([60.0, 1000.0 if far else 5.0])
        z = RadioSNR().simulate_readings(src, xy, np.random.default_rng(2))
        tr = Track("r", t, xy, z, source_xy=src)
        for angle in (0.0, 0.15):
            res = localize_track(tr, "gmf", N, np.random.default_rng(3),
                                 (np.array([60.0, 0.0]), (1e6 if far else 25.0) * np.eye(2)),
                                 None, opts,
                                 recovery=False, tempering=Tempering(cell_angle=angle))
            out[far, angle] = (np.sum(1 / res["r_scale"]), np.trace(res["cov"][-1]))
    assert out[True, 0.0][0] > 60 and out[True, 0.15][0] < 20
    assert out[True, 0.15][1] > 2 * out[True, 0.0][1]
    assert out[False, 0.0] == out[False, 0.15]


def test_rows_without_a_reading_are_merged_within_the_window():
    temp = Tempering()
    assert temp.scale(0.0, [0, 0]) == 1.0
    assert temp.hold(0.5) and not temp.hold(1.0) and temp.hold(1.5)
    assert temp.state()["merged"] == 2


def test_1hz_and_10hz_give_the_same_answer(los_track, radio_context):
    """One pass of a simulated los walk (300 s) logged at 1 Hz and at 10 Hz (interpolated
    rows, fresh 2 dB fading): final errors within 10 %, mean NEES within 25 %."""
    opts = validate_setup(["gmf"], N)["gmf"]
    out = {}
    for rate in (1, 10):
        tr = _repeat(los_track, 300 * rate, rate, np.random.default_rng(5))
        res = localize_track(tr, "gmf", N, np.random.default_rng(3),
                             (tr.xy[0], 900 * np.eye(2)), None, opts, recovery=False)
        out[rate] = (res["error"][-1], _nees(res, tr)[len(tr) // 2:].mean())
    (e1, n1), (e10, n10) = out[1], out[10]
    assert abs(e10 - e1) <= 0.1 * e1 and e1 < 1.0
    assert abs(n10 - n1) <= 0.25 * n1 and n1 < 4.0


def test_tempering_keeps_a_repeated_loop_honest(los_track, radio_context):
    """The same 300 readings fed ten times (3000 steps, fresh fading): tempering keeps the
    GMF's NEES from growing with the repeats (measured with the physical MI-bound order:
    0.21 with tempering, 11.2 without; with the paper's order it was ≈ 4 vs ≈ 100)."""
    opts = validate_setup(["gmf"], N)["gmf"]
    tr = _repeat(los_track, 3000, 1, np.random.default_rng(5))
    nees = {}
    for temper in (True, False):
        res = localize_track(tr, "gmf", N, np.random.default_rng(3),
                             (tr.xy[0], 900 * np.eye(2)), None, opts, recovery=False,
                             tempering=temper)
        nees[temper] = _nees(res, tr)[1500:].mean()
    assert 0.05 < nees[True] < 6.0 and nees[False] > 5.0 * nees[True]


@pytest.mark.slow
@pytest.mark.parametrize("rate", [1, 10])
def test_long_static_run_is_consistent(los_track, radio_context, rate):
    """20 000 steps, static source, recovery and tempering on: mean NEES ≤ 4 and the truth
    outside the 99 % ellipse in at most 5 % of the steps of the second half (measured:
    0.69 / 1.1 % at 1 Hz with 150 recoveries; 0.70 / 0 % at 10 Hz with 16), final error
    < 1.5 m (0.78 / 1.02 m)."""
    opts = validate_setup(["gmf"], N)["gmf"]
    tr = _repeat(los_track, 20_000, rate, np.random.default_rng(5))
    out = localize_track(tr, "gmf", N, np.random.default_rng(3), (tr.xy[0], 900 * np.eye(2)),
                         None, opts)
    nees = _nees(out, tr)[10_000:]
    assert np.mean(nees > 9.21) <= 0.05 and np.mean(nees) <= 4.0
    assert out["error"][-1] < 1.5


# --- recovery ------------------------------------------------------------------------
def _loop_walk(seed: int, K: int = 900) -> tuple[np.ndarray, np.ndarray]:
    """A simulated los walk out and back, twice: positions (K, 2) and its source (2,)."""
    log = simulate(load_scenario("los"), np.random.default_rng(seed)).log
    tr = log.track(log.robots()[0])
    return np.concatenate([tr.xy, tr.xy[::-1], tr.xy, tr.xy[::-1]])[:K], tr.source_xy[:2].copy()


def _moved(seed: int, recovery, shift=(5.0, 0.0), K: int = 900, move: int = 600):
    """The Tracker on :func:`_loop_walk` with model readings of a source that moves by
    ``shift`` at step ``move``: (errors (K,), steps that recovered)."""
    xy, src = _loop_walk(seed, K)
    rng = np.random.default_rng(seed + 100)
    z = np.concatenate([RadioSNR().simulate_readings(src, xy[:move], rng),
                        RadioSNR().simulate_readings(src + shift, xy[move:], rng)])
    t = Tracker("gmf", N, rng=seed, recovery=recovery, warm_up=False)
    err, fired = np.empty(K), []
    for k in range(K):
        est = t.step(float(k), *xy[k], float(z[k]))
        err[k] = np.hypot(*(est.mean - (src if k < move else src + shift)))
        if est.recovered:
            fired.append(k)
            assert est.to_dict()["recovered"] is True
    assert t.summary()["recoveries"] == len(fired)
    return err, fired


@pytest.mark.parametrize(("seed", "within"), [(1, 30), (2, 65), (3, 60), (4, 75)])
def test_a_moved_source_is_found_again(seed, within):
    """The source moves 5 m at step 600: the change test (the readings at revisited places
    changed) fires within 41 steps of the move and the GMF is back within 2 m (to stay)
    24, 57, 51, 69 steps after the move with seeds 1–4 (28, 91, 68, 69 when the window's
    alternative got the escalated 5 % whatever its readings said; seed 4's robot first
    comes within 3.5 m of the new place 68 steps after the move). Without recovery only
    the tempering's forgetting helps: 152 steps (seed 4: 94)."""
    err, fired = _moved(seed, True)
    assert any(600 <= f <= 641 for f in fired)
    back = next(i for i in range(300) if np.all(err[600 + i:620 + i] < 2.0))
    assert back <= within and err[-1] < 1.0
    if seed == 4:  # the walk's: its robot first comes within 3.5 m of the new place late
        xy, src = _loop_walk(seed)
        near = np.flatnonzero(np.hypot(*(xy[600:] - src - (5.0, 0.0)).T) < 3.5)
        assert near[0] >= 60
    if seed == 1:
        err0, fired0 = _moved(seed, False)
        assert fired0 == []
        assert next(i for i in range(300) if np.all(err0[600 + i:620 + i] < 2.0)) > 100


def test_recovery_is_quiet_on_a_clean_run():
    """No move: recovery does not fire and the final error is that without it."""
    err, fired = _moved(3, Recovery(), shift=(0.0, 0.0))
    err0, _ = _moved(3, False, shift=(0.0, 0.0))
    assert fired == []
    assert err[-1] <= 1.1 * err0[-1] + 1e-9


def test_recovery_detector_fires_on_badly_predicted_readings_only():
    """The CUSUM on the predictive scores: N(0, 1) scores (an honest filter) fire it at
    most 3 times in 20 000 readings (about 5 per 100 000 measured); scores of spread 3 fire
    it, with the weight doubling while the firings follow one another (0.05, 0.1, 0.2,
    0.4, then max_fraction)."""
    rec = Recovery()
    rng = np.random.default_rng(2)
    assert sum(rec.observe(float(q)) > 0 for q in rng.normal(0.0, 1.0, 20_000)) <= 3
    rec = Recovery()
    assert rec.observe(math.nan) == 0.0
    weights = [w for q in rng.normal(0.0, 3.0, 400) if (w := rec.observe(float(q)))]
    assert weights[:5] == pytest.approx([0.05, 0.1, 0.2, 0.4, 0.5])
    assert rec.fired == len(weights) >= 8
    for bad in ({"weight": 0.0}, {"max_fraction": 1.5}, {"window": 0}, {"cells": 2.5},
                {"ratio": 1.0}, {"threshold": math.inf}, {"max_weight": 1.0},
                {"max_weight": True}):
        with pytest.raises(GmflocError, match="Recovery"):
            Recovery(**bad)


def test_a_change_weighs_the_window_by_its_bayes_factor():
    """Recovery.change_weight: the posterior probability ``π B / (π B + 1 − π)`` of the
    alternative, within ``[π, max_weight]``."""
    rec = Recovery()
    assert rec.change_weight(0.05, 0.0) == pytest.approx(0.05)
    assert rec.change_weight(0.05, math.log(19.0)) == pytest.approx(0.5)
    assert rec.change_weight(0.1, math.log(3.0)) == pytest.approx(0.25)
    assert rec.change_weight(0.05, -40.0) == 0.05  # the belief explains them better
    assert rec.change_weight(0.05, 1e6) == 0.9  # capped: the belief keeps a share


def test_window_evidence_is_the_integral_over_the_area():
    """window_posterior's log evidence, ``log (1/|A|) ∫_A Π_j p(z_j | s) ds``, against a
    fine brute-force grid (to 0.02 nats); belief_log_evidence of a one-point belief is the
    readings' log-likelihood there; and readings from the truth favour a belief at the
    truth over the area (B < 1) and an area over a belief 6 m off (B ≫ 1)."""
    from gmfloc.filters import make_filter
    from gmfloc.radio.guard import _grid, belief_log_evidence, window_posterior
    from gmfloc.radio.tempering import radio_context

    model, rng = RadioSNR(), np.random.default_rng(4)
    truth, area = np.array([3.0, -2.0]), np.array([-20.0, -15.0, 25.0, 20.0])
    at = np.column_stack([np.linspace(-10, 10, 12), np.linspace(-8, 6, 12)])
    z = model.simulate_readings(truth, at, rng)
    readings = [(k, np.array([z[k]]), radio_context(at[k])) for k in range(12)]
    win = window_posterior(model, readings, area, np.zeros(0))
    pts = _grid(area[:2], area[2:], 600)
    ll = sum(model.log_likelihood(zk, pts, k, c) for k, zk, c in readings)
    brute = float(np.logaddexp.reduce(ll) - np.log(pts.shape[0]))
    assert win.log_evidence == pytest.approx(brute, abs=0.02)
    assert np.hypot(*(win.mean - truth)) < 3.0 and np.all(np.linalg.eigvalsh(win.cov) > 0)

    filt = make_filter("ekf", model)
    for at_mean, sign in ((truth, -1.0), (truth + np.array([6.0, 0.0]), 1.0)):
        filt.initialize(at_mean, 0.01 * np.eye(2))
        ev = belief_log_evidence(filt, readings)
        direct = sum(float(model.log_likelihood(zk, at_mean[None], k, c)[0])
                     for k, zk, c in readings)
        assert ev == pytest.approx(direct, rel=1e-12)
        assert sign * (win.log_evidence - ev) > 2.0


def test_predictive_score_is_the_probability_integral_transform():
    """predictive_score on an EKF (one Gaussian; the LOS and NLOS branches): Φ⁻¹ of the
    two-branch mixture's CDF at the reading, each branch ``N(ẑ_b, H P Hᵀ + R)``; and
    monotone in the reading, finite far in the tails."""
    from scipy.special import ndtr, ndtri

    from gmfloc.filters import make_filter
    from gmfloc.radio.guard import predictive_score
    from gmfloc.radio.tempering import radio_context

    model = RadioSNR(outlier_prob=0.0)
    filt = make_filter("ekf", model)
    filt.initialize(np.array([3.0, 4.0]), np.diag([2.0, 1.0]))
    ctx = radio_context([0.0, 0.0])
    z = np.array([35.0])
    R = float(model.R(1, z, ctx)[0, 0])
    F = 0.0
    for br in model.branches(filt.belief.means, 1, ctx):  # LOS and NLOS
        H, P = br.H[0, 0], filt.belief.covs[0]
        F += math.exp(br.log_prior[0]) * ndtr((35.0 - br.zhat[0, 0]) / math.sqrt(H @ P @ H + R))
    assert predictive_score(filt, 1, z, ctx) == pytest.approx(float(ndtri(F)), rel=1e-9)
    q = [predictive_score(filt, 1, np.array([v]), ctx) for v in (-50.0, 20.0, 60.0, 150.0)]
    assert q == sorted(q) and abs(q[0]) < 40 and abs(q[-1]) < 40


def _revisits(temp: Tempering, rng: np.random.Generator, loops: int, shift: float = 0.0,
              t0: float = 0.0) -> list[int]:
    """A 40-place loop walked ``loops`` times with N(0, 4²) dB readings about a fixed
    place-to-place pattern (the shadowing), ``shift`` dB added to the first half of the
    places: the loop steps (1 s apart) at which ``temp.changed()`` fired."""
    pattern = np.random.default_rng(99).normal(0.0, 6.0, 40)
    fired = []
    for j in range(loops * 40):
        i = j % 40
        z = 40.0 + pattern[i] + (shift if i < 20 else 0.0) + rng.normal(0.0, 4.0)
        temp.scale(t0 + j, (3.0 * i, 0.0), z)
        if temp.changed():
            fired.append(j)
    return fired


def test_the_change_test_sees_a_changed_field_only():
    """Tempering's change test: 100 loops (4 000 revisits) of a static field with 4 dB
    noise and a 6 dB shadowing pattern: at most 5 false alarms (its CUSUM's mean run
    between false alarms on fair coins is ~1 700 revisits: 2.4 expected; 2 here); the
    same field with 6 dB added to half the places: fires by that half's second pass (each
    pass adds ~4.8 nats of the 5 needed)."""
    rng = np.random.default_rng(7)
    temp = Tempering()
    false = len(_revisits(temp, rng, 100))
    assert false <= 5
    fired = _revisits(temp, rng, 2, shift=6.0, t0=4000.0)
    assert fired and fired[0] < 60 and temp.state()["changes"] == false + len(fired)
    assert temp.state()["cells"] < 40  # forgotten when it fired


def test_the_change_test_ignores_a_receiver_standing_in_correlated_fading(monkeypatch):
    """A receiver standing still for 10 minutes at one place (a reading a second) whose
    fading is an AR(1) with coefficient 0.6 a second (about a 2 s time constant, as the
    Kolakowski BLE log's): successive signs at one place count only CHANGE_GAP_S apart,
    so the correlated stretches fire nothing (seeds 0–4: none; counting every sign: 10–13
    firings); a moved field on a loop is still found (the test above)."""
    import gmfloc.radio.tempering as tempering_module

    def stand(seed):
        temp, rng, fired, e = Tempering(), np.random.default_rng(seed), 0, 0.0
        for j in range(600):
            e = 0.6 * e + rng.normal(0.0, 4.0 * 0.8)  # sd 4 dB: 0.8 = √(1 − 0.6²)
            temp.scale(float(j), (0.1 * math.sin(j), 0.0), 40.0 + e)
            fired += temp.changed()
        return fired

    assert [stand(s) for s in range(5)] == [0] * 5
    monkeypatch.setattr(tempering_module, "CHANGE_GAP_S", 0.0)
    assert min(stand(s) for s in range(5)) >= 5


# --- the model's features through the application -------------------------------------
def test_source_height_and_robot_heights_reach_the_model(monkeypatch):
    """--source-height (RadioSNR(source_height=…)) with a "z" per input: 3-D distances; a
    robot at the source's height gives the 2-D answer."""
    model = RadioSNR(source_height=2.0)
    from gmfloc.radio.tempering import radio_context

    assert not isinstance(radio_context([1.0, 2.0, 2.0]), np.ndarray)
    flat = Tracker("ekf", 1, model=RadioSNR(), warm_up=False, recovery=False)
    high = Tracker("ekf", 1, model=model, warm_up=False, recovery=False)
    for t in range(5):
        a = flat.step(float(t), 1.0 + t, 2.0, 40.0)
        b = high.step(float(t), 1.0 + t, 2.0, 40.0, z=2.0)
    np.testing.assert_allclose(a.mean, b.mean)


def test_a_logs_heights_reach_localize_track(tmp_path):
    """A log with a ``z`` column (a drone 40 m above the source, the stress suite's
    variant 7): ``localize_track`` takes the heights from the track and gives what the
    explicit ``z=`` gives (measured, EKF: final error 14.9 m with the heights ignored, 2.8 m
    with them; ``gmfloc radio localize`` of the log, GMF N = 1000: 21.9 → 4.6 m)."""
    from gmfloc.radio.logs import read_log
    from gmfloc.studies.stress import sim_variant, write_z_log

    d = sim_variant(7, "los", np.random.default_rng(1))
    tr = read_log(write_z_log(tmp_path / "drone.csv", d["track"], d["z"])).track("r1")
    assert tr.z is not None and np.all(tr.z == 40.0)
    opts = validate_setup(["ekf"], 1)["ekf"]
    run = {name: localize_track(t, "ekf", 1, None, d["prior"], RadioSNR(), opts, **kw)
           for name, t, kw in (("log", tr, {}), ("explicit", d["track"], {"z": d["z"]}),
                               ("flat", d["track"], {}))}
    np.testing.assert_allclose(run["log"]["mean"], run["explicit"]["mean"])
    err = {k: float(np.linalg.norm(v["mean"][-1] - tr.source_xy)) for k, v in run.items()}
    assert err["log"] < 0.5 * err["flat"], err


def test_estimate_slope_in_the_tracker():
    t = Tracker("gmf", 100, rng=1, warm_up=False, estimate_slope=True)
    est = t.step(0.0, 1.0, 2.0, 40.0)
    assert est.mean.shape == (2,) and t.filter.model.n == 3
    both = Tracker("gmf", 100, rng=1, warm_up=False, estimate_slope=True, estimate_offset=True,
                   offset_std=5.0)
    assert both.filter.model.n == 4 and both.filter.model.offset_index == 3
    mean, cov = both._with_offset(np.ones(2), 4.0 * np.eye(2))  # (x, y, a, b)
    np.testing.assert_allclose(mean, [1.0, 1.0, 0.0, 0.0])
    np.testing.assert_allclose(cov, np.diag([4.0, 4.0, 0.3**2, 5.0**2]))
    est = both.step(0.0, 1.0, 2.0, 40.0)
    assert est.mean.shape == (2,) and est.offset_db is not None


def _generic_run(shift_db: float, rows: int = 120) -> list:
    """The generic tracker over a simulated los walk with every reading shifted by
    ``shift_db`` (a receiver logging in another scale, e.g. dBm); the first two inputs
    have no reading."""
    log = simulate(load_scenario("los"), np.random.default_rng(4)).log
    tr = log.track(log.robots()[0])
    t = Tracker("gmf", 300, model="generic", rng=2, warm_up=False)
    out = []
    for k in range(rows):
        z = None if k < 2 else float(tr.snr[k]) + shift_db
        out.append(t.step(float(tr.t[k]), *tr.xy[k], z))
    return out


def test_the_generic_tracker_is_blind_to_the_readings_scale():
    """``model="generic"``: the offset's prior is centred on the first readings, so a log
    100 dB lower (dBm instead of an SNR) gives the same estimates; until the fifth reading
    (input 6 here) the tracker returns the position prior without starting the filter."""
    a, b = _generic_run(0.0), _generic_run(-100.0)
    assert all(e.n_components == 0 and e.k == 0 and e.offset_db is None for e in a[:6])
    assert a[6].k == 7 and a[6].offset_db is not None
    np.testing.assert_allclose(a[0].mean, a[5].mean)
    for x, y in zip(a[6:], b[6:], strict=True):
        np.testing.assert_allclose(x.mean, y.mean, atol=1e-6)
        assert abs((x.offset_db - y.offset_db) - 100.0) < 1e-6
    with pytest.raises(GmflocError, match="generic"):
        Tracker("gmf", 100, model="generik")


def test_the_tracker_warns_once_of_readings_in_another_scale():
    """After its first 30 readings the tracker compares their median with the model
    (:func:`gmfloc.radio.calibrate.scale_warning`): a dBm log against the default SNR
    model is named once, in ``warnings`` and the summary; the log as simulated is not,
    nor is the generic model's run on the dBm log."""
    log = simulate(load_scenario("los"), np.random.default_rng(4)).log
    tr = log.track(log.robots()[0])
    out = {}
    for name, shift, model in (("snr", 0.0, None), ("dbm", -100.0, None),
                               ("generic", -100.0, "generic")):
        t = Tracker("gmf", 100, model=model, rng=2, warm_up=False)
        seen = []
        for k in range(60):
            t.step(float(tr.t[k]), *tr.xy[k], float(tr.snr[k]) + shift)
            seen.append(len(t.warnings))
        out[name] = (seen, t.summary()["warnings"])
    assert out["snr"][1] == [] and out["generic"][1] == []
    seen, warnings = out["dbm"]
    assert seen.index(1) == 29 and seen[-1] == 1 and "--model generic" in warnings[0]


def test_a_tempering_fed_elsewhere_does_not_break_the_first_step():
    """A Tempering whose last reading was at this place and time (another run fed it):
    the first step of a new filter is not a merged row (there is no estimate to hold),
    it counts in full."""
    temp = Tempering()
    temp.scale(0.0, np.array([1.0, 2.0]), 30.0)
    t = Tracker("gmf", 100, rng=1, warm_up=False, tempering=temp)
    est = t.step(0.0, 1.0, 2.0, 30.0)
    assert est.measured and np.all(np.isfinite(est.mean))
