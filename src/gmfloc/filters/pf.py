"""PF — the SIR particle filter of Gordon, Salmond & Smith (1993) (SPEC §1.2).

``x_j ~ N(μ0, P0)``; predict ``x_j ← f(x_j, w_j)``, ``w_j ~ N(0, Q)``;
update ``log w_j += log p(z | x_j)`` (the model's full likelihood, the paper's
eq. 2 approximation of eq. 1); resample by ``scheme`` when
``N_eff = 1/Σ w² < ess_threshold · N`` (τ = 0.5 by default; the tricyclist
reference code used 5000 of 7000, τ = 5/7). Estimate: the weighted mean and
covariance of the particles.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gmfloc.filters.base import (
    Filter,
    Mixture,
    check_choice,
    check_fraction,
    register,
    uniform_log_w,
)
from gmfloc.models.protocol import Model
from gmfloc.numerics.gaussian import sample_gaussian
from gmfloc.numerics.resampling import SCHEMES, normalize_with_ess, resample_weights

__all__ = ["PF"]


@register("pf")
class PF(Filter):
    """SIR particle filter. Options: ``ess_threshold`` τ in (0, 1] (1 = resample
    every step with a measurement), ``scheme`` a resampling scheme name."""

    def __init__(
        self,
        model: Model,
        n_particles: int = 1000,
        rng: np.random.Generator | int | None = None,
        *,
        ess_threshold: float = 0.5,
        scheme: str = "systematic",
    ) -> None:
        super().__init__(model, n_particles, rng)
        self.ess_threshold = check_fraction("ess_threshold", ess_threshold)
        self.scheme = check_choice("scheme", scheme, tuple(SCHEMES))

    @property
    def belief(self) -> Mixture:
        self._require_ready()
        return Mixture(self._log_w, self._x, None)

    def _initialize(self, mean: NDArray, cov: NDArray, L: NDArray) -> None:
        self._x = sample_gaussian(self.rng, mean, L, size=self.N)
        self._log_w = uniform_log_w(self.N)

    def _predict(self, k: int) -> None:
        self._x = self.model.f(self._x, k, self._noise(k, self.N))

    def _update(self, k: int, z: NDArray, context: object) -> None:
        log_lik = self.model.log_likelihood(z, self._x, k, context)
        self._log_w, W, n_eff = normalize_with_ess(self._log_w + log_lik)
        if n_eff < self.ess_threshold * self.N:
            a = resample_weights(self.scheme, W, self.rng)
            self._x = np.take(self._x, a, axis=0)  # (fancy indexing costs ~8× on (N, n))
            self._log_w = uniform_log_w(self.N)
