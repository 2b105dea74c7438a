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

Option declarations: :mod:`.options`; registry, validation and ``FILTER.KEY=VALUE``
parsing: :mod:`.registry`; the run loop (:func:`run_filter`, :func:`filter_step`): :mod:`.run`.
"""

from gmfloc.filters.base import Filter, Mixture, SingleGaussian
from gmfloc.filters.ekf import EKF, EKFOptions
from gmfloc.filters.gmf import GMF, GMFOptions
from gmfloc.filters.options import FilterOptions, Range, option
from gmfloc.filters.pf import PF, PFOptions
from gmfloc.filters.pgm import PGMDS, PGMDU, PGMDSOptions, PGMDUOptions, PGMOptions
from gmfloc.filters.registry import (
    FILTERS,
    available_filters,
    check_setup,
    filter_options,
    is_deterministic,
    make_filter,
    options_table,
    options_type,
    parse_option,
    parse_options,
    register,
    resolve_options,
    validate_options,
)
from gmfloc.filters.run import FilterRun, StepResult, filter_step, run_filter
from gmfloc.filters.ukf import UKF, UKFOptions

__all__ = [
    "EKF",
    "FILTERS",
    "GMF",
    "PF",
    "PGMDS",
    "PGMDU",
    "UKF",
    "EKFOptions",
    "Filter",
    "FilterOptions",
    "FilterRun",
    "GMFOptions",
    "Mixture",
    "PFOptions",
    "PGMDSOptions",
    "PGMDUOptions",
    "PGMOptions",
    "Range",
    "SingleGaussian",
    "StepResult",
    "UKFOptions",
    "available_filters",
    "check_setup",
    "filter_options",
    "filter_step",
    "is_deterministic",
    "make_filter",
    "option",
    "options_table",
    "options_type",
    "parse_option",
    "parse_options",
    "register",
    "resolve_options",
    "run_filter",
    "validate_options",
]
