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


def real_data_missing() -> list[str]:
    """The real data sets not in :func:`gmfloc.radio.datasets.data_root`."""
    from gmfloc.radio.datasets import DATASETS, data_root

    root = data_root()
    return [n for n in DATASETS if not (root / n).is_dir()]


def pytest_runtest_setup(item):
    """A test marked ``real_data`` needs the real data sets: without them it is skipped
    with the command that fetches them, or fails where ``GMFLOC_REQUIRE_REAL_DATA=1``
    (CI: missing data must not pass silently)."""
    if item.get_closest_marker("real_data") is None:
        return
    missing = real_data_missing()
    if not missing:
        return
    import os

    from gmfloc.radio.datasets import data_root

    reason = (f"real data missing under {data_root()}: {', '.join(missing)} "
              "(run 'gmfloc data fetch', or set GMFLOC_REAL_DATA)")
    if os.environ.get("GMFLOC_REQUIRE_REAL_DATA", "").strip() == "1":
        pytest.fail(reason + "; GMFLOC_REQUIRE_REAL_DATA=1", pytrace=False)
    pytest.skip(reason)
