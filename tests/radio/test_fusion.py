"""Several robots, several sources: multi-source logs, joint and decentralised fusion."""

from __future__ import annotations

import io
import json
import sys

import numpy as np
import pytest

from gmfloc.errors import GmflocError
from gmfloc.filters import available_filters, make_filter
from gmfloc.models.radio import RadioContext, RadioSNR
from gmfloc.radio.fusion import (
    JointFilter,
    Reading,
    fuse_arrivals,
    localize_joint,
    rows_of_steps,
)
from gmfloc.radio.guard import Guard, default_area
from gmfloc.radio.localize import localize_track, prior_for, track_rng
from gmfloc.radio.logs import LogFormatError, RadioLog, read_estimates, read_log, write_log
from gmfloc.radio.multi_tracking import MultiTracker
from gmfloc.radio.sim import Scenario, load_scenario, simulate
from gmfloc.radio.sim.link import Link
from support import run_cli

PRIOR = (np.array([30.0, 17.0]), np.diag([16.0**2, 17.0**2]))


@pytest.fixture(scope="module")
def sim():
    return simulate("los", np.random.default_rng(11), every_source=True)


def _short(log: RadioLog, k: int) -> RadioLog:
    sel = log.t < k
    return RadioLog(log.t[sel], log.robot[sel], log.xy[sel], log.snr[sel], log.meta,
                    source=log.source[sel])


# --- logs -----------------------------------------------------------------------------
def test_the_source_column_round_trips_and_picks_the_tracks(sim, tmp_path):
    log = _short(sim.log, 20)
    meta = {**log.meta, "priors": {"s2": {"mean": [1.0, 2.0], "cov": [[4.0, 0.0], [0.0, 9.0]]}}}
    log = RadioLog(log.t, log.robot, log.xy, log.snr, meta, source=log.source)
    write_log(tmp_path / "run.csv", log)
    assert (tmp_path / "run.csv").read_text().splitlines()[0] == "t,robot,source,x,y,snr"
    back = read_log(tmp_path / "run.csv")
    assert list(back.source) == list(log.source) and back.source_ids() == ["s1", "s2"]
    np.testing.assert_array_equal(back.snr, log.snr)
    # one robot's track: its assigned source by default, any other by name
    assert back.track("r2").source == "s2" and len(back.track("r2")) == 20
    np.testing.assert_array_equal(back.track("r2", "s1").source_xy, [27.5, 18.0])
    assert [t.robot for t in back.tracks_of("s1")] == ["r1", "r2"]
    m, _ = prior_for(back, back.track("r1", "s2"))
    np.testing.assert_array_equal(m, [1.0, 2.0])  # the source's own prior
    m, _ = prior_for(back, back.track("r1", "s1"))
    np.testing.assert_array_equal(m, back.track("r1", "s1").xy[0])  # no "prior": p_1


@pytest.mark.parametrize("text, needle", [
    ("t,robot,source,x,y,snr\n0,r1,s1,1,2,30\n0,r1,1,2,30\n", ":3: expected 6 columns"),
    ("t,robot,source,x,y,snr\n0,r1,=s1,1,2,30\n", ":2: source: source id '=s1' begins"),
    ("t,robot,source,x,y,snr\n0,r1, ,1,2,30\n", ":2: source: empty source id"),
    ("t,robot,source,x,y,z,snr\n0,r1,s1,1,2,3,30\n1,r1,s1,1,2,x,30\n", ":3: z is not a number"),
])
def test_bad_source_rows_are_refused_with_their_line(tmp_path, text, needle):
    (tmp_path / "a.csv").write_text(text)
    with pytest.raises(LogFormatError, match=needle):
        read_log(tmp_path / "a.csv")


def test_a_bad_per_source_prior_is_refused(tmp_path):
    (tmp_path / "a.csv").write_text("t,robot,source,x,y,snr\n0,r1,s1,1,2,30\n")
    (tmp_path / "a.json").write_text(json.dumps(
        {"priors": {"s1": {"mean": [0, 0], "cov": [[1, 2], [2, 1]]}}}))
    with pytest.raises(LogFormatError, match=r"'priors': source 's1'.*positive definite"):
        read_log(tmp_path / "a.csv")


# --- simulator ----------------------------------------------------------------------------
def test_every_source_keeps_the_assigned_rows_and_adds_the_others(sim):
    plain = simulate("los", np.random.default_rng(11))
    for r in ("r1", "r2"):
        a, b = plain.log.track(r), sim.log.track(r)
        np.testing.assert_array_equal(a.snr, b.snr)
        np.testing.assert_array_equal(a.xy, b.xy)
    assert len(sim.log) == 2 * len(plain.log)
    other = sim.log.track("r1", "s2")
    np.testing.assert_array_equal(other.xy, sim.log.track("r1").xy)  # one robot, one path
    assert not np.array_equal(other.snr, sim.log.track("r1").snr, equal_nan=True)


