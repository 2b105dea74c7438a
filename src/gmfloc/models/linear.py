"""Linear-Gaussian model: the exact oracle for every filter.

``x_k = F x_{k−1} + w_k``, ``w_k ~ N(0, Q)`` (so ``Γ = I``, ``q = n``);
``z_k = H x_k + v_k``, ``v_k ~ N(0, R)``. On this model the Kalman filter is the
exact Bayes filter, so every other filter can be checked against it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import NotPositiveDefiniteError, ShapeError, check_array
from gmfloc.models.protocol import Model
from gmfloc.numerics.gaussian import sqrt_psd

__all__ = ["LinearGaussian"]


def _psd(name: str, a: NDArray, strict: bool) -> NDArray:
    if not np.allclose(a, a.T, rtol=1e-10, atol=1e-12):
        raise NotPositiveDefiniteError(f"{name}: must be symmetric")
    lam = np.linalg.eigvalsh(a)
    if (strict and lam[0] <= 0) or lam[0] < -1e-12 * max(lam[-1], 1.0):
        kind = "positive definite" if strict else "positive semi-definite"
        raise NotPositiveDefiniteError(f"{name}: must be {kind} (smallest eigenvalue {lam[0]:.3g})")
    return 0.5 * (a + a.T)


class LinearGaussian(Model):
    """``LinearGaussian(F, Q, H, R)`` with constant ``(n, n)``, ``(n, n)``,
    ``(m, n)`` and ``(m, m)`` matrices; ``Q`` PSD, ``R`` SPD."""

    def __init__(self, F: ArrayLike, Q: ArrayLike, H: ArrayLike, R: ArrayLike) -> None:
        F_arr = np.asarray(F, dtype=float)
        if F_arr.ndim != 2 or F_arr.shape[0] != F_arr.shape[1]:
            raise ShapeError(f"F: expected a square (n, n) matrix, got shape {F_arr.shape}")
        n = F_arr.shape[0]
        H_arr = np.asarray(H, dtype=float)
        if H_arr.ndim != 2 or H_arr.shape[1] != n:
            raise ShapeError(f"H: expected shape (m, {n}), got {H_arr.shape}")
        m = H_arr.shape[0]
        self.n, self.q, self.m = n, n, m
        self._F = check_array("F", F_arr, (n, n))
        self._Q = _psd("Q", check_array("Q", Q, (n, n)), strict=False)
        self._H = check_array("H", H_arr, (m, n))
        self._R = _psd("R", check_array("R", R, (m, m)), strict=True)

    def f(self, x: NDArray, k: int, w: NDArray | None = None) -> NDArray:
        y = x @ self._F.T
        return y if w is None else y + w

    def F(self, x: NDArray, k: int) -> NDArray:
        return np.broadcast_to(self._F, (x.shape[0], self.n, self.n))

    def Gamma(self, x: NDArray, k: int) -> NDArray:
        return np.broadcast_to(np.eye(self.n), (x.shape[0], self.n, self.n))

    def Q(self, k: int) -> NDArray:
        return self._Q

    def h(self, x: NDArray, k: int, context: object = None) -> NDArray:
        return x @ self._H.T

    def H(self, x: NDArray, k: int, context: object = None) -> NDArray:
        return np.broadcast_to(self._H, (x.shape[0], self.m, self.n))

    def R(self, k: int, z: NDArray, context: object = None) -> NDArray:
        return self._R

    def simulate(
        self, rng: np.random.Generator, x0: ArrayLike, steps: int
    ) -> tuple[NDArray, NDArray]:
        """True states ``(steps+1, n)`` from ``x0`` and measurements ``(steps+1, m)``
        (row 0 of the measurements is NaN: there is none at ``k = 0``)."""
        x = np.asarray(x0, dtype=float).reshape(1, self.n)
        LQ = sqrt_psd(self._Q)
        LR = np.linalg.cholesky(self._R)
        xs = [x[0]]
        zs = [np.full(self.m, np.nan)]
        for k in range(1, steps + 1):
            x = self.f(x, k, rng.standard_normal((1, self.n)) @ LQ.T)
            xs.append(x[0])
            zs.append(self.h(x, k)[0] + LR @ rng.standard_normal(self.m))
        return np.array(xs), np.array(zs)
