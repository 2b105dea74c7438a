"""Shared fixtures: a 2-D linear-Gaussian model and an independent exact Kalman filter."""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pytest

from gmfloc.models import LinearGaussian

# A partially observed, rotating 2-D system: only the first coordinate is measured,
# so the second is learnt through the dynamics (a weakly observable case).
F2 = np.array([[0.9, 0.2], [-0.1, 0.8]])
Q2 = np.array([[0.3, 0.05], [0.05, 0.2]])
H2 = np.array([[1.0, 0.0]])
R2 = np.array([[0.5]])
MU0 = np.zeros(2)
P0 = np.diag([2.0, 1.0])


def kalman_reference(F, Q, H, R, mu0, P0, zs, steps):
    """Textbook Kalman filter written independently of gmfloc.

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


@pytest.fixture
def linear2d():
    """The 2-D model, 50 steps of data simulated from seed 100 and the exact posterior."""
    model = LinearGaussian(F2, Q2, H2, R2)
    _, z = model.simulate(np.random.default_rng(100), [1.0, -1.0], 50)
    zs = [None] + [z[k] for k in range(1, 51)]
    means, covs = kalman_reference(F2, Q2, H2, R2, MU0, P0, zs, 50)
    return model, zs, means, covs


def run_filter(filt, zs, steps, mu0=MU0, cov0=P0):
    """Initialise and run a filter over ``steps``; return the estimates per step."""
    filt.initialize(mu0, cov0)
    out = []
    for k in range(1, steps + 1):
        filt.predict(k)
        filt.update(k, zs[k])
        out.append(filt.estimate())
    return out


def run_cli(argv) -> tuple[int, str, str]:
    """``gmfloc.cli.main(argv)`` in this process with stdout and stderr captured:
    ``(exit status, stdout, stderr)``; arguments are converted with ``str``."""
    from gmfloc.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()
