"""Exceptions raised by gmfloc.

Every error a user can cause is a :class:`ValueError` subclass whose message
names the argument and what was expected, so callers can catch ``ValueError``.
"""

from __future__ import annotations

import numpy as np


class GmflocError(ValueError):
    """Base class: bad input or a state that cannot be computed."""


class NotPositiveDefiniteError(GmflocError):
    """A covariance that must be symmetric positive definite is not."""


class ShapeError(GmflocError):
    """An array has the wrong shape."""


class OptionError(GmflocError):
    """A filter option is unknown, has a bad value, or an option spec is malformed
    (raised by :mod:`gmfloc.filters.registry`; the message names the option)."""


def one_line(exc: BaseException) -> str:
    """``"Type: message"`` of an exception on one line (whitespace runs collapsed)."""
    msg = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {msg}" if msg else type(exc).__name__


def check_positive_int(name: str, value: object, minimum: int = 1) -> int:
    """``value`` as an int if it is an integer ``>= minimum`` (not a boolean), else a
    :class:`GmflocError` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        what = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"
        raise GmflocError(f"{name}: expected {what}, got {value!r}")
    return int(value)


def check_array(name: str, value: object, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` as a float array of exactly ``shape`` with finite entries, or a
    :class:`ShapeError` naming ``name`` and what was expected."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError(f"{name}: expected numbers of shape {shape}, got {value!r}") from None
    if arr.shape != shape:
        raise ShapeError(f"{name}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ShapeError(f"{name}: contains NaN or inf")
    return arr
