"""The shared filter APIs: ``log_evidence``, ``set_bounds`` / ``bounds``, ``rejuvenate``;
and consistency against the exact Kalman filter (the GMF's MI-bound order, PGM-DS's
innovation form, the PF's roughening).

Evidence: on the 2-D linear-Gaussian model of ``oracles.py`` the exact one-step
predictive ``log N(z; H x⁻, H P⁻ Hᵀ + R)``. The EKF and UKF equal it to 1e-9 at every
step; the sampling filters (N = 4000) agree to Monte Carlo error: every step within
0.3 nats and the 50-step sum (the log marginal likelihood) within 1 nat — the
measured deviations are ≤ 0.13 nats per step (GMF, PF, PGM) and ≤ 0.3 summed.
"""

from __future__ import annotations

import numpy as np
import pytest

import gmfloc
from gmfloc.errors import GmflocError
from gmfloc.filters import run_filter
from gmfloc.models import LinearGaussian
from oracles import F2, H2, MU0, P0, Q2, R2

SAMPLING = {"gmf": {}, "pf": {}, "pgm-ds": {"eps": 0.5}, "pgm-du": {"eps": 0.5}}
ALL = {**SAMPLING, "ekf": {}, "ukf": {}}


def kalman_evidence(zs, steps):
    """The exact ``log p(z_k | z_{1:k−1})`` per step (NaN without a reading)."""
    x, P = MU0.copy(), P0.copy()
    out = []
    for k in range(1, steps + 1):
        x, P = F2 @ x, F2 @ P @ F2.T + Q2
        if zs[k] is None:
            out.append(np.nan)
            continue
        S = H2 @ P @ H2.T + R2
        nu = zs[k] - H2 @ x
        out.append(float(-0.5 * (nu @ np.linalg.solve(S, nu) + np.log(np.linalg.det(S))
                                 + len(nu) * np.log(2 * np.pi))))
        K = P @ H2.T @ np.linalg.inv(S)
        x, P = x + K @ nu, (np.eye(2) - K @ H2) @ P
    return np.array(out)


def run_evidence(name, opts, zs, steps, N=4000, seed=1):
    filt = gmfloc.make_filter(name, LinearGaussian(F2, Q2, H2, R2), n_particles=N,
                              rng=np.random.default_rng(seed), **opts)
    run = run_filter(filt, [(zs[k], None) for k in range(1, steps + 1)], prior=(MU0, P0))
    return run.log_evidence


@pytest.mark.parametrize("name", ["ekf", "ukf"])
def test_kalman_filters_evidence_is_exact(name, linear2d):
    _, zs, _, _ = linear2d
    zs = list(zs)
    zs[7] = None  # a predict-only step: NaN evidence
    got = run_evidence(name, {}, zs, 30)
    ref = kalman_evidence(zs, 30)
    assert np.isnan(got[6]) and np.isnan(ref[6])
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", list(SAMPLING))
def test_sampling_filters_evidence_within_monte_carlo_error(name, linear2d):
    _, zs, _, _ = linear2d
    got = run_evidence(name, SAMPLING[name], zs, 50)
    ref = kalman_evidence(zs, 50)
    assert np.max(np.abs(got - ref)) < 0.3
    assert abs(np.sum(got - ref)) < 1.0


def test_evidence_nan_before_update_and_after_predict(linear2d):
    model, zs, _, _ = linear2d
    for name, opts in ALL.items():
        filt = gmfloc.make_filter(name, model, n_particles=50, rng=np.random.default_rng(0),
                                  **opts)
        filt.initialize(MU0, P0)
        assert np.isnan(filt.log_evidence)
        filt.step(1, zs[1])
        assert np.isfinite(filt.log_evidence)
        filt.predict(2)
        assert np.isnan(filt.log_evidence)


# --- consistency against the exact Kalman filter ---------------------------------------
def final_cov_ratio(name, opts, linear2d, steps=50, N=4000):
    model, zs, _, covs = linear2d
    filt = gmfloc.make_filter(name, model, n_particles=N, rng=np.random.default_rng(1), **opts)
    run = run_filter(filt, [(zs[k], None) for k in range(1, steps + 1)], prior=(MU0, P0))
    return np.diag(run.cov[-1]) / np.diag(covs[steps - 1])


