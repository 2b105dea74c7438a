"""gmfloc — Bayesian estimation for robotic radio-source search.

The paper's Gaussian Mixture Filter (GMF: every particle a Gaussian, covariance
bounding by matrix inequality, scaled sample covariance) and the filters it is
compared with (SIR PF, PGM-DS, PGM-DU) plus EKF/UKF baselines, all on one
batched model protocol (:mod:`gmfloc.models`)::

    import numpy as np, gmfloc
    from gmfloc.models import LinearGaussian

    model = LinearGaussian(F=np.eye(2), Q=0.1 * np.eye(2), H=np.eye(2), R=np.eye(2))
    filt = gmfloc.make_filter("gmf", model, n_particles=2000, rng=np.random.default_rng(0))
    filt.initialize(np.zeros(2), np.eye(2))
    filt.predict(1)
    filt.update(1, np.array([0.3, -0.2]))
    mean, cov = filt.estimate()

Importing ``gmfloc`` itself is instant: the names below are loaded on first use
(PEP 562), so that the ``gmfloc`` command reaches its Ctrl-C handling
(:mod:`gmfloc.cli.main`) before the heavy imports (NumPy, SciPy, scikit-learn,
numba) start.
"""

import importlib
from typing import Any

#: the public names and the modules that define them (imported on first use)
_LAZY = {
    "GmflocError": "gmfloc.errors",
    "NotPositiveDefiniteError": "gmfloc.errors",
    "ShapeError": "gmfloc.errors",
    "Filter": "gmfloc.filters",
    "Mixture": "gmfloc.filters",
    "available_filters": "gmfloc.filters",
    "filter_options": "gmfloc.filters",
    "make_filter": "gmfloc.filters",
}

__version__ = "0.1.0"

__all__ = [
    "Filter",
    "GmflocError",
    "Mixture",
    "NotPositiveDefiniteError",
    "ShapeError",
    "__version__",
    "available_filters",
    "filter_options",
    "make_filter",
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'gmfloc' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})