def test_a_source_s_transmit_power_shifts_its_readings():
    d = load_scenario("los").to_dict()
    d["sources"][1]["tx_power_db"] = 12.0
    sc = Scenario.from_dict(d)
    assert sc.tx_power_db == {"s2": 12.0} and Scenario.from_dict(sc.to_dict()).tx_power_db
    base = simulate("los", np.random.default_rng(4), every_source=True).log
    loud = simulate(sc, np.random.default_rng(4), every_source=True).log
    for r in ("r1", "r2"):
        gain = np.nanmean(loud.track(r, "s2").snr) - np.nanmean(base.track(r, "s2").snr)
        assert 10.0 < gain < 14.0
        np.testing.assert_array_equal(loud.track(r, "s1").snr, base.track(r, "s1").snr)
    d["sources"][1]["tx_power_db"] = "loud"
    with pytest.raises(GmflocError, match=r"sources\[1\].tx_power_db"):
        Scenario.from_dict(d)


def test_the_link_drops_and_delays_as_asked():
    t = np.arange(20_000.0)
    a = Link(0.2, 5.0).arrivals(t, np.random.default_rng(1))
    lost = np.isnan(a)
    assert abs(lost.mean() - 0.2) < 0.01
    d = a[~lost] - t[~lost]
    assert d.min() >= 0 and d.max() <= 5.0 and abs(d.mean() - 2.5) < 0.05
    np.testing.assert_array_equal(a, Link(0.2, 5.0).arrivals(t, np.random.default_rng(1)))
    with pytest.raises(GmflocError, match="link drop"):
        Link(1.5, 0.0)


# --- joint fusion ------------------------------------------------------------------------
def test_one_track_gives_localize_track_s_estimates(sim):
    tr = _short(sim.log, 60).track("r1")
    a = localize_joint([tr], "gmf", 200, np.random.default_rng(3), PRIOR)
    b = localize_track(tr, "gmf", 200, np.random.default_rng(3), PRIOR)
    np.testing.assert_array_equal(a["mean"], b["mean"])
    np.testing.assert_array_equal(a["t"], tr.t)


