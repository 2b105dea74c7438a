"""The closed-loop search: the sensor, one loop, the summary, ``gmfloc radio search``,
and the online waypoint of ``gmfloc radio track --map``."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from tests.support import run_cli

from gmfloc.errors import GmflocError
from gmfloc.models.radio import RadioSNR
from gmfloc.models.walls import WithWalls
from gmfloc.radio.sim import load_scenario
from gmfloc.radio.tracking import Tracker
from gmfloc.studies.montecarlo import run_seed
from gmfloc.studies.search import (
    POLICY_METRICS,
    RadioSensor,
    closed_loop,
    search_model,
    summarize_policy,
)


@pytest.fixture(scope="module")
def los():
    return load_scenario("los")


def test_sensor_is_the_simulators_propagation(los):
    """No shadowing or fading: the reading is round(SNR_1m − 10 n log10 d − walls); with
    shadowing, a robot standing still sees one constant shadowing value."""
    quiet = dataclasses.replace(los, propagation=dataclasses.replace(
        los.propagation, shadowing_db=0.0, fading=False))
    src = np.array(los.sources["s1"])
    sensor = RadioSensor(quiet, src, np.random.default_rng(0))
    for p in ((29.0, 3.0), (27.5, 10.0), (20.0, 18.0)):
        d = np.hypot(*(np.array(p) - src))
        walls = los.floorplan.wall_losses(np.array([p]), src)[0]
        want = np.rint(60.0 - 22.0 * np.log10(d) - walls)
        assert sensor.read(np.array(p), 0.0) == want
    still = dataclasses.replace(los, propagation=dataclasses.replace(los.propagation,
                                                                     fading=False))
    sensor = RadioSensor(still, src, np.random.default_rng(1))
    readings = {sensor.read(np.array([29.0, 8.0]), 5.0) for _ in range(20)}
    assert len(readings) == 1
    moving = [sensor.read(np.array([29.0, 8.0]), 5.0 + 30.0 * k) for k in range(1, 30)]
    assert np.std(moving) > 2.0  # ≈ 4 dB once the robot has moved 10 correlation lengths


def test_closed_loop_runs_and_is_reproducible(los):
    kw = dict(n_particles=100, settings={"max_time_s": 12.0, "replan_s": 4.0})
    a = closed_loop(los, "info", run_seed(3, 0), **kw)
    b = closed_loop(los, "info", run_seed(3, 0), **kw)
    assert a["sources"] == b["sources"] and a["robots"] == b["robots"]
    assert a["end_s"] == 12.0 and set(a["sources"]) == {"s1", "s2"}
    for r in a["robots"].values():
        assert r["steps"] == 13 and 0 < r["path_length_m"] <= 12.0 + 1e-9
    # decisions at t = 0, then every 4 s or at a waypoint, two robots each
    assert len(a["decision_ms"]) >= 2 * 4
    e = closed_loop(los, "explore", run_seed(3, 0), capture=True, **kw)
    assert e["capture"]["tracks"]["r1"].shape == (13, 2)
    steps = np.hypot(*np.diff(e["capture"]["tracks"]["r1"], axis=0).T)
    assert steps.max() <= 1.0 + 1e-9  # the speed limit, 1 m per 1 Hz reading
    assert [f["time"] for f in e["capture"]["frames"]] == [0.0, 10.0]


def test_the_stop_rule_ends_a_robots_search(los):
    """With a huge found area every source is found after the hold: the run stops there."""
    out = closed_loop(los, "greedy", run_seed(1, 0), n_particles=100,
                      settings={"found_area_m2": 1e6, "hold_s": 3.0}, n_robots=1)
    assert out["end_s"] == 3.0 and list(out["robots"]) == ["r1"]
    assert out["sources"]["s1"]["found_s"] == 3.0
    with pytest.raises(GmflocError, match="robots: expected 1 to 2"):
        closed_loop(los, "greedy", run_seed(1, 0), n_particles=100, n_robots=3)
    with pytest.raises(GmflocError, match="unknown"):
        closed_loop(los, "greedy", run_seed(1, 0), settings={"max_time": 3})


def test_closed_loop_with_shared_readings(los):
    """``fuse``: every robot reads every source into one belief per source; one robot alone
    searches both sources in turn; the same seed gives the same run; a robot whose source
    is found moves on to the next one."""
    kw = dict(n_particles=100, settings={"max_time_s": 12.0, "replan_s": 4.0}, fuse=True)
    a = closed_loop(los, "info", run_seed(3, 0), **kw)
    b = closed_loop(los, "info", run_seed(3, 0), **kw)
    assert a["sources"] == b["sources"] and a["robots"] == b["robots"]
    assert set(a["sources"]) == {"s1", "s2"} and a["end_s"] == 12.0
    solo = closed_loop(los, "greedy", run_seed(1, 0), n_particles=100, n_robots=1, fuse=True,
                       settings={"found_area_m2": 1e6, "hold_s": 3.0})
    assert set(solo["sources"]) == {"s1", "s2"} and list(solo["robots"]) == ["r1"]
    assert solo["sources"]["s1"]["found_s"] == 3.0 and solo["sources"]["s2"]["found_s"] == 3.0
    assert solo["end_s"] == 3.0
    # without fuse the assigned pair's readings are the same stream: a robot's own source
    # gets a different belief once the other robot's readings join it
    ind = closed_loop(los, "explore", run_seed(3, 0), n_particles=100,
                      settings={"max_time_s": 12.0})
    fus = closed_loop(los, "explore", run_seed(3, 0), n_particles=100, fuse=True,
                      settings={"max_time_s": 12.0})
    assert ind["robots"] == fus["robots"]  # the same tours (explore ignores the belief)
    assert ind["sources"]["s1"]["estimate"] != fus["sources"]["s1"]["estimate"]


def test_search_model_keeps_the_users_parameters():
    assert search_model().q_var == 0.05
    assert search_model({"q_var": 0.5, "R_min": 9.0}).params["R_min"] == 9.0


def test_search_model_with_the_maps_walls(los):
    m = search_model({"walls": True, "R_min": 9.0, "unmapped_prob": 0.1}, los.floorplan)
    assert isinstance(m, WithWalls) and m.walls is los.floorplan
    assert m.q_var == 0.05 and m.params["R_min"] == 9.0 and m.unmapped_prob == 0.1
    assert type(search_model({"walls": False}, los.floorplan)) is RadioSNR
    with pytest.raises(GmflocError, match="walls: expected true or false"):
        search_model({"walls": "yes"}, los.floorplan)
    with pytest.raises(GmflocError, match="needs the scenario's floor plan"):
        search_model({"walls": True})


def test_summary_metrics(los):
    s1, s2 = los.sources["s1"], los.sources["s2"]

    def run(t1, e1, t2, e2, dec):
        return {"sources": {"s1": {"found_s": t1, "estimate": [s1[0] + e1, s1[1]]},
                            "s2": {"found_s": t2, "estimate": [s2[0], s2[1] + e2]}},
                "robots": {"r1": {"path_length_m": 10.0}, "r2": {"path_length_m": 30.0}},
                "decision_ms": dec}

    runs = [run(50.0, 0.5, 100.0, 1.0, [10.0, 20.0]),
            run(70.0, 1.5, None, 4.0, [30.0]),           # s2 never found
            run(30.0, 0.1, 90.0, 5.0, [])]               # s2 declared 5 m off: a false find
    m = summarize_policy(runs, los)
    assert set(POLICY_METRICS) <= set(m)
    assert m["success_rate"] == pytest.approx(1 / 3)
    assert m["median_time_to_find_s"] == 70.0           # 30, 50, 70, 100, inf, inf
    assert m["p90_time_to_find_s"] is None               # on the unfound
    assert m["final_error_m"] == pytest.approx(1.25)     # median of .1 .5 1 1.5 4 5
    assert m["path_length_m"] == 20.0 and m["decision_time_ms"] == 20.0
    assert m["false_find_rate"] == pytest.approx(1 / 6)


def test_search_command_writes_the_report(tmp_path):
    out = tmp_path / "s"
    rc, stdout, err = run_cli(["radio", "search", "--scenario", "los", "--policy",
                               "info,explore", "--robots", "2", "--runs", "2", "--particles",
                               "100", "--max-time", "12", "--workers", "1", "--out", out,
                               "--json", "--no-progress"])
    assert rc == 0, err
    rep = json.loads(stdout)
    pol = rep["scenarios"]["los"]["policies"]
    assert set(pol) == {"info", "explore"}
    for p in pol.values():
        assert set(POLICY_METRICS) <= set(p)
        assert 0.0 <= p["success_rate"] <= 1.0 and p["decision_time_ms"] > 0
    assert rep["config"]["robots"] == 2 and rep["config"]["settings"]["max_time_s"] == 12.0
    for name in ("results.json", "table.md", "los_paths.png", "los_time_to_find.png",
                 "los_search.gif"):
        assert (out / name).stat().st_size > 0
    assert not (out / ".runs").exists()
    assert (out / "los_search.gif").read_bytes()[:6] == b"GIF89a"


def test_search_command_walls(tmp_path):
    out = tmp_path / "w"
    rc, stdout, err = run_cli(["radio", "search", "--scenario", "nlos", "--policy", "info",
                               "--runs", "1", "--particles", "100", "--max-time", "8",
                               "--walls", "--workers", "1", "--out", out, "--json",
                               "--no-progress"])
    assert rc == 0, err
    rep = json.loads(stdout)
    assert rep["config"]["model_params"] == {"walls": True} and rep["config"]["fuse"] is False
    assert rep["config"]["model"]["walls"]["n_walls"] == 98
    assert rep["scenarios"]["nlos"]["policies"]["info"]["decision_time_ms"] > 0


@pytest.mark.parametrize("args, message", [
    (["--policy", "info,bogus"], "unknown policy 'bogus'"),
    (["--robots", "3"], "robots: expected 1 to 2"),
    (["--found-area", "0"], "--found-area: expected a positive number"),
    (["--scenario", "nosuch"], "unknown scenario"),
])
def test_search_command_bad_input(tmp_path, args, message):
    out = tmp_path / "bad"
    rc, _, err = run_cli(["radio", "search", "--runs", "1", "--particles", "50", "--max-time",
                          "3", "--workers", "1", "--out", out, "--no-progress", *args])
    assert rc == 2 and message in err and err.count("\n") == 1
    assert not out.exists()


def test_tracker_next_waypoint(los):
    tr = Tracker("pf", 300, rng=1, prior=(los.prior_mean(), los.prior_cov()))
    with pytest.raises(GmflocError, match="no input yet"):
        tr.next_waypoint(map=los)
    tr.step(0.0, 29.0, 3.0, 35.0)
    w = tr.next_waypoint(map=los, policy="info")
    planner = tr.planner
    assert w.shape == (2,) and np.all(np.isfinite(w))
    assert np.hypot(*(w - (29.0, 3.0))) <= 30.0 + 1.0  # within the travel horizon
    assert tr.next_waypoint(map=los, policy="info") is not None and tr.planner is planner
    g = tr.next_waypoint(map=los, policy="greedy")
    grid = tr.planner.grid
    want = grid.centres([grid.cell_of(tr.last.mean, reachable_from=grid.cell_of((29.0, 3.0)))])
    assert np.allclose(g, want[0])


def test_track_command_adds_next_waypoint(tmp_path, monkeypatch, capsys):
    import io
    import sys

    lines = "".join(json.dumps({"t": k, "x": 29.0, "y": 3.0 + k, "snr": 40.0 - k}) + "\n"
                    for k in range(3))
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(lines.encode())))
    from gmfloc.cli.main import main

    scen = load_scenario("los")
    path = tmp_path / "los.json"
    path.write_text(json.dumps(scen.to_dict()))
    rc = main(["radio", "track", "--particles", "200", "--map", str(path), "--policy", "info"])
    out = [json.loads(s) for s in capsys.readouterr().out.splitlines()]
    assert rc == 0 and len(out) == 4
    for row in out[:3]:
        x, y = row["next_waypoint"]
        assert 14.0 <= x <= 46.0 and 0.5 <= y <= 34.0  # inside the allowed area
    assert "next_waypoint" not in out[3]["summary"]
