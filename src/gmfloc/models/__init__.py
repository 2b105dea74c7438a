"""System models on one batched protocol (see :mod:`gmfloc.models.base`)."""

from gmfloc.models.base import Model, wrap_angle
from gmfloc.models.linear import LinearGaussian
from gmfloc.models.tricyclist import Tricyclist

__all__ = ["LinearGaussian", "Model", "Tricyclist", "wrap_angle"]
