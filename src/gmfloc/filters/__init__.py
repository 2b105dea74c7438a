"""The filters, all on the model protocol, chosen by name.

=========  ==========================================  ==================
name       filter                                      module
=========  ==========================================  ==================
``gmf``    the paper's Gaussian Mixture Filter          :mod:`.gmf`
``pf``     SIR particle filter                          :mod:`.pf`
``pgm-ds`` particle Gaussian mixture, DBSCAN + samples  :mod:`.pgm`
``pgm-du`` particle Gaussian mixture, DBSCAN + UT       :mod:`.pgm`
``ekf``    extended Kalman filter                       :mod:`.ekf`
``ukf``    unscented Kalman filter                      :mod:`.ukf`
=========  ==========================================  ==================
"""

from gmfloc.filters.base import (
    FILTERS,
    Filter,
    Mixture,
    available_filters,
    filter_options,
    make_filter,
    register,
)
from gmfloc.filters.ekf import EKF
from gmfloc.filters.gmf import GMF
from gmfloc.filters.pf import PF
from gmfloc.filters.pgm import PGMDS, PGMDU
from gmfloc.filters.ukf import UKF

__all__ = [
    "EKF",
    "FILTERS",
    "GMF",
    "PF",
    "PGMDS",
    "PGMDU",
    "UKF",
    "Filter",
    "Mixture",
    "available_filters",
    "filter_options",
    "make_filter",
    "register",
]
