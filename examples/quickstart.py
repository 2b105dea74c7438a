"""Quick start: the six gmfloc filters on a linear-Gaussian model, against the exact Kalman filter.

Run with ``.venv/bin/python examples/quickstart.py`` once ``make demo`` (or ``make test``)
has created ``.venv`` — ``make demo`` itself runs ``gmfloc demo``, not this file. On this
model the Kalman filter is the exact Bayes posterior, so each filter's distance from it is
its approximation error: EKF and UKF are exact (0.0 %); the PF is within a few Monte
Carlo standard errors; PGM-DS/DU collapse to one Gaussian here and are close; GMF's
covariance is some 10–15 % off at N = 3000 — the known bias of its kernel step (its
variances run high; ``docs/filters.md``, "Known bias", measured by
``scripts/gmf_linear_bias.py``), not Monte Carlo error. Prints one line per filter: the
largest error over the 50 steps of the mean (in Kalman posterior σ) and of the
covariance (relative, Frobenius norm).
"""

from __future__ import annotations

import time

import numpy as np

import gmfloc
from gmfloc.models import LinearGaussian

STEPS, N = 50, 3000
model = LinearGaussian(
    F=[[0.9, 0.2], [-0.1, 0.8]],  # a damped rotation
    Q=[[0.3, 0.05], [0.05, 0.2]],
    H=[[1.0, 0.0]],  # only the first coordinate is measured
    R=[[0.5]],
)
truth, z = model.simulate(np.random.default_rng(100), x0=[1.0, -1.0], steps=STEPS)
mu0, P0 = np.zeros(2), np.diag([2.0, 1.0])

kf = gmfloc.make_filter("ekf", model)  # exact on a linear model
kf.initialize(mu0, P0)
exact = []
for k in range(1, STEPS + 1):
    kf.step(k, z[k])
    exact.append(kf.estimate())

print(f"{'filter':8s} {'max |mean - KF| / sd':>22s} {'max cov err':>12s} {'mixtures':>9s} "
      f"{'ms/step':>8s}")
for name in gmfloc.available_filters():
    options = {"eps": 0.5} if name.startswith("pgm") else {}
    filt = gmfloc.make_filter(name, model, n_particles=N, rng=np.random.default_rng(1), **options)
    filt.initialize(mu0, P0)
    mean_err = cov_err = 0.0
    t0 = time.perf_counter()
    for k in range(1, STEPS + 1):
        filt.predict(k)
        filt.update(k, z[k])  # z[k] = None would mean "no measurement": predict only
        mean, cov = filt.estimate()
        kf_mean, kf_cov = exact[k - 1]
        mean_err = max(mean_err, float(np.max(np.abs(mean - kf_mean) / np.sqrt(np.diag(kf_cov)))))
        cov_err = max(cov_err, float(np.linalg.norm(cov - kf_cov) / np.linalg.norm(kf_cov)))
    ms = 1e3 * (time.perf_counter() - t0) / STEPS
    print(f"{name:8s} {mean_err:22.3f} {cov_err:12.1%} {filt.n_components:9d} {ms:8.2f}")
