"""Exceptions raised by gmfloc.

Every error a user can cause is a :class:`ValueError` subclass whose message
names the argument and what was expected, so callers can catch ``ValueError``.
"""

from __future__ import annotations


class GmflocError(ValueError):
    """Base class: bad input or a state that cannot be computed."""


class NotPositiveDefiniteError(GmflocError):
    """A covariance that must be symmetric positive definite is not."""


class ShapeError(GmflocError):
    """An array has the wrong shape."""