def test_one_prediction_then_the_step_s_readings_one_after_the_other(sim):
    tracks = _short(sim.log, 15).tracks_of("s1")
    box = default_area(np.concatenate([t.xy for t in tracks]))
    res = localize_joint(tracks, "ekf", 1, None, PRIOR, area=box, recovery=False,
                         tempering=False)
    assert list(res["readings"]) == [2] * 15
    # the same by hand: predict once per second, then r1's and r2's updates
    filt = make_filter("ekf", RadioSNR(), n_particles=1, rng=None)
    lo, hi = box[:2], box[2:]
    filt.set_bounds(lo, hi)
    filt.initialize(*PRIOR)
    for k in range(15):
        filt.predict(k + 1)
        for tr in tracks:  # r1, r2: the robots' order
            filt.update(k + 1, np.array([tr.snr[k]]), RadioContext(tr.xy[k], 1.0))
        np.testing.assert_allclose(res["mean"][k], filt.estimate()[0], rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", available_filters())
def test_every_filter_of_the_registry_fuses(sim, name):
    tracks = _short(sim.log, 40).tracks_of("s2")
    res = localize_joint(tracks, name, 200, np.random.default_rng(1), PRIOR)
    assert res["mean"].shape == (40, 2) and np.all(np.isfinite(res["mean"]))
    assert res["readings"].sum() == sum(t.n_readings for t in tracks) and res["late"] == 0
    assert res["error"][-1] < 15.0


def _joint(latency: float) -> JointFilter:
    filt = make_filter("pf", RadioSNR(), n_particles=300, rng=np.random.default_rng(5))
    j = JointFilter(Guard(filt, np.array([0.0, 0.0, 60.0, 40.0])), latency_s=latency)
    j.start(PRIOR, np.zeros(2))
    return j


def test_readings_late_within_the_window_are_applied_in_their_place(sim):
    rows = [Reading(float(t), r, xy, float(s)) for tr in _short(sim.log, 30).tracks_of("s1")
            for t, r, xy, s in zip(tr.t, [tr.robot] * len(tr), tr.xy, tr.snr, strict=True)
            if np.isfinite(s)]
    rows.sort(key=lambda r: (r.t, r.robot))
    ordered = _joint(3.0)
    for r in rows:
        ordered.push(r)
        ordered.advance(r.t)
    ordered.flush()
    # r2's readings arrive 2.5 s late: still within the 3 s window
    shuffled = _joint(3.0)
    events = sorted(rows, key=lambda r: r.t + (2.5 if r.robot == "r2" else 0.0))
    for r in events:
        shuffled.push(r)
        shuffled.advance(r.t + (2.5 if r.robot == "r2" else 0.0))
    shuffled.flush()
    assert shuffled.late == 0 and shuffled.k == ordered.k == 30
    np.testing.assert_array_equal(shuffled.last.mean, ordered.last.mean)
    # with a 1 s window the same arrivals are late: applied with the next step, counted
    tight = _joint(1.0)
    for r in events:
        tight.push(r)
        tight.advance(r.t + (2.5 if r.robot == "r2" else 0.0))
    tight.flush()
    assert tight.late > 20 and tight.applied == len(rows) == tight.received
    assert tight.state()["pending"] == 0


def test_two_robots_with_the_same_readings_hold_the_same_belief(sim):
    tracks = _short(sim.log, 40).tracks_of("s1")
    last = np.array([60.0])  # after every step (and the window) has passed
    joint = localize_joint(tracks, "gmf", 200, np.random.default_rng(2), PRIOR)
    outs = []
    for delays in (0.0, 4.0):  # the link delays r2's rows by up to 0 s and up to 4 s
        arr = [tracks[0].t, Link(0.0, delays).arrivals(tracks[1].t, np.random.default_rng(9))]
        outs.append(fuse_arrivals(tracks, arr, last, "gmf", 200, np.random.default_rng(2),
                                  PRIOR, latency_s=4.0))
    for o in outs:
        assert o["late"] == 0 and o["dropped"] == 0
        np.testing.assert_array_equal(o["mean"][0], joint["mean"][-1])
    # a perfect link at latency 0: the joint estimate at every one of its rows
    on = fuse_arrivals(tracks, [t.t for t in tracks], tracks[0].t, "gmf", 200,
                       np.random.default_rng(2), PRIOR)
    np.testing.assert_array_equal(on["mean"], joint["mean"])
    np.testing.assert_array_equal(on["cov"], joint["cov"])  # the covariance read with it
    np.testing.assert_array_equal(rows_of_steps(joint["t"], [-1.0, 0.0, 0.5, 39.0]),
                                  [-1, 0, 0, 39])


def test_drop_outs_degrade_the_belief_gracefully(sim):
    tracks = sim.log.tracks_of("s2")
    box = np.array([0.0, 0.0, 60.0, 40.0])
    errs = []
    for drop in (0.0, 0.5, 1.0):
        arr = [tracks[0].t, Link(drop, 0.0).arrivals(tracks[1].t, np.random.default_rng(1))]
        o = fuse_arrivals(tracks, arr, tracks[0].t, "pf", 500, np.random.default_rng(4), PRIOR,
                          area=box)
        assert o["dropped"] == round(drop * 300, -1) or 0 < o["dropped"] < 300
        errs.append(float(np.mean(o["error"])))
    assert all(np.isfinite(errs)) and errs[-1] < 12.0
    alone = localize_track(tracks[0], "pf", 500, np.random.default_rng(4), PRIOR, area=box)
    assert abs(errs[-1] - float(np.mean(alone["error"]))) < 1e-9  # nothing arrived: alone


def test_the_multi_tracker_gives_the_log_s_fusion(sim):
    log = _short(sim.log, 25)
    box = default_area(log.xy)
    mt = MultiTracker("pf", 200, seed=4, prior=PRIOR, area=box, latency_s=0.0)
    out = []
    for i in range(len(log)):
        s = log.snr[i]
        out += mt.step(log.t[i], log.xy[i, 0], log.xy[i, 1], None if np.isnan(s) else s,
                       robot=log.robot[i], source=log.source[i])
    out += mt.flush()
    for sid in ("s1", "s2"):
        j = localize_joint(log.tracks_of(sid), "pf", 200, track_rng(4, "source", sid), PRIOR,
                           area=box)
        got = np.array([o["estimate"] for o in out if o["source"] == sid])
        np.testing.assert_array_equal(got, j["mean"])
    with pytest.raises(GmflocError, match="time going backwards for robot 'r1'"):
        mt.step(0.0, 1.0, 1.0, 30.0, robot="r1", source="s1")
    with pytest.raises(GmflocError, match="source: expected a string"):
        mt.step(30.0, 1.0, 1.0, 30.0, robot="r1", source=3)
    assert mt.summary()["rejected"] == 2


# --- the commands ----------------------------------------------------------------------
def test_localize_fuse_and_simulate_every_source(tmp_path):
    log = tmp_path / "run.csv"
    rc, out, err = run_cli(["radio", "simulate", "--scenario", "los", "--seed", "2",
                            "--every-source", "--out", log])
    assert rc == 0, err
    rc, out, err = run_cli(["radio", "localize", log, "--fuse", "--filter", "pf",
                            "--particles", "100", "--out", tmp_path / "o", "--json"])
    assert rc == 0, err
    assert json.loads(out)["warnings"] == [] and "warning" not in err
    s = json.loads(out)["sources"]
    assert set(s) == {"s1", "s2"} and s["s1"]["robots"] == ["r1", "r2"]
    assert s["s1"]["steps"] == 300 and s["s1"]["max_readings_per_step"] == 2
    assert s["s1"]["mean_error_m"] < 10.0 and s["s2"]["late"] == 0
    est = read_estimates(tmp_path / "o" / "estimates.csv")
    assert set(est) == {("s1", "r1"), ("s1", "r2"), ("s2", "r1"), ("s2", "r2")}
    np.testing.assert_array_equal(est[("s1", "r1")]["mean"], est[("s1", "r2")]["mean"])
    rc, out, err = run_cli(["radio", "localize", log, "--filter", "pf", "--particles", "100",
                            "--out", tmp_path / "p", "--json"])  # default: robot r its source
    assert rc == 0 and set(json.loads(out)["robots"]) == {"r1", "r2"}
    # the same log in dBm: the fusion warns of it too, per robot
    rows = log.read_text().splitlines()
    i = rows[0].split(",").index("snr")
    low = [rows[0]] + [",".join(c[:i] + ([repr(float(c[i]) - 100.0)] if c[i] else [""])
                                 + c[i + 1:]) for c in (r.split(",") for r in rows[1:])]
    (tmp_path / "low.csv").write_text("\n".join(low) + "\n")
    side = json.loads(log.with_suffix(".json").read_text())
    side.pop("csv_sha256", None)
    (tmp_path / "low.json").write_text(json.dumps(side))
    rc, out, err = run_cli(["radio", "localize", tmp_path / "low.csv", "--fuse", "--filter",
                            "pf", "--particles", "100", "--out", tmp_path / "q", "--json"])
    assert rc == 0 and [w[:9] for w in json.loads(out)["warnings"]] == ["robot 'r1", "robot 'r2"]
    assert err.count("gmfloc: warning:") == 2


def test_track_takes_robot_and_source_fields(monkeypatch, sim):
    log = _short(sim.log, 6)
    lines = [json.dumps({"t": float(log.t[i]), "x": float(log.xy[i, 0]),
                         "y": float(log.xy[i, 1]), "snr": float(log.snr[i]),
                         "robot": str(log.robot[i]), "source": str(log.source[i])})
             for i in range(len(log))] + ['{"t": 2, "x": 0, "y": 0, "robot": "r1"}']
    data = ("\n".join(lines) + "\n").encode()
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(data), encoding="utf-8"))
    rc, out, err = run_cli(["radio", "track", "--filter", "pf", "--particles", "50",
                            "--latency", "1"])
    assert rc == 0
    rows = [json.loads(x) for x in out.splitlines()]
    steps = [r for r in rows if "summary" not in r]
    assert [r["source"] for r in steps] == ["s1", "s2"] * 6
    assert all(r["readings"] == 2 and r["robots"] == ["r1", "r2"] for r in steps)
    assert "time going backwards for robot 'r1'" in err
    summary = rows[-1]["summary"]
    assert summary["rejected"] == 1 and summary["sources"]["s1"]["applied"] == 12


