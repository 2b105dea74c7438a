"""System models on one batched protocol (see :mod:`gmfloc.models.protocol`)."""

from gmfloc.models.linear import LinearGaussian
from gmfloc.models.offset import WithOffset
from gmfloc.models.protocol import Branch, Model, check_model, wrap_angle
from gmfloc.models.radio import SNR_RANGE, RadioContext, RadioSNR
from gmfloc.models.slope import WithSlope
from gmfloc.models.tricyclist import Tricyclist

__all__ = [
    "SNR_RANGE",
    "Branch",
    "LinearGaussian",
    "Model",
    "RadioContext",
    "RadioSNR",
    "Tricyclist",
    "WithOffset",
    "WithSlope",
    "check_model",
    "wrap_angle",
]
