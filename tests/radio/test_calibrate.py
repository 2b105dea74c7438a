"""Calibration of the bimodal SNR model, and the provenance of RadioSNR's defaults."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from gmfloc.errors import GmflocError
from gmfloc.models.radio import DEFAULTS
from gmfloc.radio.calibrate import fit_log_distance, fit_radio_model, fit_threshold

ROOT = Path(__file__).resolve().parents[2]


def two_lines(rng, n=4000, d_th=12.0, sigma=2.0):
    d = rng.uniform(1.0, 60.0, n)
    los = np.where(d <= d_th, rng.random(n) < 0.95, rng.random(n) < 0.05)
    z = np.where(los, -20.0 * np.log10(d) + 60.0, -30.0 * np.log10(d) + 45.0)
    return d, z + sigma * rng.standard_normal(n), los


def test_log_distance_fit_is_exact_without_noise():
    d = np.linspace(1, 50, 40)
    p1, p2, s = fit_log_distance(d, -23.5 * np.log10(d) + 57.0)
    assert (p1, p2) == pytest.approx((-23.5, 57.0), abs=1e-9) and s < 1e-9


def test_log_distance_fit_weights_and_bad_input():
    d = np.linspace(1, 50, 40)
    z = -20 * np.log10(d) + 60
    z2 = np.r_[z, -40 * np.log10(d) + 10]
    w = np.r_[np.ones(40), np.zeros(40)]
    assert fit_log_distance(np.r_[d, d], z2, w)[:2] == pytest.approx((-20, 60), abs=1e-9)
    with pytest.raises(GmflocError, match="same length"):
        fit_log_distance(d, z[:-1])
    with pytest.raises(GmflocError, match="finite"):
        fit_log_distance(np.r_[d, np.nan], np.r_[z, 1.0])
    with pytest.raises(GmflocError, match="different distances"):
        fit_log_distance(np.full(5, 3.0), np.arange(5.0))


def test_labelled_fit_and_threshold_recover_the_truth():
    d, z, los = two_lines(np.random.default_rng(0))
    fit = fit_radio_model(d, z, los)
    p = fit["params"]
    assert p["p1_los"] == pytest.approx(-20, abs=0.6) and p["p2_los"] == pytest.approx(60, abs=0.6)
    assert p["p1_nlos"] == pytest.approx(-30, abs=0.6)
    assert p["p2_nlos"] == pytest.approx(45, abs=0.9)
    assert abs(p["d_th"] - 12.0) <= 1.0
    assert fit["sigma_los"] == pytest.approx(2.0, rel=0.1)
    # the likelihood scan picks the true threshold when given the true lines
    assert fit_threshold(d, z, (-20, 60), (-30, 45), 2.0) == pytest.approx(12.0, abs=1.0)


def test_em_without_labels_finds_both_branches():
    d, z, _ = two_lines(np.random.default_rng(1))
    fit = fit_radio_model(d, z)  # no labels: EM on the two-line mixture regression
    p = fit["params"]
    assert "EM" in fit["method"]
    assert p["p1_los"] == pytest.approx(-20, abs=1.5) and p["p2_los"] == pytest.approx(60, abs=1.5)
    assert p["p1_nlos"] == pytest.approx(-30, abs=1.5) and p["p2_nlos"] == pytest.approx(45, abs=2)


def _fit_script():
    spec = importlib.util.spec_from_file_location("fit_radio_model",
                                                  ROOT / "scripts" / "fit_radio_model.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_radio_defaults_are_the_fit_to_the_simulator():
    """RadioSNR's p1/p2/d_th come from scripts/fit_radio_model.py (40 runs per scenario);
    a fresh 6-run sample with other seeds must land close to them."""
    mod = _fit_script()
    d, z, los = mod.simulated_readings(runs=6, seed=99)
    p = fit_radio_model(d, z, los)["params"]
    for key, tol in (("p1_los", 1.5), ("p2_los", 1.5), ("p1_nlos", 1.5), ("p2_nlos", 1.5),
                     ("d_th", 3.0)):
        assert abs(p[key] - DEFAULTS[key]) <= tol, (key, p[key], DEFAULTS[key])


def test_calibration_of_a_log_with_heights_uses_3d_distances():
    """A drone 8 m above a source on a 2 m mast: readings drawn from the model with
    3-D distances. The fit on 3-D distances finds the LOS line; the plan distances do
    not (near the source they are up to 6 m short)."""
    from gmfloc.models.radio import RadioSNR
    from gmfloc.radio.calibrate import calibrate_log, source_distances
    from gmfloc.radio.logs import RadioLog

    truth = RadioSNR(pi_los_near=0.999, pi_los_far=0.001, d_th=1e3, R_min=4.0, R_max=4.0,
                     source_height=2.0, outlier_prob=0.0)
    rng = np.random.default_rng(3)
    xy = rng.uniform(-40, 40, (3000, 2))
    pos = np.column_stack([xy, np.full(3000, 8.0)])
    snr = truth.simulate_readings([0.0, 0.0], pos, rng)
    meta = {"sources": {"s": [0.0, 0.0]}, "assignment": {"r1": "s"}}
    log = RadioLog(np.arange(3000.0), ["r1"] * 3000, xy, snr, meta, z=pos[:, 2])
    d, _, _ = source_distances(log, source_height=2.0)
    np.testing.assert_allclose(d, np.hypot(np.hypot(xy[:, 0], xy[:, 1]), 6.0))
    p1, p2, _ = fit_log_distance(d, snr)
    assert p1 == pytest.approx(truth.p1_los, abs=0.5)
    assert p2 == pytest.approx(truth.p2_los, abs=0.8)
    flat_p1, _, _ = fit_log_distance(np.hypot(xy[:, 0], xy[:, 1]), snr)
    assert abs(flat_p1 - truth.p1_los) > 3.0
    cal = calibrate_log(log, source_height=2.0)
    assert cal["model"]["source_height"] == 2.0
    flat = RadioLog(log.t, log.robot, log.xy, log.snr, meta)
    assert "source_height" not in calibrate_log(flat)["model"]
    with pytest.raises(GmflocError, match="source_height"):
        source_distances(log, source_height=float("nan"))


def test_scale_warning_names_readings_no_distance_explains():
    """The default model predicts 9.6 … 65.9 dB from 0.5 to 46 m (± 3√R_max = 17.7 dB):
    readings in dBm (median −62) are flagged, the simulator's own are not; an offset
    state's prior std widens the band (root-sum-square with the noise), the slope's
    prior alone does not reach that far."""
    from gmfloc.models import RadioSNR
    from gmfloc.radio.calibrate import scale_warning

    m = RadioSNR()
    z = np.random.default_rng(0).normal(30.0, 8.0, 500)
    assert scale_warning(m, z, 46.0) is None
    w = scale_warning(m, z - 92.0, 46.0)
    assert w is not None and "below" in w and "--model generic" in w and "(-62.4 dB)" in w
    assert "above" in scale_warning(m, z + 70.0, 46.0)
    assert scale_warning(m, z - 92.0, 46.0, offset_std=25.0) is None
    assert scale_warning(m, z - 92.0, 46.0, slope_std=0.3) is not None
    assert scale_warning(m, np.full(5, np.nan), 46.0) is None  # no readings: nothing to say
    # the band's lower edge: the lower line at 46 m minus 3σ
    p = m.params
    lo = min(p["p1_los"] * np.log10(46.0) + p["p2_los"], p["p1_nlos"] * np.log10(46.0)
             + p["p2_nlos"]) - 3.0 * np.sqrt(p["R_max"])
    assert scale_warning(m, np.full(3, lo + 0.01), 46.0) is None
    assert scale_warning(m, np.full(3, lo - 0.01), 46.0) is not None
