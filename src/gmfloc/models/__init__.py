"""System models on one batched protocol (see :mod:`gmfloc.models.base`)."""

from gmfloc.models.base import Model, check_model, wrap_angle
from gmfloc.models.linear import LinearGaussian
from gmfloc.models.tricyclist import Tricyclist

__all__ = ["LinearGaussian", "Model", "Tricyclist", "check_model", "wrap_angle"]
