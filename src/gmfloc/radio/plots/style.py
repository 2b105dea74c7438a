"""Colours, markers and ellipses shared by every radio figure.

One colour and one marker per filter name, the same in every figure
(:data:`FILTER_COLORS`, :func:`filter_color`; no red: red marks the true source,
:data:`SOURCE_STYLE`); :func:`cov_ellipse` gives the points of a ``k``-σ ellipse.
"""

from __future__ import annotations

import zlib

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import GmflocError, NotPositiveDefiniteError, check_array

__all__ = [
    "FALLBACK_COLORS",
    "FILTER_COLORS",
    "FILTER_MARKERS",
    "ROBOT_STYLES",
    "SOURCE_STYLE",
    "cov_ellipse",
    "ellipse_points",
    "filter_color",
    "filter_marker",
]


#: One colour per filter, the same in every figure (no red: red marks the true source).
FILTER_COLORS: dict[str, str] = {
    "gmf": "tab:blue",
    "pf": "tab:orange",
    "pgm-ds": "tab:green",
    "pgm-du": "tab:purple",
    "ekf": "tab:brown",
    "ukf": "tab:pink",
}


#: Colours of other filter names, chosen by a stable hash of the name.
FALLBACK_COLORS: tuple[str, ...] = ("tab:olive", "tab:cyan", "tab:gray", "navy", "teal", "gold")


#: One marker per filter (estimates, means).
FILTER_MARKERS: dict[str, str] = {
    "gmf": "o", "pf": "s", "pgm-ds": "^", "pgm-du": "v", "ekf": "D", "ukf": "P",
}


ROBOT_STYLES = (("0.15", "-"), ("0.45", "--"), ("0.3", "-."), ("0.6", ":"))


SOURCE_STYLE = {"marker": "*", "color": "red", "markeredgecolor": "k", "markeredgewidth": 0.6}


def filter_color(name: str) -> str:
    """The colour of filter ``name``: :data:`FILTER_COLORS`, else a stable fallback."""
    if name in FILTER_COLORS:
        return FILTER_COLORS[name]
    return FALLBACK_COLORS[zlib.crc32(str(name).encode()) % len(FALLBACK_COLORS)]


def filter_marker(name: str) -> str:
    return FILTER_MARKERS.get(name, "X")


def ellipse_points(means: NDArray, covs: NDArray, nsig: float, n: int) -> NDArray:
    """``(C, n, 2)`` closed polygons of the ``nsig``-σ ellipses of ``N(means_c, covs_c)``."""
    covs = 0.5 * (covs + np.swapaxes(covs, -1, -2))
    lam, V = np.linalg.eigh(covs)  # ascending eigenvalues, eigenvectors in columns
    scale = np.maximum(np.abs(lam).max(axis=-1, keepdims=True), np.finfo(float).tiny)
    if np.any(lam < -1e-9 * scale):
        raise NotPositiveDefiniteError("cov: expected positive semi-definite covariance(s)")
    t = np.linspace(0.0, 2.0 * np.pi, n)
    circle = np.stack([np.cos(t), np.sin(t)], axis=-1)  # (n, 2)
    A = V * (nsig * np.sqrt(np.maximum(lam, 0.0)))[:, None, :]  # (C, 2, 2): columns scaled
    return means[:, None, :] + circle[None] @ np.swapaxes(A, -1, -2)


def cov_ellipse(mean: ArrayLike, cov: ArrayLike, nsig: float = 2.0, n: int = 101) -> NDArray:
    """Points ``(n, 2)`` of the closed ``nsig``-σ ellipse ``{x : (x−μ)ᵀ Σ⁻¹ (x−μ) = nsig²}``.

    Its semi-axes are ``nsig · √λ`` along the eigenvectors of ``cov`` (so
    ``diag(4, 1)`` at 2σ has semi-axes 4 and 2). A singular ``cov`` gives a flat
    ellipse (a segment, or the point ``mean``); a clearly indefinite one raises.
    """
    mean = check_array("mean", mean, (2,))
    cov = check_array("cov", cov, (2, 2))
    if not (np.isfinite(nsig) and nsig > 0):
        raise GmflocError(f"nsig: expected a positive number, got {nsig!r}")
    if int(n) < 3:
        raise GmflocError(f"n: expected at least 3 points, got {n!r}")
    return ellipse_points(mean[None], cov[None], float(nsig), int(n))[0]
