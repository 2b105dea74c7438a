"""UKF — the unscented Kalman filter (SPEC §1.4 baseline).

One Gaussian ``N(x, P)``. Predict: sigma points of the *augmented* state
``[x; w] ~ N([x; 0], blkdiag(P, Q))`` (dimension ``n + q``) pushed through
``f(x, k, w)``, so noise that enters non-additively (e.g. the tricyclist's
speed noise) is treated exactly as the model states it. Update: sigma points
of ``N(x, P)`` through ``h``, ``P_zz = Σ Wc δz δzᵀ + R``,
``K = P_xz P_zz⁻¹`` (:mod:`gmfloc.numerics.kalman`). On a linear-Gaussian model this is
the exact Kalman filter.

Options ``alpha, beta, kappa`` (scaled UT); the defaults ``α = 1, β = 2, κ = 0``
give positive, well-conditioned weights (``W0m = 0``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gmfloc.filters.base import SingleGaussian, register
from gmfloc.models.protocol import Model
from gmfloc.numerics.kalman import gain_update, sigma_points, unscented_measurement

__all__ = ["UKF", "check_ut_params"]


def check_ut_params(alpha: float, beta: float, kappa: float) -> tuple[float, float, float]:
    """Validate unscented-transform parameters (``α > 0``, finite ``β, κ``)."""
    a, b, c = float(alpha), float(beta), float(kappa)
    if not (a > 0 and np.isfinite(a)):
        raise ValueError(f"alpha: expected a positive number, got {alpha!r}")
    for name, v in (("beta", b), ("kappa", c)):
        if not np.isfinite(v):
            raise ValueError(f"{name}: expected a finite number, got {v!r}")
    return a, b, c


@register("ukf")
class UKF(SingleGaussian):
    """Unscented Kalman filter; ``n_particles`` and ``rng`` are accepted and unused."""

    def __init__(
        self,
        model: Model,
        n_particles: int = 1,
        rng: np.random.Generator | int | None = None,
        *,
        alpha: float = 1.0,
        beta: float = 2.0,
        kappa: float = 0.0,
    ) -> None:
        super().__init__(model, n_particles, rng)
        self.alpha, self.beta, self.kappa = check_ut_params(alpha, beta, kappa)

    def _predict(self, k: int) -> None:
        model = self.model
        n, q = model.n, model.q
        Q = np.asarray(model.Q(k), dtype=float)
        aug_mean = np.concatenate([self._x[0], np.zeros(q)])[None]
        aug_cov = np.zeros((1, n + q, n + q))
        aug_cov[0, :n, :n] = self._P[0]
        aug_cov[0, n:, n:] = Q
        X, Wm, Wc = sigma_points(aug_mean, aug_cov, self.alpha, self.beta, self.kappa)
        Y = model.f(X[0, :, :n], k, X[0, :, n:])  # (2(n+q)+1, n)
        mean = Wm @ Y
        d = Y - mean
        self._x = mean[None]
        P = (d.T * Wc) @ d
        self._P = (0.5 * (P + P.T))[None]

    def _update(self, k: int, z: NDArray, context: object) -> None:
        model = self.model
        X, Wm, Wc = sigma_points(self._x, self._P, self.alpha, self.beta, self.kappa)
        Z = model.h(X[0], k, context)[None]
        zhat, Pxz, Pzz = unscented_measurement(
            X, Z, Wm, Wc, model.R(k, z, context), model.residual
        )
        nu = model.residual(z, zhat)
        self._x, self._P = gain_update(self._x, self._P, nu, Pxz, Pzz)
