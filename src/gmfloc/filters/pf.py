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

**Roughening** (the regularised PF of Musso, Oudjane & Le Gland, 2001; option
``roughen = c``, default 0: off, the plain SIR filter): right after a resampling, every
particle is jittered, ``x_j ← x_j + c · h_opt · L ε_j``, ``ε_j ~ N(0, I)``, ``L Lᵀ = Σ̂``
the weighted particle covariance before resampling and
``h_opt = (4 / (N (n + 2)))^(1/(n+4))`` the Gaussian kernel's optimal bandwidth. It keeps
the cloud diverse without physical motion (a static source needs no ``Q`` for it); the
jitter widens the belief by ``c² h_opt² Σ̂`` per resampling, so it is never reported as
certainty the model does not have.

Evidence: ``log p(z_k | z_{1:k−1}) ≈ log Σ_j w_j p(z_k | x_j)`` (weights before the
update). ``rejuvenate``: the lowest-weight particles are replaced by draws from the
given Gaussian, given weight ``1/N``, and all weights renormalised.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gmfloc.filters.base import Filter, Mixture, replace_lowest, uniform_log_w
from gmfloc.filters.fused import radio_log_likelihood
from gmfloc.filters.options import FilterOptions, Range, Scheme, option
from gmfloc.filters.registry import register
from gmfloc.numerics.gaussian import (
    cholesky,
    floor_eigenvalues,
    logsumexp,
    sample_gaussian,
    weighted_mean_cov,
)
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
    roughen: float = option(
        0.0, "after resampling, jitter by N(0, c² h_opt² Σ̂) (regularised PF); 0: off",
        within=Range(0.0, 10.0))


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

    def _update(self, k: int, z: NDArray, context: object) -> float:
        log_lik = radio_log_likelihood(self.model, z, self._x, k, context)  # compiled
        if log_lik is None:
            log_lik = self.model.log_likelihood(z, self._x, k, context)
        joint = self._log_w + log_lik
        evidence = logsumexp(joint)
        self._log_w, W, n_eff = normalize_with_ess(joint)
        if n_eff < self.options.ess_threshold * self.N:
            a = resample_weights(self.options.scheme, W, self.rng)
            c = self.options.roughen
            if c > 0.0:
                _, cov = weighted_mean_cov(self._x, W)
                n = self.model.n
                h = c * (4.0 / (self.N * (n + 2))) ** (1.0 / (n + 4))
                L = cholesky(floor_eigenvalues(h * h * cov, rel=1e-10, abs_floor=1e-12))
            self._x = np.take(self._x, a, axis=0)  # (fancy indexing costs ~8× on (N, n))
            if c > 0.0:
                self._x = self._x + self.rng.standard_normal(self._x.shape) @ L.T
            self._log_w = uniform_log_w(self.N)
        return float(evidence)

    def _rejuvenate(self, fraction: float, mean: NDArray, cov: NDArray, L: NDArray,
                    weight: float | None = None) -> None:
        idx, self._log_w = replace_lowest(self._log_w, self._n_replaced(fraction), weight)
        x = self._x.copy()
        x[idx] = sample_gaussian(self.rng, mean, L, size=idx.size)
        self._x = x
