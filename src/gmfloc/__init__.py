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
"""

from gmfloc.errors import GmflocError, NotPositiveDefiniteError, ShapeError
from gmfloc.filters import Filter, Mixture, available_filters, filter_options, make_filter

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
