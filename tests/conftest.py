"""Shared fixtures. Exact references are in oracles.py, helpers in support.py."""

from __future__ import annotations

import numpy as np
import pytest

from gmfloc.models import LinearGaussian
from oracles import F2, H2, MU0, P0, Q2, R2, kalman_reference


@pytest.fixture
def linear2d():
    """The 2-D model of oracles.py, 50 steps of data simulated from seed 100 and the
    exact posterior."""
    model = LinearGaussian(F2, Q2, H2, R2)
    _, z = model.simulate(np.random.default_rng(100), [1.0, -1.0], 50)
    zs = [None] + [z[k] for k in range(1, 51)]
    means, covs = kalman_reference(F2, Q2, H2, R2, MU0, P0, zs, 50)
    return model, zs, means, covs