def test_bench_fusion_modes_run_and_report_per_source(tmp_path):
    from gmfloc.studies.radio import run_radio_bench

    reports = {}
    for mode in ("joint", "decentralised"):
        reports[mode], _ = run_radio_bench(["los"], ["pf"], n_particles=100, n_runs=1,
                                           workers=1, progress=False, fusion=mode,
                                           link_drop=0.2, link_delay=3.0)
    j = reports["joint"]["scenarios"]["los"]
    d = reports["decentralised"]["scenarios"]["los"]
    assert [p["robot"] for p in j["pairs"]] == ["s1", "s2"]
    assert [p["robot"] for p in d["pairs"]] == ["r1/s1", "r2/s1", "r1/s2", "r2/s2"]
    for r in (j, d):
        assert set(r["source_mean_error_m"]["pf"]) == {"s1", "s2"}
        assert r["filters"]["pf"]["mean_error_m"] < 10.0 and r["late_readings"] == {"pf": 0}
        assert 0.0 <= r["filters"]["pf"]["coverage95"] <= 1.0  # honest uncertainty, too
        assert r["filters"]["pf"]["mean_nees"] > 0.0
    assert reports["decentralised"]["config"]["fusion"] == {
        "mode": "decentralised", "link_drop": 0.2, "link_delay": 3.0}
    rc, _, err = run_cli(["radio", "bench", "--fusion", "decentralised", "--link-drop", "2",
                          "--out", tmp_path / "b", "--runs", "1"])
    assert rc == 2 and "link drop" in err
