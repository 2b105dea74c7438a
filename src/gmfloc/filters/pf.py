"""PF — the SIR particle filter of Gordon, Salmond & Smith (1993).

``x_j ~ N(μ0, P0)``; predict ``x_j ← f(x_j, w_j)``, ``w_j ~ N(0, Q)``;
update ``log w_j += log p(z | x_j)`` (the model's full likelihood, the paper's
eq. 2 approximation of eq. 1); resample when ``N_eff = 1/Σ w² < τ · N`` (the
tricyclist reference code used 5000 of 7000, τ = 5/7). Estimate: the weighted
mean and covariance of the particles — floored to stay positive definite when the
particles have collapsed onto one point (a reading so unlikely that a single
particle holds all the weight): eigenvalues below ``1e-12 · max(1, λ_max, ‖x̂‖∞²)``
(:data:`COV_REL_FLOOR`, the round-off level of a variance at that scale) are raised to
it; any other covariance is returned as computed. Options: :class:`PFOptions`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gmfloc.filters.base import Filter, Mixture, uniform_log_w
from gmfloc.filters.options import FilterOptions, Range, Scheme, option
from gmfloc.filters.registry import register
from gmfloc.numerics.gaussian import floor_eigenvalues, sample_gaussian
from gmfloc.numerics.resampling import normalize_with_ess, resample_weights

__all__ = ["COV_REL_FLOOR", "PF", "PFOptions"]

#: the estimate's covariance floor relative to its scale (module docstring)
COV_REL_FLOOR = 1e-12


@dataclass(frozen=True)
class PFOptions(FilterOptions):
    """The PF's options."""

    ess_threshold: float = option(
        0.5, "resample when N_eff < τN (τ = 1: after every measurement)",
        within=Range(0.0, 1.0, lo_open=True))
    scheme: Scheme = option("systematic", "how resampling draws the ancestors")  # noqa: RUF009


@register("pf")
class PF(Filter):
    """SIR particle filter (see the module docstring); options: :class:`PFOptions`."""

    Options = PFOptions
    options: PFOptions

    @property
    def belief(self) -> Mixture:
        self._require_ready()
        return Mixture(self._log_w, self._x, None)

    def estimate(self) -> tuple[NDArray, NDArray]:
        """The particles' weighted mean ``(n,)`` and covariance ``(n, n)``, the latter
        floored to stay positive definite (module docstring)."""
        mean, cov = super().estimate()
        lam = np.linalg.eigvalsh(cov)
        floor = COV_REL_FLOOR * max(1.0, float(lam[-1]), float(np.max(np.abs(mean))) ** 2)
        if lam[0] < floor:
            cov = floor_eigenvalues(cov, rel=0.0, abs_floor=floor)
        return mean, cov

    def _initialize(self, mean: NDArray, cov: NDArray, L: NDArray) -> None:
        self._x = sample_gaussian(self.rng, mean, L, size=self.N)
        self._log_w = uniform_log_w(self.N)

    def _predict(self, k: int) -> None:
        self._x = self.model.f(self._x, k, self._noise(k, self.N))

    def _update(self, k: int, z: NDArray, context: object) -> None:
        log_lik = self.model.log_likelihood(z, self._x, k, context)
        self._log_w, W, n_eff = normalize_with_ess(self._log_w + log_lik)
        if n_eff < self.options.ess_threshold * self.N:
            a = resample_weights(self.options.scheme, W, self.rng)
            self._x = np.take(self._x, a, axis=0)  # (fancy indexing costs ~8× on (N, n))
            self._log_w = uniform_log_w(self.N)
