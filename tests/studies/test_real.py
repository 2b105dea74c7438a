"""Calibration from logs, the references and the leave-one-out evaluation on real data:
numbers on synthetic data with a known answer, then the real data sets."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gmfloc.errors import GmflocError
from gmfloc.models import RadioSNR
from gmfloc.radio.baselines import baseline_strongest, batch_ls
from gmfloc.radio.calibrate import (
    calibrate_log,
    fit_noise_levels,
    source_distances,
    source_offsets,
)
from gmfloc.radio.datasets import load_dataset
from gmfloc.radio.logs import RadioLog, Track, write_log
from gmfloc.studies.real import (
    CHI2_2_95,
    METHODS,
    evaluate_dataset,
    format_table,
    nees_coverage,
    track_prior,
)
from support import run_cli

SOURCES = {"s1": [10.0, 5.0], "s2": [-8.0, 12.0], "s3": [3.0, -9.0]}
SHIFT = {"s1": 0.0, "s2": -6.0, "s3": 4.0}  # each radio's own power (dB)


def synthetic_log(seed: int = 0, K: int = 400) -> RadioLog:
    """Three sources of one model, each 'heard' along its own random tour, each with
    its own power shift; readings from the model itself (known answer)."""
    rng = np.random.default_rng(seed)
    model = RadioSNR(R_min=9.0, R_max=9.0)
    t, robot, xy, snr = [], [], [], []
    for sid, s in SOURCES.items():
        ang = np.linspace(0, 4 * np.pi, K) + rng.uniform(0, 6)
        p = np.column_stack([15 * np.cos(ang) + rng.normal(0, 2, K),
                             15 * np.sin(0.7 * ang) + rng.normal(0, 2, K)])
        z = model.simulate_readings(s, p, rng) + SHIFT[sid]
        t.append(np.arange(K, dtype=float))
        robot += [f"r{sid}"] * K
        xy.append(p)
        snr.append(z)
    return RadioLog(np.concatenate(t), np.array(robot), np.concatenate(xy),
                    np.concatenate(snr), {"sources": SOURCES,
                                          "assignment": {f"r{s}": s for s in SOURCES}})


def test_source_offsets_recover_each_radios_power():
    log = synthetic_log()
    d, z, src = source_distances(log)
    assert set(src) == set(SOURCES) and len(z) == len(d) == 3 * 400
    shifts = source_offsets(d, z, src)
    truth = np.array([SHIFT[s] for s in sorted(SHIFT)])
    got = np.array([shifts[s] for s in sorted(SHIFT)])
    np.testing.assert_allclose(got, truth - truth.mean(), atol=1.0)


def test_calibrate_log_with_per_source_offsets_explains_the_data():
    """The fit is judged by what the filters use: the likelihood of the readings
    (each shifted by its source's offset) is close to the true model's, d_th is found."""
    log = synthetic_log(1)
    cal = calibrate_log(log, per_source_offset=True)
    m, c = cal["model"], cal["calibration"]
    assert c["offset_std_db"] == pytest.approx(np.std(list(SHIFT.values())), abs=1.0)
    assert m["d_th"] == pytest.approx(15.5, abs=2.0)
    assert 1.0 <= m["R_min"] <= m["R_max"] and m["z_lo"] < m["z_hi"]
    assert c["n_readings"] == 1200 and c["n_sources"] == 3
    d, z, src = source_distances(log)
    z = z - np.array([c["source_offsets_db"][s] for s in src])
    mean_shift = float(np.mean(list(SHIFT.values())))
    truth = RadioSNR(R_min=9.0, R_max=9.0, p2_los=RadioSNR().p2_los + mean_shift,
                     p2_nlos=RadioSNR().p2_nlos + mean_shift)
    x = np.column_stack([d, np.zeros_like(d)])

    def mean_loglik(model):
        return np.mean([model.log_likelihood(z[i:i + 1], x[i:i + 1], 0, np.zeros(2))[0]
                        for i in range(len(z))])

    assert mean_loglik(RadioSNR(**m)) > mean_loglik(truth) - 0.5  # nats per reading
    off = RadioSNR(R_min=9.0, R_max=9.0, p2_los=truth.p2_los + 10, p2_nlos=truth.p2_nlos + 10)
    assert mean_loglik(off) < mean_loglik(truth) - 1.0  # the measure tells a 10 dB error


def test_noise_levels_are_the_residual_spread_of_strong_and_weak_readings():
    rng = np.random.default_rng(3)
    d = rng.uniform(1, 40, 4000)
    params = {"p1_los": -20.0, "p2_los": 60.0, "p1_nlos": -20.0, "p2_nlos": 60.0}
    clean = -20.0 * np.log10(d) + 60.0
    sd = np.where(clean > 40, 2.0, 6.0)  # strong readings are precise
    z = clean + sd * rng.standard_normal(4000)
    lv = fit_noise_levels(d, z, params)
    lo, hi = np.percentile(z, [10, 90])
    r2 = (z - clean) ** 2  # both lines alike: the residual is exact
    assert (lv["z_lo"], lv["z_hi"]) == pytest.approx((lo, hi))
    assert lv["R_min"] == pytest.approx(r2[z >= hi].mean(), rel=1e-9)
    assert lv["R_max"] == pytest.approx(r2[z <= lo].mean(), rel=1e-9)
    assert lv["R_min"] < lv["R_max"]
    with pytest.raises(GmflocError, match="need ≥ 10"):
        fit_noise_levels(d[:5], z[:5], params)


def test_calibrate_without_truth_is_an_error():
    log = synthetic_log()
    bare = RadioLog(log.t, log.robot, log.xy, log.snr, {})
    with pytest.raises(GmflocError, match="true source positions"):
        calibrate_log(bare)


def test_baseline_strongest_is_the_position_of_the_running_maximum():
    xy = np.arange(12, dtype=float).reshape(6, 2)
    snr = np.array([np.nan, 3.0, 1.0, 5.0, 5.0, np.nan])
    est = baseline_strongest(Track("r", np.arange(6.0), xy, snr), np.array([-1.0, -1.0]))
    np.testing.assert_array_equal(est, [[-1, -1], [2, 3], [2, 3], [6, 7], [6, 7], [6, 7]])


def test_batch_ls_recovers_a_noise_free_source():
    rng = np.random.default_rng(4)
    p = rng.uniform(-20, 20, (300, 2))
    s = np.array([6.0, -4.0])
    z = -27.0 * np.log10(np.linalg.norm(p - s, axis=1)) + 40.0
    fit = batch_ls(p, z)
    np.testing.assert_allclose(fit["position"], s, atol=1e-3)
    assert fit["p1"] == pytest.approx(-27.0, abs=1e-3) and fit["rms_db"] < 1e-3


def test_batch_ls_uses_the_receivers_heights():
    """Readings of a drone 30 m above the source: with ``dz`` the fit finds the source
    and the line; on plane distances it cannot (the line is not straight in log10 d)."""
    rng = np.random.default_rng(5)
    p = rng.uniform(-40, 40, (400, 2))
    s = np.array([6.0, -4.0])
    z = -27.0 * np.log10(np.hypot(np.linalg.norm(p - s, axis=1), 30.0)) + 40.0
    fit = batch_ls(p, z, dz=np.full(400, 30.0))
    np.testing.assert_allclose(fit["position"], s, atol=1e-3)
    assert fit["p1"] == pytest.approx(-27.0, abs=1e-3) and fit["rms_db"] < 1e-3
    assert batch_ls(p, z)["rms_db"] > 0.1


def test_track_prior_uses_the_track_only():
    tr = Track("r", np.arange(3.0), np.array([[0.0, 0.0], [6.0, 0.0], [6.0, 8.0]]),
               np.array([1.0, 2.0, 3.0]), np.array([100.0, 100.0]))
    mean, cov = track_prior(tr)
    np.testing.assert_array_equal(mean, [3.0, 4.0])
    np.testing.assert_array_equal(cov, 25.0 * np.eye(2))


@pytest.fixture(scope="module")
def danis_report():
    ds = load_dataset("danis-ble-tracks")
    return evaluate_dataset(ds, ["gmf", "pf"], 300, seed=3, estimate_offset=True,
                            sources=["sensor10", "sensor20", "sensor21"])


@pytest.mark.real_data
def test_evaluate_report_has_the_issue_keys(danis_report):
    r = danis_report
    assert r["dataset"] == "danis-ble-tracks"
    assert list(r["sources"]) == ["sensor10", "sensor20", "sensor21"]
    for res in r["sources"].values():
        assert set(res) == {"gmf", "pf", "baseline-strongest", "batch-ls"}
        for m, v in res.items():
            keys = {"mean_error_m", "final_error_m", "coverage95", "mean_nees"}
            assert set(v) == keys | ({"log_evidence"} if m in ("gmf", "pf") else set())
            assert 0 <= v["mean_error_m"] < 30
            if m in ("gmf", "pf"):  # the filters' honesty; the references have no covariance
                assert 0 <= v["coverage95"] <= 1 and v["mean_nees"] >= 0
            else:
                assert v["coverage95"] is None and v["mean_nees"] is None
    for m in ("gmf", "pf"):
        assert 0 <= r["summary"][m]["coverage95"] <= 1 and r["summary"][m]["mean_nees"] > 0
        # the marginal likelihood: the runs' totals add up to the source's and the data set's
        per_source = [r["sources"][s][m]["log_evidence"] for s in r["sources"]]
        for s in r["sources"]:
            runs = [v[m]["log_evidence"] for v in r["runs"][s].values()]
            assert r["sources"][s][m]["log_evidence"] == pytest.approx(sum(runs))
            assert all(x < 0 for x in runs)  # densities of dB readings with R of several dB²
        assert r["summary"][m]["log_evidence"] == pytest.approx(sum(per_source))
    assert set(r["summary"]) <= set(METHODS)
    # leave-one-out: the model of a source was calibrated on the others only
    for sid, info in r["models"].items():
        assert sid not in info["calibrated_on"] and len(info["calibrated_on"]) == 11
    json.dumps(r)  # JSON-able
    assert "| **mean** |" in format_table(r)


@pytest.mark.real_data
def test_evaluate_is_reproducible_and_seeded(danis_report):
    ds = load_dataset("danis-ble-tracks")
    again = evaluate_dataset(ds, ["gmf", "pf"], 300, seed=3, estimate_offset=True,
                             sources=["sensor20"])
    assert again["sources"]["sensor20"] == danis_report["sources"]["sensor20"]


@pytest.mark.real_data
def test_evaluate_bad_input():
    ds = load_dataset("danis-ble-tracks")
    with pytest.raises(GmflocError, match="unknown"):
        evaluate_dataset(ds, ["gmf"], 100, sources=["nope"])
    with pytest.raises(GmflocError, match="estimate_offset"):
        evaluate_dataset(ds, ["gmf"], 100, protocol="generic")
    with pytest.raises(GmflocError, match="protocol"):
        evaluate_dataset(ds, ["gmf"], 100, protocol="cheat")
    with pytest.raises(GmflocError, match="runs"):
        evaluate_dataset(ds, ["gmf"], 100, runs=["nope"])
    with pytest.raises(GmflocError, match="filter"):
        evaluate_dataset(ds, ["kalman9"], 100)


@pytest.mark.parametrize(("change", "needle"), [
    ({"assignment": {"rs1": "s1", "rs2": "s2", "rs3": "s9"}}, "not among the sources"),
    ({"assignment": {"rs1": "s1", "rs2": "s2"}}, "robot 'rs3' is not in the assignment"),
    ({"sources": {**SOURCES, "s3": [1e300, 0.0]}}, "source 's3'"),
    ({"sources": {**SOURCES, "s3": [float("nan"), 0.0]}}, "source 's3'"),
    ({"assignment": None}, "needs the truth"),
    ("far", "out of range"),
    ("silent", "no readings at all"),
    ("silent-s1", "no readings to calibrate on"),
])
def test_evaluate_refuses_bad_truth_positions_and_readings(change, needle):
    from types import SimpleNamespace

    log = synthetic_log(K=40)
    xy, snr, meta = log.xy.copy(), log.snr.copy(), dict(log.meta)
    if change == "far":
        xy[3, 0] = 1e200
    elif change == "silent":
        snr[:] = np.nan
    elif change == "silent-s1":
        snr[log.robot != "rs1"] = np.nan  # s1's model is calibrated on s2, s3: silent
    else:
        meta.update(change)
    ds = SimpleNamespace(name="synthetic", log=RadioLog(log.t, log.robot, xy, snr, meta))
    with pytest.raises(GmflocError, match=needle):
        evaluate_dataset(ds, ["gmf"], 50)


def test_cli_calibrate_then_localize_with_the_model_and_offset(tmp_path):
    log = synthetic_log(5, K=150)
    write_log(tmp_path / "run.csv", log)
    rc, out, err = run_cli(["radio", "calibrate", str(tmp_path / "run.csv"),
                            "--per-source-offset", "--out", str(tmp_path / "m.json")])
    assert rc == 0, err
    assert "written" in out and "offset spread" in out
    doc = json.loads((tmp_path / "m.json").read_text())
    assert set(doc) == {"model", "calibration"}
    rc, out, err = run_cli(["radio", "localize", str(tmp_path / "run.csv"), "--model",
                            str(tmp_path / "m.json"), "--estimate-offset", "--particles",
                            "300", "--robot", "rs2", "--out", str(tmp_path / "loc"), "--json",
                            "--option", "resample=ess"])
    assert rc == 0, err
    summary = json.loads(out)
    assert summary["mean_error_m"] is not None and "final_offset_db" in summary
    rc, out, err = run_cli(["radio", "calibrate", str(tmp_path / "run.csv"), "--robot", "zz",
                            "--out", str(tmp_path / "x.json")])
    assert rc == 2 and "zz" in err and not (tmp_path / "x.json").exists()


@pytest.mark.real_data
def test_cli_evaluate_json_and_errors(tmp_path):
    rc, out, err = run_cli(["radio", "evaluate", "danis-ble-tracks", "--filters", "gmf",
                            "--particles", "200", "--sources", "sensor10", "--json",
                            "--estimate-offset"])
    assert rc == 0, err
    doc = json.loads(out)
    assert doc["dataset"] == "danis-ble-tracks"
    assert set(doc["sources"]["sensor10"]) == {"gmf", "baseline-strongest", "batch-ls"}
    assert doc["summary"]["gmf"]["mean_error_m"] > 0
    rc, out, err = run_cli(["radio", "evaluate", "no-such-data"])
    assert rc == 2 and "no-such-data" in err
    rc, out, err = run_cli(["radio", "evaluate", "danis-ble-tracks", "--protocol", "generic"])
    assert rc == 2 and "estimate-offset" in err


def test_cli_reports_dropped_readings_and_bench_takes_the_calibrated_model(tmp_path):
    log = synthetic_log(6, K=120)
    snr = log.snr.copy()
    snr[::10] = -101.0
    write_log(tmp_path / "run.csv", RadioLog(log.t, log.robot, log.xy, snr, log.meta))
    rc, out, err = run_cli(["radio", "calibrate", str(tmp_path / "run.csv"), "--sentinel",
                            "-101", "--out", str(tmp_path / "m.json"), "--json"])
    assert rc == 0, err
    assert "dropped readings" in err and "sentinel -101: 36" in err
    assert json.loads(out)["calibration"]["n_readings"] == 360 - 36
    rc, out, err = run_cli(["radio", "bench", "--scenario", "los", "--runs", "1", "--particles",
                            "100", "--filters", "gmf", "--workers", "1", "--no-progress",
                            "--model", str(tmp_path / "m.json"), "--out", str(tmp_path / "b"),
                            "--json"])
    assert rc == 0, err
    assert json.loads(out)["config"]["model"]["d_th"] == \
        json.loads((tmp_path / "m.json").read_text())["model"]["d_th"]


def test_cli_evaluate_a_csv_log_of_ones_own(tmp_path):
    """A CSV log with its truth is evaluated like a data set: leave-one-out over its
    sources; without a truth it is refused."""
    write_log(tmp_path / "run.csv", synthetic_log(7, K=150))
    rc, out, err = run_cli(["radio", "evaluate", str(tmp_path / "run.csv"), "--filters", "pf",
                            "--particles", "200", "--json"])
    assert rc == 0, err
    doc = json.loads(out)
    assert doc["dataset"] == "run" and sorted(doc["sources"]) == ["s1", "s2", "s3"]
    assert doc["models"]["s1"]["calibrated_on"] == ["s2", "s3"]
    (tmp_path / "run.json").unlink()
    rc, out, err = run_cli(["radio", "evaluate", str(tmp_path / "run.csv")])
    assert rc == 2 and "truth" in err


def test_nees_and_coverage_numbers():
    assert CHI2_2_95 == pytest.approx(5.991464547)
    cov = np.array([[[4.0, 0.0], [0.0, 1.0]]] * 4)
    est = np.array([[2.0, 0.0], [0.0, 3.0], [0.0, 0.0], [4.0, 1.0]])
    nees, cover = nees_coverage(est, cov, np.zeros(2))  # ε = 1, 9, 0, 5
    assert nees == pytest.approx(15 / 4) and cover == pytest.approx(0.75)
    # per-step truth, and a singular covariance counts as outside (ε = inf)
    nees, cover = nees_coverage(est[:2], np.array([np.eye(2), np.zeros((2, 2))]),
                                np.array([[2.0, 0.0], [0.0, 0.0]]))
    assert nees == np.inf and cover == 0.5
    # a consistent Gaussian: mean ε ≈ 2, coverage ≈ 0.95
    rng = np.random.default_rng(4)
    P = np.array([[3.0, 1.0], [1.0, 2.0]])
    e = rng.multivariate_normal(np.zeros(2), P, size=20000)
    nees, cover = nees_coverage(e, np.repeat(P[None], len(e), axis=0), np.zeros(2))
    assert nees == pytest.approx(2.0, abs=0.05) and cover == pytest.approx(0.95, abs=0.005)


@pytest.mark.real_data
def test_evaluate_coverage_on_a_small_evaluation_and_the_transform_hook():
    ds = load_dataset("danis-ble-tracks")
    seen = []

    def shift(track, truth, rng, params):
        seen.append((track.robot, tuple(truth), "p1_los" in params))
        return Track(track.robot, track.t, track.xy, track.snr + 15.0, track.source_xy)

    base = evaluate_dataset(ds, ["gmf", "pf"], 200, seed=2, sources=["sensor10", "sensor20"])
    moved = evaluate_dataset(ds, ["gmf", "pf"], 200, seed=2, sources=["sensor10", "sensor20"],
                             transform=shift)
    assert len(seen) == sum(len(r) for r in base["runs"].values()) == 6
    assert all(ok for _, _, ok in seen)
    for rep in (base, moved):
        for m in ("gmf", "pf"):
            s = rep["summary"][m]
            assert 0 <= s["coverage95"] <= 1 and s["mean_nees"] > 0
        assert rep["summary"]["batch-ls"]["coverage95"] is None
    # +15 dB unknown to the model: the filters' error grows (the batch fit is unchanged)
    assert moved["summary"]["batch-ls"] == base["summary"]["batch-ls"]
    assert moved["summary"]["gmf"]["mean_error_m"] != base["summary"]["gmf"]["mean_error_m"]


def test_evaluate_on_two_workers_gives_the_numbers_of_one(tmp_path):
    """The sources are runs of the Monte Carlo harness: the report does not depend on the
    number of processes (each filter's generator is seeded by seed, robot and filter)."""
    write_log(tmp_path / "run.csv", synthetic_log(7, K=120))
    docs = []
    for w in ("1", "2"):
        rc, out, err = run_cli(["radio", "evaluate", str(tmp_path / "run.csv"), "--filters",
                                "pf,ekf", "--particles", "150", "--workers", w, "--json"])
        assert rc == 0, err
        docs.append(json.loads(out))
    one, two = docs
    assert one["sources"] == two["sources"] and one["runs"] == two["runs"]
    assert one["batch_ls"] == two["batch_ls"] and list(one["sources"]) == ["s1", "s2", "s3"]
    rc, _, err = run_cli(["radio", "evaluate", str(tmp_path / "run.csv"), "--workers", "0"])
    assert rc == 2 and "--workers" in err


@pytest.mark.real_data
def test_evaluate_takes_the_tempering_cell(danis_report):
    # the default cell (2 m) is the default run; a 60 m cell counts the walk's readings as
    # fewer independent ones: a wider belief, whose NEES is smaller
    ds = load_dataset("danis-ble-tracks")
    same = evaluate_dataset(ds, ["gmf"], 300, seed=3, estimate_offset=True,
                            sources=["sensor20"], tempering={"cell_m": 2.0})
    assert same["sources"]["sensor20"]["gmf"] == danis_report["sources"]["sensor20"]["gmf"]
    assert same["tempering"] == {"cell_m": 2.0} and danis_report["tempering"] == {}
    wide = evaluate_dataset(ds, ["gmf"], 300, seed=3, estimate_offset=True,
                            sources=["sensor20"], tempering={"cell_m": 60.0})
    g0, g1 = danis_report["sources"]["sensor20"]["gmf"], wide["sources"]["sensor20"]["gmf"]
    assert g1["mean_nees"] < g0["mean_nees"]
    with pytest.raises(GmflocError, match="tempering"):
        evaluate_dataset(ds, ["gmf"], 100, sources=["sensor20"], tempering={"cel_m": 2.0})
    with pytest.raises(GmflocError, match="cell_m"):
        evaluate_dataset(ds, ["gmf"], 100, sources=["sensor20"], tempering={"cell_m": -1.0})


def test_evaluate_a_log_with_receiver_heights_models_them():
    """Three sources heard from 15 m above (a ``z`` column): the leave-one-out calibration,
    the filters and the batch fit use 3-D distances, with the sources at
    ``source_height``; the model records it. The calibration then finds the readings' own
    line (LOS slope −22.1 dB/decade against the model's −22.14); with the heights dropped
    it is fitted on plane distances and comes out far too flat (−8.2). Measured, source
    s1, N = 300: GMF 3.34 / 3.86 m time-averaged with / without the heights (the flat line
    absorbs much of the geometry), the batch fit 2.14 / 3.32 m."""
    from types import SimpleNamespace

    rng = np.random.default_rng(3)
    model = RadioSNR(R_min=9.0, R_max=9.0)
    t, robot, xy, zs, snr = [], [], [], [], []
    K = 300
    for sid, s in SOURCES.items():
        ang = np.linspace(0, 4 * np.pi, K) + rng.uniform(0, 6)
        p = np.column_stack([15 * np.cos(ang), 15 * np.sin(0.7 * ang), np.full(K, 16.0)])
        snr.append(model.simulate_readings(np.array(s), p, rng))  # source at 1 m: dz = 15
        t.append(np.arange(K, dtype=float))
        robot += [f"r{sid}"] * K
        xy.append(p[:, :2])
        zs.append(p[:, 2] + 1.0)  # heights measured from 1 m below the sources' floor
    meta = {"sources": SOURCES, "assignment": {f"r{s}": s for s in SOURCES}}
    cols = (np.concatenate(t), np.array(robot), np.concatenate(xy), np.concatenate(snr), meta)
    high = SimpleNamespace(name="drone", log=RadioLog(*cols, z=np.concatenate(zs)))
    flat = SimpleNamespace(name="flat", log=RadioLog(*cols))
    kw = {"sources": ["s1"], "workers": 1}
    a = evaluate_dataset(high, ["gmf"], 300, seed=2, source_height=2.0, **kw)
    b = evaluate_dataset(flat, ["gmf"], 300, seed=2, **kw)
    ma, mb = a["models"]["s1"]["model"], b["models"]["s1"]["model"]
    assert ma["source_height"] == 2.0 and mb["source_height"] == 0.0
    assert abs(ma["p1_los"] - model.p1_los) < 1.5 and mb["p1_los"] > model.p1_los + 8.0
    ea, eb = a["sources"]["s1"], b["sources"]["s1"]
    assert ea["gmf"]["mean_error_m"] < eb["gmf"]["mean_error_m"]
    assert ea["batch-ls"]["mean_error_m"] < 0.8 * eb["batch-ls"]["mean_error_m"]
