"""`gmfloc bench speed`: the smoke run, the JSON shape, the exponent fit, the loop peers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from gmfloc.filters import make_filter
from gmfloc.models.radio import RadioSNR
from gmfloc.numerics.kalman import ekf_update
from gmfloc.studies import peers
from gmfloc.studies.speed import floor_time, scaling_exponent, steps_for
from support import run_cli

PNG = b"\x89PNG\r\n\x1a\n"
RESULT_KEYS = {"model", "filter", "N", "median_s", "iqr_s", "floor_s", "floor_ratio", "peak_mib"}


_main = run_cli  # conftest: main(argv) with stdout/stderr captured


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("speed") / "out"
    rc, stdout, err = _main(["bench", "speed", "--quick", "--json", "--out", str(out)])
    return rc, stdout, err, out


def test_quick_run_writes_json_and_png(quick_run):
    rc, stdout, err, out = quick_run
    assert rc == 0, err
    report = json.loads(stdout)
    assert json.loads((out / "speed.json").read_text()) == report
    assert (out / "speed.png").read_bytes()[:8] == PNG
    assert set(report) >= {"config", "results", "exponents", "peers"}
    assert set(report["config"]["models"]) == {"radio", "tricyclist"}
    seen = set()
    for r in report["results"]:
        assert set(r) >= RESULT_KEYS
        assert r["median_s"] > 0 and r["iqr_s"] >= 0 and r["floor_s"] > 0
        assert r["floor_ratio"] == pytest.approx(r["median_s"] / r["floor_s"])
        assert r["peak_mib"] >= 0
        seen.add((r["model"], r["filter"]))
    assert seen == {(m, f) for m in ("radio", "tricyclist")
                    for f in ("gmf", "pf", "pgm-ds", "pgm-du", "ekf", "ukf")}
    for m in ("radio", "tricyclist"):
        assert set(report["exponents"][m]) == {"gmf", "pf", "pgm-ds", "pgm-du"}
    p = report["peers"]
    assert p["stonesoup"]  # "not installed" here, or a result
    row = p["loop"][0]
    assert row["pf_ratio"] > 0 and row["gmf_ratio"] > 0


def test_table_output(tmp_path):
    rc, stdout, err = _main(["bench", "speed", "--quick", "--filters", "pf,ekf", "--models",
                             "radio", "--no-peers", "--out", str(tmp_path / "o")])
    assert rc == 0, err
    assert "| pf " in stdout and "median ms" in stdout and "Stone Soup" not in stdout
    report = json.loads((tmp_path / "o" / "speed.json").read_text())
    assert report["peers"] == {}
    assert {r["filter"] for r in report["results"]} == {"pf", "ekf"}


@pytest.mark.parametrize("argv", [
    ["--filters", "gmf,nope"],
    ["--models", "radio,moon"],
    ["--sizes", "100,abc"],
    ["--sizes", "1"],
    ["--sizes", "100,100"],
    ["--steps", "0"],
])
def test_bad_input_exit_2_nothing_written(tmp_path, argv):
    out = tmp_path / "o"
    rc, _, err = _main(["bench", "speed", "--quick", "--out", str(out), *argv])
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gmfloc: error:")
    assert not out.exists()


def test_bench_without_action_is_usage_error():
    rc, _, err = _main(["bench"])
    assert rc == 2 and err.startswith("gmfloc: error:")


def test_scaling_exponent_recovers_slopes():
    Ns = [100, 300, 1000, 3000, 10_000, 30_000]
    assert scaling_exponent(Ns, [2e-6 * N for N in Ns]) == pytest.approx(1.0)
    assert scaling_exponent(Ns, [3e-9 * N**2 for N in Ns]) == pytest.approx(2.0)
    # only N >= 1000 counts: a constant overhead below it does not bend the fit
    t = [1.0 if N < 1000 else 1e-4 * N for N in Ns]
    assert scaling_exponent(Ns, t) == pytest.approx(1.0)
    assert scaling_exponent([100, 300], [1.0, 2.0]) is None


def test_steps_and_floor():
    assert steps_for(300, 30) == 30
    assert steps_for(100_000, 30) == 5
    assert steps_for(10_000, 3) == 3
    assert floor_time(1000, 2) > 0


def test_loop_likelihood_equals_vectorised():
    model = RadioSNR(outlier_prob=0.0)  # the peers' loop is the bimodal likelihood
    rng = np.random.default_rng(3)
    x = rng.normal(0.0, 15.0, size=(200, 2))
    robot = np.array([1.0, -2.0])
    for z in (8.0, 30.0, 50.0):
        vec = model.log_likelihood(np.array([z]), x, 1, robot)
        np.testing.assert_allclose(peers.loop_log_likelihood(z, x, robot, model), vec,
                                   rtol=1e-12, atol=1e-12)


def test_loop_ekf_update_equals_vectorised():
    model = RadioSNR()
    rng = np.random.default_rng(4)
    N = 50
    x = rng.normal(0.0, 20.0, size=(N, 2))
    A = rng.normal(size=(N, 2, 2))
    P = A @ np.swapaxes(A, 1, 2) + 0.5 * np.eye(2)
    robot, z = np.array([3.0, 4.0]), np.array([25.0])
    R = model.R(1, z, robot)
    nu = model.residual(z, model.h(x, 1, robot))
    xv, Pv, _ = ekf_update(x, P, nu, model.H(x, 1, robot), R)
    for i in range(N):
        xi, Pi = peers.loop_ekf_update(x[i], P[i], float(z[0]), robot, model, float(R[0, 0]))
        np.testing.assert_allclose(xi, xv[i], rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(Pi, Pv[i], rtol=1e-10, atol=1e-10)


def test_systematic_loop_equals_cumulative_sum():
    rng = np.random.default_rng(5)
    W = rng.random(37)
    W /= W.sum()
    u = np.random.default_rng(9).random()
    idx = peers.systematic_indices(W, np.random.default_rng(9))
    ref = np.searchsorted(np.cumsum(W), (np.arange(37) + u) / 37, side="right")
    np.testing.assert_array_equal(idx, np.minimum(ref, 36))


def _radio_data(K: int, seed: int):
    model = RadioSNR(outlier_prob=0.0)  # the peers' loops are the bimodal model
    source = np.array([6.0, -4.0])
    ang = 2 * np.pi * np.arange(1, K + 1) / 60.0
    robot = 20.0 * np.column_stack([np.cos(ang), np.sin(ang)])
    zs = model.simulate_readings(source, robot, np.random.default_rng(seed))
    return model, robot, zs


@pytest.mark.parametrize("kind", ["pf", "gmf"])
def test_loop_peer_follows_gmfloc_step_for_step(kind):
    """Same particles, data and random stream: the loop step draws the same numbers in the
    same order as gmfloc's vectorised PF / GMF, so the clouds agree to round-off."""
    N, K = 500, 6
    model, robot, zs = _radio_data(K, 11)
    opts = peers.SIR_OPTIONS if kind == "pf" else peers.PAPER_GMF_OPTIONS
    filt = make_filter(kind, model, n_particles=N, rng=np.random.default_rng(1), **opts)
    filt.initialize(robot[0], 30.0**2 * np.eye(2))
    rng = np.random.default_rng()
    rng.bit_generator.state = filt.rng.bit_generator.state
    x = filt.belief.means.copy()
    second = np.full(N, -math.log(N)) if kind == "pf" else filt.belief.covs.copy()
    for k in range(K):
        filt.predict(k + 1)
        filt.update(k + 1, np.array([zs[k]]), context=robot[k])
        if kind == "pf":
            x, second = peers.loop_sir_step(x, second, float(zs[k]), robot[k], model, rng)
        else:
            x, second = peers.loop_gmf_step(x, second, float(zs[k]), robot[k], model, rng)
        np.testing.assert_allclose(x, filt.belief.means, rtol=1e-8, atol=1e-8)
        if kind == "gmf":
            np.testing.assert_allclose(second, filt.belief.covs, rtol=1e-8, atol=1e-10)
    m_vec, _ = filt.estimate()
    np.testing.assert_allclose(x.mean(axis=0), m_vec, rtol=1e-8, atol=1e-8)


