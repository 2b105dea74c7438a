"""gmfloc.radio.localize: the one prior rule, the one seeding rule, and the radio
application on the one run loop (gmfloc.filters.run)."""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from gmfloc.cli.main import main
from gmfloc.errors import GmflocError
from gmfloc.filters import filter_step, make_filter, run_filter
from gmfloc.models.radio import RadioSNR
from gmfloc.radio.localize import (
    DEFAULT_OPTIONS,
    PRIOR_STD_M,
    area_for,
    default_area,
    localize_track,
    position_prior,
    prior_for,
    summarize_localization,
    track_rng,
    validate_setup,
)
from gmfloc.radio.logs import RadioLog, Track, read_estimates, read_log, write_estimates
from gmfloc.radio.sim import load_scenario, simulate
from gmfloc.radio.tracking import Tracker

N = 120


@pytest.fixture(scope="module")
def log() -> RadioLog:
    return simulate(load_scenario("nlos"), np.random.default_rng(3)).log


@pytest.fixture(scope="module")
def track(log) -> Track:
    tr = log.track(log.robots()[0])
    K = 60
    return Track(tr.robot, tr.t[:K], tr.xy[:K], tr.snr[:K], tr.source_xy)


def test_position_prior_is_the_first_position_with_prior_std():
    mean, cov = position_prior([3.5, -2.0], 4.0)
    np.testing.assert_array_equal(mean, [3.5, -2.0])
    np.testing.assert_array_equal(cov, [[16.0, 0.0], [0.0, 16.0]])
    mean, cov = position_prior(np.array([1, 2]))  # ints become floats; default 30 m
    assert mean.dtype == float and PRIOR_STD_M == 30.0
    np.testing.assert_array_equal(cov, 900.0 * np.eye(2))


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), True, "3"])
def test_position_prior_refuses_a_bad_prior_std(bad):
    with pytest.raises(GmflocError, match="prior_std"):
        position_prior([0.0, 0.0], bad)


def test_position_prior_refuses_a_point_that_is_not_2d():
    with pytest.raises(GmflocError, match="first_xy"):
        position_prior([1.0, 2.0, 3.0])


def test_prior_for_uses_the_side_file_else_the_first_position(track):
    side = {"prior": {"mean": [1.0, 2.0], "cov": [[4.0, 0.5], [0.5, 9.0]]}}
    log = RadioLog(track.t, [track.robot] * len(track), track.xy, track.snr, side)
    mean, cov = prior_for(log, track, 1.0)
    np.testing.assert_array_equal(mean, [1.0, 2.0])
    np.testing.assert_array_equal(cov, [[4.0, 0.5], [0.5, 9.0]])
    bare = RadioLog(track.t, [track.robot] * len(track), track.xy, track.snr, {})
    for got, want in zip(prior_for(bare, track, 7.0), position_prior(track.xy[0], 7.0),
                         strict=True):
        np.testing.assert_array_equal(got, want)


def test_track_rng_depends_on_the_seed_and_names_only():
    a = track_rng(5, "r1", "gmf").random(4)
    np.testing.assert_array_equal(a, track_rng(5, "r1", "gmf").random(4))
    assert not np.array_equal(a, track_rng(5, "r1", "pf").random(4))
    assert not np.array_equal(a, track_rng(6, "r1", "gmf").random(4))
    # the rule of `gmfloc radio localize`: default_rng([seed, crc32(robot)])
    np.testing.assert_array_equal(
        track_rng(5, "r1").random(4),
        np.random.default_rng([5, zlib.crc32(b"r1")]).random(4),
    )


def test_validate_setup_resolves_the_radio_presets():
    opts = validate_setup(["gmf", "ekf"], 10, {"gmf": {"resample": "always"}})
    assert opts["gmf"] == {**DEFAULT_OPTIONS["gmf"], "resample": "always"}
    assert opts["ekf"] == {}
    for bad, msg in [
        ((["gmf", "gmf"], 10), "duplicate"),
        (([], 10), "at least one"),
        ((["nope"], 10), "unknown filter"),
        ((["gmf"], 1), "at least 2"),
        ((["gmf"], 0), "positive integer"),
        ((["gmf"], 10, {"pf": {}}), "not among"),
        ((["gmf"], 10, {"gmf": {"zzz": 1}}), "unknown option"),
    ]:
        with pytest.raises(GmflocError, match=msg):
            validate_setup(*bad)


def test_run_filter_is_filter_step_in_a_loop(track):
    """run_filter = initialise + filter_step per row: the same numbers step by step."""
    model = RadioSNR()
    prior = position_prior(track.xy[0])
    steps = [(None if np.isnan(z) else z, p) for z, p in zip(track.snr, track.xy, strict=True)]
    run = run_filter(make_filter("gmf", model, N, track_rng(1, "x"), **DEFAULT_OPTIONS["gmf"]),
                     steps, prior=prior, capture=[3, 60])
    filt = make_filter("gmf", model, N, track_rng(1, "x"), **DEFAULT_OPTIONS["gmf"])
    filt.initialize(*prior)
    for k, (z, p) in enumerate(steps, start=1):
        s = filter_step(filt, k, z, p)
        assert s.k == k and s.measured == (z is not None) and s.seconds >= 0
        np.testing.assert_array_equal(s.mean, run.mean[k - 1])
        np.testing.assert_array_equal(s.cov, run.cov[k - 1])
        assert s.n_components == run.n_components[k - 1]
    assert sorted(run.beliefs) == [3, 60]
    np.testing.assert_array_equal(run.beliefs[60].means, filt.belief.means)
    np.testing.assert_array_equal(run.measured, ~np.isnan(track.snr))
    assert run.seconds.shape == (len(track),)


