"""Input checks of the radio figures: each raises :class:`~gmfloc.errors.GmflocError`
(a ``ValueError``) naming the argument, before anything is drawn.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from gmfloc.errors import GmflocError, ShapeError, check_array
from gmfloc.filters.base import Mixture
from gmfloc.numerics.gaussian import logsumexp

__all__ = [
    "check_box",
    "check_mapping",
    "check_mixture",
    "check_track",
    "check_walls",
    "check_xy",
    "is_numeric",
]


def check_mapping(name: str, value: object, allow_empty: bool = False) -> Mapping:
    if not isinstance(value, Mapping):
        raise GmflocError(f"{name}: expected a dict, got {type(value).__name__}")
    if not value and not allow_empty:
        raise GmflocError(f"{name}: expected a non-empty dict")
    return value


def check_xy(name: str, value: object) -> NDArray:
    """A position ``(2,)`` (a 3-D ``(3,)`` one is projected on x, y)."""
    arr = np.asarray(value, dtype=float) if is_numeric(value) else None
    if arr is None or arr.shape not in ((2,), (3,)):
        shape = None if arr is None else arr.shape
        raise ShapeError(f"{name}: expected a position of shape (2,), got {shape or value!r}")
    if not np.all(np.isfinite(arr)):
        raise ShapeError(f"{name}: contains NaN or inf")
    return arr[:2]


def is_numeric(value: object) -> bool:
    try:
        np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return True


def check_track(name: str, value: object) -> NDArray:
    """A path ``(K, 2)`` (``(K, 3)`` projected on x, y; ``K`` may be 0)."""
    arr = np.asarray(value, dtype=float) if is_numeric(value) else None
    if arr is not None and arr.size == 0:
        return np.zeros((0, 2))
    if arr is None or arr.ndim != 2 or arr.shape[1] not in (2, 3):
        shape = None if arr is None else arr.shape
        raise ShapeError(f"{name}: expected an array of shape (K, 2), got {shape or value!r}")
    if not np.all(np.isfinite(arr)):
        raise ShapeError(f"{name}: contains NaN or inf")
    return arr[:, :2]


def check_walls(walls: object) -> NDArray:
    """Wall segments ``(W, 2, 2)`` (``None``: no walls)."""
    if walls is None:
        return np.zeros((0, 2, 2))
    arr = np.asarray(walls, dtype=float) if is_numeric(walls) else None
    if arr is not None and arr.size == 0:
        return np.zeros((0, 2, 2))
    if arr is None or arr.ndim != 3 or arr.shape[1:] != (2, 2):
        shape = None if arr is None else arr.shape
        raise ShapeError(f"walls: expected segments of shape (W, 2, 2), got {shape or walls!r}")
    if not np.all(np.isfinite(arr)):
        raise ShapeError("walls: contains NaN or inf")
    return arr


def check_box(name: str, value: object) -> tuple[float, float, float, float]:
    """A rectangle ``(xmin, ymin, xmax, ymax)`` with positive width and height."""
    arr = check_array(name, value, (4,))
    if not (arr[2] > arr[0] and arr[3] > arr[1]):
        raise GmflocError(f"{name}: expected (xmin, ymin, xmax, ymax) with xmax > xmin, "
                          f"ymax > ymin, got {tuple(arr)}")
    return (float(arr[0]), float(arr[1]), float(arr[2]), float(arr[3]))


def check_mixture(name: str, value: object) -> Mixture:
    """The x, y marginal of a :class:`Mixture` (exact for a Gaussian mixture), checked."""
    if not all(hasattr(value, a) for a in ("log_w", "means", "covs")):
        raise GmflocError(f"{name}: expected a Mixture(log_w, means, covs), "
                          f"got {type(value).__name__}")
    means = np.asarray(value.means, dtype=float)
    log_w = np.asarray(value.log_w, dtype=float)
    if means.ndim != 2 or means.shape[0] < 1 or means.shape[1] < 2:
        raise ShapeError(f"{name}.means: expected shape (N, 2) with N >= 1, got {means.shape}")
    N, n = means.shape
    if log_w.shape != (N,):
        raise ShapeError(f"{name}.log_w: expected shape ({N},), got {log_w.shape}")
    if not np.all(np.isfinite(means)):
        raise ShapeError(f"{name}.means: contains NaN or inf")
    if np.any(np.isnan(log_w)) or not np.any(np.isfinite(log_w)) or np.any(log_w == np.inf):
        raise GmflocError(f"{name}.log_w: expected finite log-weights (-inf allowed)")
    covs = None
    if value.covs is not None:
        covs = np.asarray(value.covs, dtype=float)
        if covs.shape != (N, n, n):
            raise ShapeError(f"{name}.covs: expected shape ({N}, {n}, {n}), got {covs.shape}")
        if not np.all(np.isfinite(covs)):
            raise ShapeError(f"{name}.covs: contains NaN or inf")
        covs = covs[:, :2, :2]
    return Mixture(log_w - logsumexp(log_w), means[:, :2], covs)