def test_gmf_physical_order_keeps_the_process_noise(linear2d):
    """With noise-free mean propagation the paper's order collapses every component to
    ``h² Ĉ`` of means that never spread: the covariance goes to ~0 (ratio < 0.01); the
    physical order stays within 10 % of the Kalman covariance."""
    phys = final_cov_ratio("gmf", {"mean_noise": False}, linear2d)
    paper = final_cov_ratio("gmf", {"mean_noise": False, "mi_bound_order": "paper"}, linear2d)
    assert np.all(np.abs(phys - 1.0) < 0.1), phys
    assert np.all(paper < 0.01), paper


def test_gmf_physical_order_with_mean_noise_within_10_percent(linear2d):
    ratio = final_cov_ratio("gmf", {}, linear2d)
    assert np.all(np.abs(ratio - 1.0) < 0.1), ratio


def test_pgm_ds_consistent_default_matches_kalman_and_reference_is_too_wide(linear2d):
    """The reference form counts R twice: the measured coordinate's variance is ~50 %
    too large (here H P⁻ Hᵀ ≈ R); the default is within 10 %."""
    assert gmfloc.filter_options("pgm-ds")["innovation"] == "consistent"
    ok = final_cov_ratio("pgm-ds", {"eps": 0.5}, linear2d)
    ref = final_cov_ratio("pgm-ds", {"eps": 0.5, "innovation": "reference"}, linear2d)
    assert np.all(np.abs(ok - 1.0) < 0.1), ok
    assert 1.3 < ref[0] < 1.7, ref


def test_pf_roughen_widens_but_stays_close(linear2d):
    """Roughening with c = 1 adds h_opt² Σ̂ per resampling: within 15 % of the Kalman
    covariance, never below the plain PF's."""
    plain = final_cov_ratio("pf", {}, linear2d)
    rough = final_cov_ratio("pf", {"roughen": 1.0}, linear2d)
    assert np.all(np.abs(rough - 1.0) < 0.15), rough
    assert np.all(rough >= plain - 0.02)


def test_pf_roughen_zero_is_the_plain_pf(linear2d):
    model, zs, _, _ = linear2d
    runs = []
    for opts in ({}, {"roughen": 0.0}):
        filt = gmfloc.make_filter("pf", model, n_particles=300, rng=np.random.default_rng(5),
                                  ess_threshold=1.0, **opts)
        runs.append(run_filter(filt, [(zs[k], None) for k in range(1, 20)], prior=(MU0, P0)))
    np.testing.assert_array_equal(runs[0].mean, runs[1].mean)


def test_pf_roughen_keeps_a_static_cloud_diverse():
    """A static source (Q = 0) with exact readings: without roughening the cloud collapses
    onto a few distinct particles; roughening keeps them all distinct."""
    model = LinearGaussian(np.eye(2), np.zeros((2, 2)), np.eye(2), 0.01 * np.eye(2))
    distinct = {}
    for c in (0.0, 0.5):
        filt = gmfloc.make_filter("pf", model, n_particles=500, rng=np.random.default_rng(2),
                                  roughen=c)
        filt.initialize(np.zeros(2), np.eye(2))
        for k in range(1, 40):
            filt.step(k, np.array([0.3, -0.2]))
        distinct[c] = len(np.unique(filt.belief.means[:, 0]))
    assert distinct[0.0] < 100
    assert distinct[0.5] == 500


# --- bounds ----------------------------------------------------------------------------
LO, HI = np.array([-0.5, -0.4]), np.array([0.6, 0.5])


