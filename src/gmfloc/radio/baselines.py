"""Application-level reference estimators of a source position, beside the filters.

- :func:`baseline_strongest` — the naive online estimate: the platform position of
  the strongest reading so far;
- :func:`batch_ls` — an oracle-ish reference, **not** an online estimator: one
  nonlinear least-squares fit of the source position and its own path-loss line
  ``z = p1 log10 max(‖s − p‖, d_min) + p2`` (the paper's eq. (17) with one
  line for both branches) to *all* readings at once, so it calibrates itself on the
  source it localises.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from gmfloc.errors import GmflocError
from gmfloc.radio.logs import Track

__all__ = ["baseline_strongest", "batch_ls"]


def baseline_strongest(track: Track, start: NDArray) -> NDArray:
    """The naive online estimate (K, 2): at step ``k`` the platform position of the
    strongest reading among steps ``1 … k`` (the earliest on ties), ``start`` before
    the first reading."""
    z = np.where(np.isfinite(track.snr), track.snr, -np.inf)
    best = np.maximum.accumulate(z)
    prev = np.concatenate([[-np.inf], best[:-1]])
    new = np.isfinite(z) & (z > prev)  # a new maximum is set at this step
    idx = np.maximum.accumulate(np.where(new, np.arange(len(z)), -1))
    est = np.where((idx >= 0)[:, None], track.xy[np.maximum(idx, 0)], np.asarray(start)[None])
    return est


def _line_fit_sse(logd: NDArray, z: NDArray) -> NDArray:
    """Residual sum of squares of the best line ``z ≈ a logd + c`` per row of ``logd``
    (G, J), in closed form."""
    xm = logd.mean(axis=1, keepdims=True)
    zm = z.mean()
    sxx = np.sum((logd - xm) ** 2, axis=1)
    sxz = np.sum((logd - xm) * (z - zm)[None], axis=1)
    return np.sum((z - zm) ** 2) - np.where(sxx > 0, sxz**2 / np.maximum(sxx, 1e-300), 0.0)


def batch_ls(
    xy: NDArray, z: NDArray, d_min: float = 0.5, grid: int = 81,
    dz: NDArray | None = None,
) -> dict[str, Any]:
    """Batch least squares of the source position ``s`` and its line ``(p1, p2)`` on
    all readings ``z`` (J,) taken at ``xy`` (J, 2): ``argmin Σ (z_j − p1 log10
    max(d_j, d_min) − p2)²``, ``d_j = √(‖s − p_j‖² + dz_j²)`` with ``dz`` (J,) the
    receiver's height above the source (m; ``None``: 0, the plane distance). A
    ``grid × grid`` search over the readings' bounding box widened by half its size
    each side (the line in closed form at each node), then
    :func:`scipy.optimize.least_squares` from the best node."""
    xy = np.asarray(xy, dtype=float)
    z = np.asarray(z, dtype=float)
    h2 = 0.0 if dz is None else np.asarray(dz, dtype=float) ** 2

    def dist(s: NDArray) -> NDArray:  # d_j of source position(s) s (..., 2): (..., J)
        return np.sqrt(np.sum((s[..., None, :] - xy) ** 2, axis=-1) + h2)

    if z.size < 4:
        raise GmflocError(f"batch_ls: need ≥ 4 readings, got {z.size}")
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    pad = 0.5 * np.maximum(hi - lo, 1.0)
    gx = np.linspace(lo[0] - pad[0], hi[0] + pad[0], grid)
    gy = np.linspace(lo[1] - pad[1], hi[1] + pad[1], grid)
    nodes = np.stack(np.meshgrid(gx, gy), axis=-1).reshape(-1, 2)
    sse = np.empty(len(nodes))
    for i in range(0, len(nodes), 512):  # chunks keep the (G, J) block small
        blk = nodes[i : i + 512]
        d = dist(blk)
        sse[i : i + 512] = _line_fit_sse(np.log10(np.maximum(d, d_min)), z)
    s0 = nodes[int(np.argmin(sse))]
    logd0 = np.log10(np.maximum(dist(s0), d_min))
    (p1, p2), *_ = np.linalg.lstsq(np.column_stack([logd0, np.ones_like(z)]), z, rcond=None)

    def resid(theta: NDArray) -> NDArray:
        d = np.maximum(dist(theta[:2]), d_min)
        return theta[2] * np.log10(d) + theta[3] - z

    fit = least_squares(resid, np.array([*s0, p1, p2]), method="lm")
    theta = fit.x if fit.success and np.all(np.isfinite(fit.x)) else np.array([*s0, p1, p2])
    rms = float(np.sqrt(np.mean(resid(theta) ** 2)))
    return {"position": theta[:2], "p1": float(theta[2]), "p2": float(theta[3]), "rms_db": rms}
