"""The posterior Cramér–Rao bound in the studies: ``gmfloc tricyclist --bound`` and
``gmfloc radio bench --bound`` (results.json keys, the table's column, the figures)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import gmfloc.studies.radio_bound as radio_bound
import gmfloc.studies.tricyclist as tri
from gmfloc.cli.main import main
from gmfloc.metrics import pcrb
from gmfloc.models.radio import RadioSNR
from gmfloc.models.tricyclist import N_STEPS, P0, X0, Tricyclist
from gmfloc.radio.sim import load_scenario, simulate
from gmfloc.studies.common import data_seed
from gmfloc.studies.montecarlo import run_seed
from gmfloc.studies.radio import format_table as radio_table
from gmfloc.studies.radio import run_radio_bench


@pytest.fixture
def few_trajectories(monkeypatch):
    monkeypatch.setattr(tri, "BOUND_TRAJECTORIES", 40)
    monkeypatch.setattr(radio_bound, "BOUND_TRAJECTORIES", 40)


def test_tricyclist_bound_is_the_pcrb_of_the_scenario():
    b = tri.tricyclist_bound(7, n_trajectories=30)
    rng = np.random.default_rng(np.random.SeedSequence(7, spawn_key=(2**31 - 1,)))
    ref = pcrb(Tricyclist(), X0, P0, N_STEPS, rng, n_trajectories=30).rmse([0, 1])
    np.testing.assert_allclose(b["rmse_m"], ref, rtol=0, atol=0)
    assert b["terminal_m"] == ref[-1] and b["time_avg_m"] == pytest.approx(ref.mean())
    assert len(b["rmse_m"]) == N_STEPS + 1 and b["trajectories"] == 30


def test_add_bound_gives_the_ratios():
    report = {"filters": {"a": {"terminal_rmse_m": 2.0, "armse_m": 9.0},
                          "b": {"terminal_rmse_m": None, "armse_m": 3.0}}}
    tri.add_bound(report, {"terminal_m": 0.5, "time_avg_m": 3.0, "rmse_m": [1.0],
                           "trajectories": 10})
    assert report["filters"]["a"]["terminal_x_bound"] == 4.0
    assert report["filters"]["a"]["armse_x_bound"] == 3.0
    assert report["filters"]["b"]["terminal_x_bound"] is None


def test_tricyclist_command_with_bound(tmp_path, few_trajectories, capsys):
    out = tmp_path / "t"
    rc = main(["tricyclist", "--filters", "ekf", "--particles", "10", "--runs", "2",
               "--seed", "3", "--workers", "1", "--no-progress", "--bound", "--out", str(out)])
    assert rc == 0
    r = json.loads((out / "results.json").read_text())
    b = r["bound"]
    assert 0 < b["terminal_m"] < b["time_avg_m"] < 30 and b["trajectories"] == 40
    ekf = r["filters"]["ekf"]
    assert ekf["terminal_x_bound"] == pytest.approx(ekf["terminal_rmse_m"] / b["terminal_m"])
    assert ekf["armse_x_bound"] == pytest.approx(ekf["armse_m"] / b["time_avg_m"])
    table = (out / "table.md").read_text()
    assert "× bound" in table and "| PCRB" in table
    assert "× bound" in capsys.readouterr().out
    # without --bound: no bound anywhere
    main(["tricyclist", "--filters", "ekf", "--particles", "10", "--runs", "1", "--workers",
          "1", "--no-progress", "--out", str(tmp_path / "n")])
    r = json.loads((tmp_path / "n" / "results.json").read_text())
    assert "bound" not in r and "terminal_x_bound" not in r["filters"]["ekf"]
    assert "× bound" not in (tmp_path / "n" / "table.md").read_text()


def test_radio_pair_bound_follows_the_run_and_its_route():
    seed = run_seed(4, 1)
    b = radio_bound.pair_bounds("los", seed, n_trajectories=30)
    sc = load_scenario("los")
    log = simulate(sc, np.random.default_rng(data_seed(seed))).log
    assert sorted(b) == sorted(log.robots())
    for robot, curve in b.items():
        assert curve.shape == (len(log.track(robot)),)
        assert np.all(np.isfinite(curve)) and curve[-1] < curve[0]
    # static source: the information only grows, so the bound never does
    assert all(np.all(np.diff(c) <= 1e-9) for c in b.values())
    again = radio_bound.pair_bounds("los", seed, n_trajectories=30)
    assert all(np.array_equal(again[r], b[r]) for r in b)
    other = radio_bound.pair_bounds("los", seed, {"R_min": 16.0, "R_max": 70.0},
                                    n_trajectories=30)
    assert all(other[r][-1] > b[r][-1] for r in b)  # noisier readings, a higher bound


def test_radio_bench_with_bound(tmp_path, few_trajectories):
    report, _ = run_radio_bench(["los"], ["ekf"], n_particles=10, n_runs=1, seed=2,
                                workers=1, progress=False, bound=True)
    sc = report["scenarios"]["los"]
    b = sc["bound"]
    assert 0 < b["terminal_m"] < b["time_avg_m"] and b["q_var"] == radio_bound.STATIC_Q_VAR
    m = sc["filters"]["ekf"]
    finals = [float(v[-1]) for v in sc["detail"]["ekf"]["error_tracks_k"]]
    assert m["terminal_rmse_m"] == pytest.approx(np.sqrt(np.mean(np.square(finals))))
    assert m["terminal_x_bound"] == pytest.approx(m["terminal_rmse_m"] / b["terminal_m"])
    assert "× bound" in radio_table(report) and "| PCRB" in radio_table(report)
    model = RadioSNR()  # the model's own q_var is left alone
    assert model.q_var == 0.5


def test_radio_bench_command_with_bound(tmp_path, few_trajectories):
    out = tmp_path / "b"
    rc = main(["radio", "bench", "--scenario", "los", "--filters", "ekf", "--particles", "10",
               "--runs", "1", "--workers", "1", "--no-progress", "--bound", "--out", str(out)])
    assert rc == 0
    r = json.loads((out / "results.json").read_text())
    assert set(r["scenarios"]["los"]["bound"]) >= {"terminal_m", "time_avg_m", "rmse_m"}
    assert "× bound" in (out / "table.md").read_text()
    assert (out / "los_error.png").stat().st_size > 0
    rc = main(["radio", "bench", "--scenario", "los", "--filters", "ekf", "--particles", "10",
               "--runs", "1", "--workers", "1", "--no-progress", "--bound", "--fusion",
               "joint", "--out", str(tmp_path / "j")])
    assert rc == 2 and not (tmp_path / "j").exists()
