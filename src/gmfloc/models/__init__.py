"""System models on one batched protocol (see :mod:`gmfloc.models.protocol`)."""

from gmfloc.models.linear import LinearGaussian
from gmfloc.models.offset import WithOffset
from gmfloc.models.protocol import Branch, Model, check_model, wrap_angle
from gmfloc.models.radio import RadioSNR
from gmfloc.models.tricyclist import Tricyclist

__all__ = [
    "Branch",
    "LinearGaussian",
    "Model",
    "RadioSNR",
    "Tricyclist",
    "WithOffset",
    "check_model",
    "wrap_angle",
]
