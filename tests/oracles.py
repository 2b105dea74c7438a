"""Exact references the filters are tested against, written independently of gmfloc.

A partially observed, rotating 2-D linear-Gaussian system (only the first
coordinate is measured, so the second is learnt through the dynamics: a weakly
observable case) and a textbook Kalman filter, which on such a model is the exact
Bayes filter.
"""

from __future__ import annotations

import numpy as np

F2 = np.array([[0.9, 0.2], [-0.1, 0.8]])
Q2 = np.array([[0.3, 0.05], [0.05, 0.2]])
H2 = np.array([[1.0, 0.0]])
R2 = np.array([[0.5]])
MU0 = np.zeros(2)
P0 = np.diag([2.0, 1.0])


def kalman_reference(F, Q, H, R, mu0, P0, zs, steps):
    """Textbook Kalman filter.

    ``zs[k]`` is the measurement of step k or None. Returns lists of means and
    covariances for k = 1 … steps.
    """
    x, P = np.array(mu0, float), np.array(P0, float)
    means, covs = [], []
    for k in range(1, steps + 1):
        x = F @ x
        P = F @ P @ F.T + Q
        if zs[k] is not None:
            S = H @ P @ H.T + R
            K = P @ H.T @ np.linalg.inv(S)
            x = x + K @ (zs[k] - H @ x)
            P = (np.eye(len(x)) - K @ H) @ P
        means.append(x.copy())
        covs.append(P.copy())
    return means, covs


def estimates_over(filt, zs, steps, mu0=MU0, cov0=P0):
    """Initialise ``filt`` and run it by hand (predict, update, estimate) over
    ``steps``: the estimates per step, independent of :func:`gmfloc.filters.run_filter`."""
    filt.initialize(mu0, cov0)
    out = []
    for k in range(1, steps + 1):
        filt.predict(k)
        filt.update(k, zs[k])
        out.append(filt.estimate())
    return out