def test_filter_step_without_estimate_and_with_a_clock(track):
    filt = make_filter("ekf", RadioSNR())
    filt.initialize(*position_prior(track.xy[0]))
    ticks = iter([1.0, 3.5])
    s = filter_step(filt, 1, 40.0, track.xy[0], estimate=False, clock=lambda: next(ticks))
    assert s.mean is None and s.cov is None and s.seconds == 2.5 and s.measured


@pytest.mark.parametrize("name", ["gmf", "pf", "ekf"])
def test_tracker_and_localize_track_share_the_step(track, name):
    """Same rows, prior and seed: bit-identical estimates from the online tracker."""
    opts = validate_setup([name], N)[name]
    area = default_area(track.xy)
    ref = localize_track(track, name, N, track_rng(2, name), position_prior(track.xy[0], 12.0),
                         None, opts, area=area)
    tracker = Tracker(name, N, rng=track_rng(2, name), prior_std=12.0, warm_up=False, area=area)
    for k in range(len(track)):
        z = None if np.isnan(track.snr[k]) else float(track.snr[k])
        est = tracker.step(float(track.t[k]), *track.xy[k], z)
        np.testing.assert_array_equal(est.mean, ref["mean"][k])
        np.testing.assert_array_equal(est.cov, ref["cov"][k])
        assert est.n_components == ref["n_components"][k]


def test_summarize_localization_counts_and_errors(track):
    res = localize_track(track, "ekf", 1, None, position_prior(track.xy[0]))
    s = summarize_localization(res)
    assert s["steps"] == len(track) and s["readings"] == track.n_readings
    assert s["mean_error_m"] == pytest.approx(float(np.mean(res["error"])))
    assert s["final_error_m"] == pytest.approx(float(res["error"][-1]))
    assert s["final_estimate"] == [float(v) for v in res["mean"][-1]]


def test_write_estimates_is_the_localize_command_s_file(tmp_path, capsys):
    """The CLI's estimates.csv, byte for byte (but for the timing column), from
    localize_track with track_rng(seed, robot), prior_for and area_for."""
    run = tmp_path / "run.csv"
    assert main(["radio", "simulate", "--scenario", "los", "--seed", "2", "--out",
                 str(run)]) == 0
    assert main(["radio", "localize", str(run), "--filter", "pf", "--particles", "50",
                 "--seed", "4", "--out", str(tmp_path / "loc")]) == 0
    capsys.readouterr()
    log = read_log(run)
    opts = validate_setup(["pf"], 50)["pf"]
    results = []
    for robot in log.robots():
        tr = log.track(robot)
        results.append((tr, localize_track(tr, "pf", 50, track_rng(4, robot),
                                           prior_for(log, tr), None, opts,
                                           area=area_for(log, tr))))
    path = write_estimates(tmp_path / "mine.csv", results)

    def untimed(p):
        lines = p.read_text(encoding="utf-8").splitlines()
        col = lines[0].split(",").index("iteration_time_s")
        return [",".join(c for j, c in enumerate(line.split(",")) if j != col) for line in lines]

    assert untimed(path) == untimed(tmp_path / "loc" / "estimates.csv")
    back = read_estimates(path)
    assert list(back) == log.robots()
    tr, res = results[0]
    got = back[tr.robot]
    np.testing.assert_array_equal(got["t"], tr.t)
    np.testing.assert_array_equal(got["xy"], tr.xy)
    np.testing.assert_allclose(got["mean"], res["mean"], rtol=1e-5)
    np.testing.assert_allclose(got["cov"], res["cov"], rtol=1e-5, atol=1e-9)
    np.testing.assert_array_equal(got["n_components"], res["n_components"])
    np.testing.assert_allclose(got["error_m"], res["error"], rtol=1e-5)


def test_the_summary_gives_the_median_iteration_time_and_its_iqr():
    """One slow first step (compilation, a cold cache) must not be the reported speed."""
    from gmfloc.radio.localize import summarize_localization

    K = 5
    res = {"error": np.ones(K), "measured": np.ones(K, dtype=bool), "r_scale": np.ones(K),
           "iter_s": np.array([2.0, 0.001, 0.002, 0.003, 0.004]), "mean": np.zeros((K, 2)),
           "n_components": np.ones(K)}
    s = summarize_localization(res)
    assert s["iteration_time_s"] == pytest.approx(0.003)
    assert s["iteration_time_iqr_s"] == pytest.approx(0.004 - 0.002)
