"""UKF — the unscented Kalman filter (a single-Gaussian baseline).

One Gaussian ``N(x, P)``. Predict: sigma points of the *augmented* state
``[x; w] ~ N([x; 0], blkdiag(P, Q))`` (dimension ``n + q``) pushed through
``f(x, k, w)``, so noise that enters non-additively (e.g. the tricyclist's
speed noise) is treated exactly as the model states it. Update: sigma points
of ``N(x, P)`` through ``h``, ``P_zz = Σ Wc δz δzᵀ + R``,
``K = P_xz P_zz⁻¹`` (:mod:`gmfloc.numerics.kalman`). On a linear-Gaussian model this is
the exact Kalman filter. Evidence: ``log N(ν; 0, P_zz)`` (a model with an outlier
component: the update weighed by the reading's posterior probability of being clean,
:func:`gmfloc.numerics.kalman.outlier_gated`, and ``log((1 − ε) N(ν; 0, P_zz) + ε U)``).
Bounds clip the mean;
``rejuvenate`` widens ``P`` by ``fraction · cov``. An update that would make the state
NaN or inf (a model returning NaN) raises :class:`~gmfloc.errors.GmflocError`, the state unchanged.

Options (:class:`UKFOptions`): the scaled-UT parameters; the defaults
``α = 1, β = 2, κ = 0`` give positive, well-conditioned weights (``W0m = 0``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gmfloc.filters.base import SingleGaussian, check_finite_estimate
from gmfloc.filters.options import FilterOptions, option
from gmfloc.filters.registry import register
from gmfloc.models.protocol import outlier_terms
from gmfloc.numerics.gaussian import log_gaussian
from gmfloc.numerics.kalman import (
    check_ut_params,
    gain_update,
    outlier_gated,
    sigma_points,
    unscented_measurement,
)

__all__ = ["UKF", "UKFOptions"]


@dataclass(frozen=True)
class UKFOptions(FilterOptions):
    """The UKF's options: the scaled unscented transform's α, β, κ."""

    alpha: float = option(1.0, "UT spread α", allowed="a number > 0, finite")
    beta: float = option(2.0, "UT prior-knowledge parameter β", allowed="a finite number")
    kappa: float = option(0.0, "UT secondary scaling κ", allowed="a finite number")

    def check(self) -> None:
        check_ut_params(self.alpha, self.beta, self.kappa)


@register("ukf")
class UKF(SingleGaussian):
    """Unscented Kalman filter; options: :class:`UKFOptions`. Deterministic:
    ``n_particles`` and ``rng`` are accepted and ignored (``N = 1``)."""

    Options = UKFOptions
    options: UKFOptions

    @property
    def _ut(self) -> tuple[float, float, float]:
        o = self.options
        return o.alpha, o.beta, o.kappa

    def _predict(self, k: int) -> None:
        model = self.model
        n, q = model.n, model.q
        Q = np.asarray(model.Q(k), dtype=float)
        aug_mean = np.concatenate([self._x[0], np.zeros(q)])[None]
        aug_cov = np.zeros((1, n + q, n + q))
        aug_cov[0, :n, :n] = self._P[0]
        aug_cov[0, n:, n:] = Q
        X, Wm, Wc = sigma_points(aug_mean, aug_cov, *self._ut)
        Y = model.f(X[0, :, :n], k, X[0, :, n:])  # (2(n+q)+1, n)
        mean = Wm @ Y
        d = Y - mean
        self._x = mean[None]
        P = (d.T * Wc) @ d
        self._P = (0.5 * (P + P.T))[None]

    def _update(self, k: int, z: NDArray, context: object) -> float:
        model = self.model
        X, Wm, Wc = sigma_points(self._x, self._P, *self._ut)
        Z = model.h(X[0], k, context)[None]
        zhat, Pxz, Pzz = unscented_measurement(
            X, Z, Wm, Wc, model.R(k, z, context), model.residual
        )
        nu = model.residual(z, zhat)
        x_new, P_new = gain_update(self._x, self._P, nu, Pxz, Pzz)
        check_finite_estimate(self.name, k, x_new, P_new)  # state unchanged when not
        log_pred = log_gaussian(nu, Pzz)  # log N(ν; 0, P_zz)
        outlier = outlier_terms(model, z, k, context)
        if outlier is not None:  # the update weighed by how clean z is (outlier_gated)
            x_new, P_new, log_pred = outlier_gated(self._x, self._P, x_new, P_new, log_pred,
                                                   outlier)
        self._x, self._P = x_new, P_new
        return float(log_pred[0])