@pytest.mark.parametrize("name", list(ALL))
def test_nothing_ever_leaves_the_box(name, linear2d):
    """Property: over a run whose truth wanders outside the box, every particle /
    component mean and every estimate stays inside it, the prior draws included."""
    model, zs, _, _ = linear2d
    filt = gmfloc.make_filter(name, model, n_particles=400, rng=np.random.default_rng(3),
                              **ALL[name])
    assert filt.bounds is None
    filt.set_bounds(LO, HI)
    lo, hi = filt.bounds
    np.testing.assert_array_equal(lo, LO)
    np.testing.assert_array_equal(hi, HI)
    filt.initialize(MU0, P0)

    def inside(x):
        return np.all(x >= LO) and np.all(x <= HI)

    means = filt.particles.means if name.startswith("pgm") else filt.belief.means
    assert inside(means)
    for k in range(1, 30):
        filt.predict(k)
        assert inside(filt.belief.means) and inside(filt.estimate()[0])
        filt.update(k, zs[k])
        assert inside(filt.belief.means) and inside(filt.estimate()[0])
        if name.startswith("pgm"):
            assert inside(filt.particles.means)
        if k == 15:
            filt.rejuvenate(0.3, np.array([2.0, 2.0]), np.eye(2))
            assert inside(filt.belief.means) and inside(filt.estimate()[0])
    filt.set_bounds(None, None)
    assert filt.bounds is None


def test_set_bounds_applies_at_once_and_checks_input():
    model = LinearGaussian(F2, Q2, H2, R2)
    filt = gmfloc.make_filter("pf", model, n_particles=200, rng=np.random.default_rng(0))
    filt.initialize(MU0, 4 * P0)
    filt.set_bounds([0.0, -np.inf], [np.inf, 0.0])
    x = filt.belief.means
    assert x[:, 0].min() >= 0.0 and x[:, 1].max() <= 0.0
    with pytest.raises(GmflocError, match="lower"):
        filt.set_bounds([1.0, 0.0], [0.0, 1.0])
    with pytest.raises(GmflocError, match="NaN"):
        filt.set_bounds([np.nan, 0.0], [1.0, 1.0])
    with pytest.raises(GmflocError, match="shape"):
        filt.set_bounds([0.0], [1.0])


# --- rejuvenate ------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["pf", "gmf"])
def test_rejuvenate_replaces_the_lowest_weight_fraction(name, linear2d):
    model, zs, _, _ = linear2d
    filt = gmfloc.make_filter(name, model, n_particles=200, rng=np.random.default_rng(4),
                              **({"resample": "ess"} if name == "gmf" else {}))
    filt.initialize(MU0, P0)
    filt.step(1, zs[1])
    before = filt.belief
    lowest = np.argsort(before.log_w, kind="stable")[:50]
    state = filt.rng.bit_generator.state
    filt.rejuvenate(0.25, np.array([10.0, 10.0]), 0.01 * np.eye(2))
    after = filt.belief
    moved = np.flatnonzero(np.any(after.means != before.means, axis=1))
    np.testing.assert_array_equal(np.sort(moved), np.sort(lowest))
    assert np.all(np.abs(after.means[moved] - 10.0) < 1.0)
    assert abs(np.exp(after.log_w).sum() - 1.0) < 1e-12
    np.testing.assert_allclose(after.log_w[moved], after.log_w[moved][0])
    assert filt.rng.bit_generator.state != state  # drawn with the filter's own generator


@pytest.mark.parametrize("name", ["pf", "gmf", "pgm-ds"])
def test_rejuvenate_with_a_weight(name, linear2d):
    """``weight=w``: the re-drawn components share ``w`` of the weight and the others keep
    their proportions in ``1 − w`` (PGM: a share ``w`` of its equal particles)."""
    model, zs, _, _ = linear2d
    filt = gmfloc.make_filter(name, model, n_particles=200, rng=np.random.default_rng(4),
                              **({"eps": 0.5} if name == "pgm-ds" else {}))
    filt.initialize(MU0, P0)
    filt.step(1, zs[1])
    before = filt.belief
    filt.rejuvenate(0.5, np.array([10.0, 10.0]), 0.01 * np.eye(2), weight=0.05)
    after = filt.belief
    far = np.linalg.norm(after.means - 10.0, axis=1) < 1.0
    w = np.exp(after.log_w)
    assert abs(w.sum() - 1.0) < 1e-12
    np.testing.assert_allclose(w[far].sum(), 0.05, rtol=1e-9 if name != "pgm-ds" else 0.05)
    if name != "pgm-ds":
        assert far.sum() == 100
        kept = ~far
        wb = np.exp(before.log_w[kept] - np.logaddexp.reduce(before.log_w[kept]))
        np.testing.assert_allclose(w[kept], 0.95 * wb, rtol=1e-9)
    for bad in (0.0, 1.0, -0.1, True, "x"):
        with pytest.raises(GmflocError, match="weight"):
            filt.rejuvenate(0.5, MU0, P0, weight=bad)


