"""A long radio run with GMF stays finite, normalised and flat in memory (issue: reliability).

The default suite runs 2 000 steps; ``pytest -m slow`` runs 20 000.
"""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from gmfloc import make_filter
from gmfloc.models import RadioSNR


def long_run(steps: int, n: int = 300, seed: int = 0) -> dict[str, float]:
    """GMF over ``steps`` steps of a robot circling a source, readings from the model with
    every 5th missing and a burst of absurd readings; returns memory and health figures."""
    rng = np.random.default_rng(seed)
    model = RadioSNR()
    src = np.array([12.0, -4.0])
    k = np.arange(1, steps + 1)
    robot = np.c_[25 * np.cos(k / 40.0), 18 * np.sin(k / 55.0)]
    z = model.simulate_readings(src, robot, rng)
    z[k % 5 == 0] = np.nan  # no reading: predict only
    z[(k > steps // 2) & (k <= steps // 2 + 20)] = 150.0  # a burst of impossible readings
    filt = make_filter("gmf", model, n, rng=np.random.default_rng(seed + 1),
                       resample="ess", mean_noise=False, weight_cov="S")
    filt.initialize([0.0, 0.0], 900.0 * np.eye(2))
    tracemalloc.start()
    peaks = []
    worst_err = 0.0
    for i in range(steps):
        filt.predict(i + 1)
        filt.update(i + 1, None if np.isnan(z[i]) else z[i], context=robot[i])
        mean, cov = filt.estimate()
        b = filt.belief
        assert np.all(np.isfinite(mean)) and np.all(np.isfinite(cov)), i
        assert abs(np.exp(b.log_w).sum() - 1.0) < 1e-9, i
        np.linalg.cholesky(cov)  # SPD
        if i % 200 == 199:
            peaks.append(tracemalloc.get_traced_memory()[0])
        if i > steps // 2 + 200:
            worst_err = max(worst_err, float(np.linalg.norm(mean - src)))
    tracemalloc.stop()
    return {"first_mb": peaks[1] / 2**20, "last_mb": peaks[-1] / 2**20, "worst_err_m": worst_err}


def check(res: dict[str, float]) -> None:
    # memory held after the warm-up stays flat (no growth with the number of steps)
    assert res["last_mb"] < res["first_mb"] + 1.0, res
    # and the filter recovered from the burst: tracking again within a few metres
    assert res["worst_err_m"] < 15.0, res


def test_gmf_2000_steps_finite_and_flat():
    check(long_run(2000))


@pytest.mark.slow
def test_gmf_20000_steps_finite_and_flat():
    check(long_run(20000))
