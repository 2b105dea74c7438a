"""EKF — the extended Kalman filter (a single-Gaussian baseline).

One Gaussian ``N(x, P)``. Predict: ``x ← f(x, 0)``,
``P ← F P Fᵀ + Γ Q Γᵀ`` (the paper's eq. 7 for one component). Update: the
linearised step of eq. (9), (10), (12), (13) in Joseph form
(:func:`gmfloc.numerics.kalman.ekf_update`). On a linear-Gaussian model this is the
exact Kalman filter. Evidence: ``log N(ν; 0, S)``, ``S = H P⁻ Hᵀ + R`` (exact on a
linear-Gaussian model). A model with an outlier component (the protocol's
``outlier_terms``) has the update weighed by the reading's posterior probability of
being clean and the evidence ``log((1 − ε) N(ν; 0, S) + ε U)``
(:func:`gmfloc.numerics.kalman.outlier_gated`). Bounds clip the mean; ``rejuvenate`` widens ``P`` by
``fraction · cov``. An update that would make the state NaN or inf (a model
returning NaN) raises :class:`~gmfloc.errors.GmflocError`, the state unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

from numpy.typing import NDArray

from gmfloc.filters.base import SingleGaussian, check_finite_estimate
from gmfloc.filters.options import FilterOptions
from gmfloc.filters.registry import register
from gmfloc.models.protocol import outlier_terms
from gmfloc.numerics.gaussian import log_gaussian, propagate_cov
from gmfloc.numerics.kalman import ekf_update, outlier_gated

__all__ = ["EKF", "EKFOptions"]


@dataclass(frozen=True)
class EKFOptions(FilterOptions):
    """The EKF has no options."""


@register("ekf")
class EKF(SingleGaussian):
    """Extended Kalman filter; no options. Deterministic: ``n_particles`` and ``rng``
    are accepted and ignored (``N = 1``)."""

    Options = EKFOptions

    def _predict(self, k: int) -> None:
        model, x, P = self.model, self._x, self._P
        F, G = model.F(x, k), model.Gamma(x, k)
        self._P = propagate_cov(F, P, G, model.Q(k))  # eq. (7), one component
        self._x = model.f(x, k, None)

    def _update(self, k: int, z: NDArray, context: object) -> float:
        model, x = self.model, self._x
        nu = model.residual(z, model.h(x, k, context))
        x_new, P_new, S = ekf_update(
            x, self._P, nu, model.H(x, k, context), model.R(k, z, context)
        )
        check_finite_estimate(self.name, k, x_new, P_new)  # state unchanged when not
        log_pred = log_gaussian(nu, S)  # log N(ν; 0, H P⁻ Hᵀ + R)
        outlier = outlier_terms(model, z, k, context)
        if outlier is not None:  # the update weighed by how clean z is (outlier_gated)
            x_new, P_new, log_pred = outlier_gated(x, self._P, x_new, P_new, log_pred,
                                                   outlier)
        self._x, self._P = x_new, P_new
        return float(log_pred[0])