def test_stonesoup_peer_follows_the_radio_likelihood():
    """Runs only where Stone Soup is installed (the optional extra ``peers``)."""
    pytest.importorskip("stonesoup")
    model, robot, zs = _radio_data(4, 12)
    step, state = peers.make_stonesoup_pf(model, 400, robot[0], 30.0**2 * np.eye(2), 3)
    x0 = np.asarray(state().state_vector, dtype=float).T.copy()
    for k in range(4):
        step(k + 1, float(zs[k]), robot[k])
    st = state()
    x = np.asarray(st.state_vector, dtype=float).T
    assert x.shape == (400, 2) and np.all(np.isfinite(x))
    assert not np.allclose(x, x0)
    lw = np.asarray(st.log_weight, dtype=float)
    assert np.isclose(np.logaddexp.reduce(lw), 0.0)
    # the measurement model's logpdf is the radio model's likelihood
    from stonesoup.types.array import StateVector
    from stonesoup.types.detection import Detection

    meas = st.hypothesis.measurement.measurement_model
    det = Detection(StateVector([20.0]), measurement_model=meas)
    np.testing.assert_allclose(meas.logpdf(det, st),
                               model.log_likelihood(np.array([20.0]), x, 0, meas.robot))


def test_quick_report_explains_the_floor_and_fits_no_exponent(quick_run):
    from gmfloc.studies.speed import format_report

    _, stdout, _, _ = quick_run
    text = format_report(json.loads(stdout))
    assert "× floor: the step's median time over that of one pass" in text
    assert "scaling exponent: not fitted with --quick" in text
    assert "scaling exponent (N" not in text