def test_rejuvenate_is_reproducible_and_pgm_mixes_in_the_prior(linear2d):
    model, zs, _, _ = linear2d
    out = []
    for _ in range(2):
        filt = gmfloc.make_filter("pgm-ds", model, n_particles=300,
                                  rng=np.random.default_rng(6), eps=0.5)
        filt.initialize(MU0, P0)
        filt.step(1, zs[1])
        C = filt.n_components
        filt.rejuvenate(0.2, np.array([5.0, 5.0]), np.eye(2))
        mix = filt.belief
        assert len(mix) == C + 1
        np.testing.assert_allclose(np.exp(mix.log_w[-1]), 0.2)
        assert abs(np.exp(mix.log_w).sum() - 1.0) < 1e-12
        x = filt.particles.means
        assert np.sum(np.linalg.norm(x - 5.0, axis=1) < 4.0) >= 60
        out.append(x)
    np.testing.assert_array_equal(out[0], out[1])


def test_single_gaussian_rejuvenate_takes_the_mixture_s_moments(linear2d):
    """EKF/UKF: ``(1 − f) N(x, P) + f N(m, C)`` moment-matched, ``f`` the weight or else
    the fraction."""
    model, zs, _, _ = linear2d
    for name in ("ekf", "ukf"):
        for weight, f in ((None, 0.5), (0.1, 0.1)):
            filt = gmfloc.make_filter(name, model)
            filt.initialize(MU0, P0)
            filt.step(1, zs[1])
            x, P = filt.estimate()
            m, C = np.array([3.0, -1.0]), 2 * np.eye(2)
            filt.rejuvenate(0.5, m, C, weight=weight)
            x1, P1 = filt.estimate()
            d = m - x
            np.testing.assert_allclose(x1, (1 - f) * x + f * m)
            np.testing.assert_allclose(P1, (1 - f) * P + f * C + f * (1 - f) * np.outer(d, d))
            assert np.all(np.linalg.eigvalsh(P1) > 0)


def test_rejuvenate_bad_input(linear2d):
    model, _, _, _ = linear2d
    filt = gmfloc.make_filter("pf", model, n_particles=20, rng=np.random.default_rng(0))
    with pytest.raises(GmflocError, match="initialize"):
        filt.rejuvenate(0.1, MU0, P0)
    filt.initialize(MU0, P0)
    for bad in (0.0, 1.5, True, float("nan")):
        with pytest.raises(GmflocError, match="fraction"):
            filt.rejuvenate(bad, MU0, P0)
    with pytest.raises(GmflocError):
        filt.rejuvenate(0.1, MU0, -np.eye(2))


def test_the_studies_record_the_total_log_evidence():
    """The tricyclist run and its summary, and a localisation's summary, carry
    ``Σ_k log p(z_k | z_{1:k−1})``: on the EKF it is the sum of the per-step evidences."""
    import gmfloc.studies.tricyclist as tri
    from gmfloc.radio.localize import localize_track, summarize_localization
    from gmfloc.radio.logs import Track
    from gmfloc.studies.montecarlo import run_seed

    run = tri.tricyclist_run(0, run_seed(3, 0), filters=("ekf",), n_particles=10,
                             options=tri.resolve_options(["ekf"]))
    ev = run["filters"]["ekf"]["log_evidence"]
    assert np.isfinite(ev) and ev < 0
    assert tri.summarize([run])["filters"]["ekf"]["log_evidence"] == pytest.approx(ev)
    t = np.arange(20.0)
    xy = np.column_stack([t, np.zeros(20)])
    snr = np.where(t % 4 == 3, np.nan, 40.0 - t)
    res = localize_track(Track("r", t, xy, snr, None), "ekf", 1, None,
                         (np.array([5.0, 5.0]), 100.0 * np.eye(2)))
    per_step = res["log_evidence"]
    assert np.isnan(per_step[~np.isfinite(snr)]).all()
    assert np.isfinite(per_step[np.isfinite(snr)]).all()
    assert summarize_localization(res)["log_evidence"] == pytest.approx(np.nansum(per_step))
