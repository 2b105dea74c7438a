"""Performance yardsticks computed from a model, not from a filter: the posterior
Cramér–Rao bound (:mod:`gmfloc.metrics.pcrb`)."""

from gmfloc.metrics.pcrb import PCRB, measurement_information, pcrb, prediction_information

__all__ = ["PCRB", "measurement_information", "pcrb", "prediction_information"]
