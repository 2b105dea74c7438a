"""filter_step / run_filter: the one loop, bit-identical to a hand-written one."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from gmfloc.errors import GmflocError
from gmfloc.filters import FilterRun, StepResult, filter_step, make_filter, run_filter
from oracles import MU0, P0

NAMES = ["gmf", "pf", "pgm-ds", "pgm-du", "ekf", "ukf"]
CAPTURE = (1, 4, 9)


def make(name, model, seed=7):
    opts = {"eps": 0.5} if name.startswith("pgm") else {}
    return make_filter(name, model, n_particles=200, rng=np.random.default_rng(seed), **opts)


def with_gaps(zs, K):
    """The measurements of steps 1 … K, every third one missing (None)."""
    return [None if k % 3 == 0 else zs[k] for k in range(1, K + 1)]


def hand_loop(filt, zs, capture):
    """The loop every caller wrote before run_filter existed."""
    filt.initialize(MU0, P0)
    means, covs, ncomp, beliefs = [], [], [], {}
    for k, z in enumerate(zs, start=1):
        filt.predict(k)
        if z is not None:
            filt.update(k, z, context=None)
        m, P = filt.estimate()
        means.append(m)
        covs.append(P)
        ncomp.append(filt.n_components)
        if k in capture:
            b = filt.belief
            beliefs[k] = (b.log_w.copy(), b.means.copy(),
                          None if b.covs is None else b.covs.copy())
    return np.array(means), np.array(covs), np.array(ncomp), beliefs


@pytest.mark.parametrize("name", NAMES)
def test_run_filter_equals_the_hand_written_loop_to_the_bit(name, linear2d):
    model, zs, _, _ = linear2d
    K = 15
    z_k = with_gaps(zs, K)
    m_ref, c_ref, n_ref, b_ref = hand_loop(make(name, model), z_k, CAPTURE)
    filt = make(name, model)
    run = run_filter(filt, [(z, None) for z in z_k], prior=(MU0, P0), capture=CAPTURE)
    assert isinstance(run, FilterRun) and len(run) == K
    np.testing.assert_array_equal(run.k, np.arange(1, K + 1))
    assert run.mean.shape == (K, 2) and run.cov.shape == (K, 2, 2)
    assert np.array_equal(run.mean, m_ref) and np.array_equal(run.cov, c_ref)
    assert np.array_equal(run.n_components, n_ref)
    np.testing.assert_array_equal(run.measured, [k % 3 != 0 for k in range(1, K + 1)])
    assert run.seconds.shape == (K,) and np.all(run.seconds >= 0)
    assert sorted(run.beliefs) == list(CAPTURE)
    for k in CAPTURE:
        lw, mu, cov = b_ref[k]
        b = run.beliefs[k]
        assert np.array_equal(b.log_w, lw) and np.array_equal(b.means, mu)
        assert (b.covs is None and cov is None) or np.array_equal(b.covs, cov)
    # the snapshots are copies: the filter's later steps did not change them
    if name in ("gmf", "pf"):
        assert not np.array_equal(run.beliefs[1].means, filt.belief.means)


def test_estimate_false_draws_the_same_numbers_and_records_no_estimate(linear2d):
    model, zs, _, _ = linear2d
    steps = [(z, None) for z in with_gaps(zs, 12)]
    a, b = make("gmf", model), make("gmf", model)
    ra = run_filter(a, steps, prior=(MU0, P0))
    rb = run_filter(b, steps, prior=(MU0, P0), estimate=False)
    assert rb.mean is None and rb.cov is None
    assert np.array_equal(ra.n_components, rb.n_components)
    assert np.array_equal(a.belief.means, b.belief.means)
    assert np.array_equal(a.belief.covs, b.belief.covs)
    assert a.rng.bit_generator.state == b.rng.bit_generator.state


def test_run_filter_continues_an_initialised_filter_from_first(linear2d):
    model, zs, _, _ = linear2d
    ref = make("pf", model)
    ref.initialize(MU0, P0)
    for k in range(1, 6):
        ref.step(k, zs[k])
    m_ref, c_ref = ref.estimate()
    filt = make("pf", model)
    run_filter(filt, [(zs[k], None) for k in range(1, 4)], prior=(MU0, P0))
    run = run_filter(filt, [(zs[k], None) for k in (4, 5)], first=4, capture=[5])
    np.testing.assert_array_equal(run.k, [4, 5])
    assert np.array_equal(run.mean[-1], m_ref) and np.array_equal(run.cov[-1], c_ref)
    assert list(run.beliefs) == [5]


def test_run_filter_needs_an_initialised_filter(linear2d):
    model, zs, _, _ = linear2d
    with pytest.raises(GmflocError, match="initialize"):
        run_filter(make("ekf", model), [(zs[1], None)])


def test_filter_step_times_its_calls_with_the_given_clock(linear2d):
    model, zs, _, _ = linear2d
    filt = make("ekf", model)
    filt.initialize(MU0, P0)
    ticks = itertools.count(10.0, 0.25)
    res = filter_step(filt, 1, zs[1], clock=lambda: next(ticks))
    assert isinstance(res, StepResult)
    assert res.seconds == 0.25 and res.k == 1 and res.measured and res.n_components == 1
    ref = make("ekf", model)
    ref.initialize(MU0, P0)
    ref.step(1, zs[1])
    m, P = ref.estimate()
    assert np.array_equal(res.mean, m) and np.array_equal(res.cov, P)
    res2 = filter_step(filt, 2, None, estimate=False, clock=lambda: next(ticks))
    assert res2.mean is None and res2.cov is None and not res2.measured
    assert res2.seconds == 0.25


def test_a_step_with_no_channel_measured_counts_as_not_measured():
    from gmfloc.models.tricyclist import P0 as P0_TRI
    from gmfloc.models.tricyclist import Tricyclist

    model = Tricyclist()
    _, zs = model.simulate(np.random.default_rng(0))
    mean = model.initial_mean(np.random.default_rng(1))
    assert len(model.channels(2, None)) == 0 and len(model.channels(1, None)) == 1
    filt = make_filter("ekf", model)
    filt.initialize(mean, P0_TRI)
    filter_step(filt, 1, zs[1])
    res = filter_step(filt, 2, np.empty(0))  # passed on; the filter skips the update
    assert not res.measured and res.mean.shape == (7,)


def test_run_filter_sums_to_the_clock_of_each_step(linear2d):
    model, zs, _, _ = linear2d
    ticks = itertools.count(0.0, 0.5)
    run = run_filter(make("ukf", model), [(zs[k], None) for k in range(1, 5)],
                     prior=(MU0, P0), clock=lambda: next(ticks))
    np.testing.assert_array_equal(run.seconds, [0.5] * 4)
