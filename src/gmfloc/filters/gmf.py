"""GMF — the paper's Gaussian Mixture Filter.

Every particle is a Gaussian component ``(w_i, x_i, P_i)``, ``i = 1 … N``, with
bandwidth ``h = N^(−1/5)`` (option ``bandwidth`` overrides it). The options are
declared once, with their defaults and allowed values, in :class:`GMFOptions`;
the steps below say which option switches what.

1. **Initialisation** (eq. 4–5): ``x_i ~ N(μ0, P0)``, ``P_i = h² I`` (the paper;
   ``init_cov``: or ``h² P0``), ``w_i = 1/N``.
2. **Time propagation** (eq. 6–7): ``x_i ← f(x_i, w_i)`` with a fresh
   ``w_i ~ N(0, Q)`` (the paper's eq. 6; ``mean_noise`` off: the classic
   Gaussian-sum ``f(x_i, 0)``), ``P_i ← F_i P_i F_iᵀ + Γ_i Q Γ_iᵀ``.
3. **MI bounding** (eq. 8): ``P_bound = h² Ĉ``, ``Ĉ`` the weighted sample
   covariance of the propagated means; a component with ``P_i ≰ P_bound`` is
   replaced by ``P_bound`` (the paper), projected below it, or left alone
   (``mi_bound``). ``mi_bound_order`` says what is bounded: ``"physical"`` (the
   default) bounds the propagated ``F_i P_i F_iᵀ`` and *then* adds ``Γ_i Q Γ_iᵀ``
   (with ``mean_noise`` on, the sampled noise in the means already carries ``Q``, and
   nothing is added: the noise enters once), so the belief keeps the model's process
   noise (the bandwidth is sampling
   diversity, the process noise physical motion: the bound must not discard the
   latter); ``"paper"`` bounds the whole ``F_i P_i F_iᵀ + Γ_i Q Γ_iᵀ`` (the paper's
   literal order, which on a random-walk model resets every component to
   ``h² Ĉ`` and so reports a far smaller covariance than the model implies).
4. **Measurement update** (eq. 9–13): per component, an EKF step in Joseph
   form (``iterations`` > 1: the iterated EKF, ``iterations − 1`` Gauss–Newton
   relinearisations of ``h`` at the updated mean; the weights stay the predicted
   mean's); weight (eq. 11) ``log w_i += log p(z | x_i)`` with the model's full
   likelihood at the predicted mean (for a Gaussian model ``log N(ν_i; 0, R)``,
   the paper's literal form) or ``log N(ν_i; 0, S_i)`` (``weight_cov``, the
   Gaussian-sum textbook form; for a model with several likelihood branches,
   ``log Σ_b π_b N(ν_ib; 0, S_ib)`` with each branch's innovation variance). For a
   model with an outlier component (``(1 − ε) p + ε U``, the model protocol's
   ``outlier_terms``), each component's update is weighed by the reading's posterior
   probability of being clean for it and its S-weight includes ``ε U``
   (:func:`gmfloc.numerics.kalman.outlier_gated`): a reading one component cannot
   explain leaves that component where it was, instead of dragging every component
   by a full Kalman gain.
   Beyond the paper, ``branches`` can split every component into one child per
   likelihood branch (the radio model's LOS and NLOS), each updated with its own
   branch's ``ẑ_b, H_b`` and weighted by ``π_b N(ν_ib; 0, S_ib)``; resampling
   then draws ``N`` from the ``2N`` children, whatever ``resample`` says.
5. **Resampling** (eq. 14): after every step with a measurement, only when
   ``N_eff < τ · N`` (``ess_threshold``), or never (``resample``; never, with no
   MI bound, is a plain Gaussian-sum filter), draw ancestors ``a_i`` by
   ``scheme``, sample ``x_i ~ N(x_{a_i}, P_{a_i})``, reset every ``P_i`` to the
   scaled sample covariance (eq. 8) of the new means and set ``w_i = 1/N``.

6. **Mixture reduction** (beyond the paper, which names "hypothesis reduction and
   component merging" as future work; option ``reduce = K``): after every resampling
   (and at initialisation) the ``N`` fresh draws are partitioned into at most ``K``
   cells (a k-d partition of the means whitened by ``Ĉ``, each cell split where its
   merge would lose most: :mod:`gmfloc.numerics.reduction`) and each cell is merged into
   one component that keeps its moments (West's merge: ``w_c = Σ w_i``, ``x_c = Σ w_i
   x_i / w_c``, ``P_c = Σ w_i (P_i + (x_i − x_c)(x_i − x_c)ᵀ) / w_c``). The filter then
   runs on ``M ≤ K`` components: their bandwidth is ``h_M = M^(−1/5)`` (the MI bound,
   rejuvenation), and resampling fires when ``N_eff < τ N`` for the ``N`` draws the
   merged components stand for, ``N_eff / N = 1 / Σ_c W_c² / W0_c`` with ``W0_c`` the
   weights right after the merge (a cell's merged weight is its share of the draws,
   unequal by construction and no sign of degeneracy; with equal ``W0_c`` this is the
   usual ``1 / (M Σ W²)``), expanding the mixture back to ``N`` draws before reducing it
   again.

Estimate: ``x̂ = Σ w_i x_i``, ``P̂ = Σ w_i (P_i + (x_i − x̂)(x_i − x̂)ᵀ)``.
Number of mixtures: ``N`` (``M`` with ``reduce``).

Evidence: ``log p(z_k | z_{1:k−1}) ≈ log Σ_i w_i N(ν_i; 0, S_i)``, ``S_i = H_i P_i H_iᵀ +
R`` with the weights before the update (for a model with several likelihood branches,
``log Σ_i w_i Σ_b π_b N(ν_ib; 0, S_ib)``), whatever ``weight_cov`` says: the predictive
density of the mixture, linearised per component. ``rejuvenate``: the lowest-weight
components get means drawn from the given Gaussian, covariance ``h² cov`` and weight
``1/N``; all weights are renormalised.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from gmfloc.filters.base import Filter, Mixture, replace_lowest, uniform_log_w
from gmfloc.filters.fused import radio_update
from gmfloc.filters.options import FilterOptions, Range, Scheme, option
from gmfloc.filters.registry import register
from gmfloc.models.protocol import Model, measurement_terms, outlier_terms
from gmfloc.numerics.gaussian import (
    cholesky,
    congruence,
    log_gaussian,
    logsumexp,
    propagate_cov,
    psd_part_root,
    sample_gaussian,
)
from gmfloc.numerics.kalman import ekf_update, innovation_covariance, outlier_gated
from gmfloc.numerics.mi_bound import mi_project, mi_replace, scaled_sample_covariance
from gmfloc.numerics.reduction import reduce_mixture
from gmfloc.numerics.resampling import (
    normalize_log_weights,
    normalize_with_ess,
    resample,
    resample_weights,
)

__all__ = ["GMF", "GMFOptions", "reduce_mixture"]

_MI = {"replace": mi_replace, "project": mi_project}


@dataclass(frozen=True)
class GMFOptions(FilterOptions):
    """The GMF's options (the module docstring places them in the algorithm)."""

    init_cov: Literal["identity", "prior"] = option(
        "identity", "initial component covariance: h² I (eq. 5) or h² P0")
    mean_noise: bool = option(
        True, "propagate means with sampled noise, f(x_i, w_i) (eq. 6); False: f(x_i, 0)")
    mi_bound: Literal["replace", "project", "off"] = option(
        "replace", "a component above P_bound (eq. 8): replaced by it, projected below it, "
        "or left alone")
    weight_cov: Literal["R", "S"] = option(
        "R", "weight (eq. 11) by the likelihood at the predicted mean (N(ν; 0, R)) or by "
        "N(ν; 0, S_i)")
    resample: Literal["always", "ess"] | None = option(
        "always", "resample (eq. 14) after every measurement, when N_eff < τN, or never")
    scheme: Scheme = option("systematic", "how resampling draws the ancestors")  # noqa: RUF009
    ess_threshold: float = option(
        0.5, "τ of resample=\"ess\"", within=Range(0.0, 1.0, lo_open=True))
    bandwidth: float | None = option(
        None, "the bandwidth h; None: N^(−1/5)", within=Range(0.0, 10.0, lo_open=True))
    mi_bound_order: Literal["physical", "paper"] = option(
        "physical", "bound F P Fᵀ, then add Γ Q Γᵀ (each component keeps the process noise), "
        "or bound F P Fᵀ + Γ Q Γᵀ (the paper)")
    branches: Literal["dominant", "split"] = option(
        "dominant", "split: one child component per likelihood branch (LOS/NLOS) at "
        "each update")
    iterations: int = option(
        1, "EKF updates per component: 1 the paper's; more: an iterated EKF (Gauss–Newton "
        "relinearisation of h at the updated mean)", within=Range(1, 20))
    mi_excess: Literal["drop", "spread"] = option(
        "drop", "what the MI bound takes from a component: dropped (the paper) or spread "
        "into its mean as a draw from N(0, P_i − P_i') (the mixture keeps its covariance)")
    reduce: int | None = option(
        None, "merge the mixture to at most K components after each resampling (a k-d "
        "partition of the N draws, moment-preserving merges); None: keep N",
        within=Range(1, 10**7))


@register("gmf")
class GMF(Filter):
    """The proposed Gaussian Mixture Filter (see the module docstring); options:
    :class:`GMFOptions`.

    After each step, ``last_mi_violations`` is the number of components whose
    covariance broke the MI bound in the last prediction.
    """

    Options = GMFOptions
    options: GMFOptions

    def __init__(
        self,
        model: Model,
        n_particles: int = 1000,
        rng: np.random.Generator | int | None = None,
        **options: Any,
    ) -> None:
        super().__init__(model, n_particles, rng, **options)
        bw = self.options.bandwidth
        self.h = self.N ** (-0.2) if bw is None else bw
        self.last_mi_violations = 0
        self._log_w0: NDArray | None = None  # the weights right after a reduction

    @property
    def belief(self) -> Mixture:
        self._require_ready()
        return Mixture(self._log_w, self._x, self._P)

    @property
    def _h_now(self) -> float:
        """The bandwidth of the mixture as it is: ``h`` with ``N`` components, ``M^(−1/5)``
        for a reduced one of ``M`` (the ``bandwidth`` option, when set, throughout)."""
        M = self._x.shape[0]
        if M == self.N or self.options.bandwidth is not None:
            return self.h
        return M ** (-0.2)

    def _initialize(self, mean: NDArray, cov: NDArray, L: NDArray) -> None:
        n, N, h = self.model.n, self.N, self.h
        self._x = sample_gaussian(self.rng, mean, L, size=N)  # eq. (4)
        base = np.eye(n) if self.options.init_cov == "identity" else cov
        self._log_w = uniform_log_w(N)
        self._set_draws(h**2 * base)  # eq. (5)

    def _predict(self, k: int) -> None:
        model, x, P = self.model, self._x, self._P
        F = model.F(x, k)
        G = model.Gamma(x, k)
        Q = model.Q(k)
        # "physical": the process noise enters once — through the means when they are
        # propagated with sampled noise, else through every component's covariance —
        # and the MI bound acts on F P Fᵀ only
        physical = self.options.mi_bound_order == "physical" and self.options.mi_bound != "off"
        if physical:  # F P Fᵀ (a zero Γ Q Γᵀ: the same values, without forming it)
            P = propagate_cov(F, P, G, None)
        else:
            P = propagate_cov(F, P, G, Q)  # eq. (7)
        w = self._noise(k, x.shape[0]) if self.options.mean_noise else None
        x = model.f(x, k, w)  # eq. (6)
        if self.options.mi_bound != "off":
            P_bound = scaled_sample_covariance(x, self._h_now, np.exp(self._log_w))  # eq. (8)
            P_in = P
            P, violated = _MI[self.options.mi_bound](P, P_bound)
            self.last_mi_violations = int(violated.sum())
            if self.options.mi_excess == "spread" and violated.any():
                x = _spread_excess(x, P_in, P, violated, self.rng)
        if physical and not self.options.mean_noise:
            GQG = congruence(G, np.asarray(Q, dtype=float))
            P = P + (GQG[None] if GQG.ndim == 2 else GQG)  # the physical noise, kept
        self._x, self._P = x, P

    def _update(self, k: int, z: NDArray, context: object) -> float:
        if self.options.branches == "split":
            return self._update_split(k, z, context)
        model, x, P = self.model, self._x, self._P
        by_r = self.options.weight_cov == "R"
        fused = radio_update(model, x, P, z, k, context, by_r) if (
            self.options.iterations == 1) else None
        if fused is not None:  # the radio model's compiled pass (gmfloc.filters.fused)
            x_new, P_new, log_pred, log_lik = fused
            return self._weigh(x_new, P_new, log_pred, log_lik)
        # h, H and the likelihood terms from one evaluation where the model offers it
        terms = measurement_terms(model, x, k, context, z if by_r else None, branches=not by_r)
        R = model.R(k, z, context)
        nu = model.residual(z, terms.zhat)
        x_new, P_new, S = ekf_update(x, P, nu, terms.H, R)  # eq. (9), (10), (12), (13)
        if self.options.iterations > 1:  # the iterated EKF: relinearised at the update
            x_new, P_new = _iterated(model, z, k, context, x, P, R, x_new,
                                     self.options.iterations)
        if by_r:  # eq. (11): full likelihood at the predicted mean
            log_lik = terms.log_lik
            if terms.branches is not None and len(terms.branches) > 1:
                log_pred = _log_likelihood_of_branches(model, z, P, terms.branches, R)
            else:
                log_pred = log_gaussian(nu, S)
        else:
            log_lik = log_pred = _log_likelihood_of_branches(model, z, P, terms.branches, R)
        outlier = outlier_terms(model, z, k, context)
        if outlier is not None:  # each component's update weighed by how clean z is for it
            x_new, P_new, log_pred = outlier_gated(x, P, x_new, P_new, log_pred, outlier)
            if not by_r:
                log_lik = log_pred
        return self._weigh(x_new, P_new, log_pred, log_lik)

    def _weigh(self, x_new: NDArray, P_new: NDArray, log_pred: NDArray, log_lik: NDArray
               ) -> float:
        """The updated components, the weights (eq. 11) and resampling (eq. 14); returns
        the evidence ``log Σ_i w_i p_i``."""
        evidence = logsumexp(self._log_w + log_pred)
        self._log_w, W, n_eff = normalize_with_ess(self._log_w + log_lik)
        self._x, self._P = x_new, P_new
        mode = self.options.resample
        if mode == "always" or (mode == "ess" and self._degenerate(W, n_eff)):
            self._resample(W)
        return float(evidence)

    def _degenerate(self, W: NDArray, n_eff: float) -> bool:
        """``N_eff < τ M`` for ``M`` components (``N_eff = 1 / Σ W_i²``); for a reduced
        mixture, whose merged weights ``W0_c`` (the share of the ``N`` draws each cell
        holds) are unequal by construction, ``1 / Σ_c W_c² / W0_c < τ``: the effective
        share of the ``N`` draws when every draw of cell ``c`` carries the likelihood
        ratio ``W_c / W0_c`` since the merge (1 right after it; ``N_eff / M`` when the
        ``W0_c`` are equal)."""
        tau = self.options.ess_threshold
        if self._log_w0 is None:
            return n_eff < tau * self._x.shape[0]
        return float(1.0 / np.dot(W * W, np.exp(-self._log_w0))) < tau

    def _update_split(self, k: int, z: NDArray, context: object) -> float:
        """``branches="split"``: one EKF child per branch, ``w ∝ π_b N(ν_b; 0, S_b)``."""
        model, x, P = self.model, self._x, self._P
        R = model.R(k, z, context)
        xs, Ps, lws = [], [], []
        for b in model.branches(x, k, context):
            nu = model.residual(z, b.zhat)
            xb, Pb, Sb = ekf_update(x, P, nu, b.H, R)
            xs.append(xb)
            Ps.append(Pb)
            lws.append(self._log_w + b.log_prior + log_gaussian(nu, Sb))
        joint = np.concatenate(lws)
        evidence = logsumexp(joint)
        self._x, self._P = np.concatenate(xs), np.concatenate(Ps)
        self._log_w = normalize_log_weights(joint)
        self._resample()  # back to N components
        return float(evidence)

    def _rejuvenate(self, fraction: float, mean: NDArray, cov: NDArray, L: NDArray,
                    weight: float | None = None) -> None:
        count = self._n_replaced(fraction, self._x.shape[0])  # N, or fewer when reduced
        idx, self._log_w = replace_lowest(self._log_w, count, weight)
        if self._log_w0 is not None:  # the new components count as fresh draws
            log_w0 = self._log_w0.copy()
            log_w0[idx] = self._log_w[idx]
            self._log_w0 = log_w0 - logsumexp(log_w0)
        x, P = self._x.copy(), self._P.copy()
        x[idx] = sample_gaussian(self.rng, mean, L, size=idx.size)
        P[idx] = self._h_now**2 * cov
        self._x, self._P = x, P

    def _resample(self, W: NDArray | None = None) -> None:
        """Eq. (14): draw from the mixture, reset covariances to ``h² Ĉ`` (eq. 8).

        ``W`` are the normalised linear weights when the caller has them. Each distinct
        parent's covariance is factored once (ancestors repeat: the factor of a parent
        drawn ``c`` times is not recomputed ``c`` times).
        """
        if W is None:
            a = resample(self.options.scheme, self._log_w, self.rng, self.N)
        else:
            a = resample_weights(self.options.scheme, W, self.rng, self.N)
        parents, inverse = _distinct(a)
        # np.take: fancy indexing of rows with 2–49 entries costs ~8× a take
        L = cholesky(np.take(self._P, parents, axis=0))
        x = sample_gaussian(self.rng, np.take(self._x, a, axis=0), L, index=inverse)
        self._x = x
        self._log_w = uniform_log_w(self.N)
        self._set_draws(scaled_sample_covariance(x, self.h))

    def _set_draws(self, P: NDArray) -> None:
        """The ``N`` equal-weight draws in ``self._x`` get the one covariance ``P`` ``(n,
        n)``; with ``reduce = K`` they are merged to at most ``K`` components (step 6 of
        the module docstring)."""
        K = self.options.reduce
        self._log_w0 = None
        if K is not None and K < self._x.shape[0]:
            self._log_w, self._x, self._P = reduce_mixture(
                self._log_w, self._x, P, K)
            self._log_w0 = self._log_w.copy()
        else:
            self._P = _stack_of(P, self._x.shape[0])


def _spread_excess(x: NDArray, P_in: NDArray, P_out: NDArray, violated: NDArray,
                   rng: np.random.Generator) -> NDArray:
    """``mi_excess="spread"``: what the MI bound took from each violating component,
    ``D_i = P_i − P_i'`` (its positive semi-definite part), moved into the component's
    mean, ``x_i ← x_i + D_i^(1/2) ε_i``, ``ε_i ~ N(0, I)``: the mixture's covariance
    ``Σ w_i (P_i + (x_i − x̂)(x_i − x̂)ᵀ)`` is kept in expectation. Without it (the
    paper), once the means have contracted (no resampling, no mean noise) the bound
    ``h² Ĉ`` shrinks with them and the belief grows overconfident: on a linear-Gaussian
    model, 0.42 of the Kalman variance (tests/filters/test_linear_exact.py)."""
    idx = np.flatnonzero(violated)
    root = psd_part_root(P_in[idx] - P_out[idx])
    out = x.copy()
    out[idx] += np.einsum("nij,nj->ni", root, rng.standard_normal((idx.size, x.shape[1])))
    return out


def _iterated(
    model: Model, z: NDArray, k: int, context: object, x: NDArray, P: NDArray, R: NDArray,
    x_new: NDArray, iterations: int,
) -> tuple[NDArray, NDArray]:
    """The iterated EKF update of every component: ``iterations − 1`` Gauss–Newton steps
    from the first update ``x_new``. At the iterate ``x⁺``, with ``H⁺ = H(x⁺)``, the
    innovation ``ν = z − h(x⁺) − H⁺(x − x⁺)`` gives ``x⁺ ← x + K ν`` (eq. 10, 12 with
    ``H⁺``) and the last ``P⁺`` in Joseph form (eq. 13). The weights (eq. 11) stay those of
    the predicted mean."""
    P_new = P
    for _ in range(iterations - 1):
        H = model.H(x_new, k, context)
        nu = model.residual(z, model.h(x_new, k, context)) + np.einsum(
            "nmi,ni->nm", H, x_new - x)
        x_new, P_new, _ = ekf_update(x, P, nu, H, R)
    return x_new, P_new


def _distinct(a: NDArray) -> tuple[NDArray, NDArray]:
    """Distinct values of ``a`` and the index of each entry among them (``np.unique`` with
    ``return_inverse``; a linear pass when ``a`` is sorted, as every scheme returns it)."""
    if a.size and np.all(a[1:] >= a[:-1]):
        new = np.empty(a.shape, dtype=bool)
        new[0] = True
        np.not_equal(a[1:], a[:-1], out=new[1:])
        return a[new], np.cumsum(new) - 1
    u, inv = np.unique(a, return_inverse=True)
    return u, inv.ravel()


def _stack_of(M: NDArray, N: int) -> NDArray:
    """``N`` copies of ``M`` (n, n) as a writable (N, n, n) stack (entry by entry for small
    ``n``, where broadcasting over the trailing axes is slow)."""
    n = M.shape[-1]
    out = np.empty((N, n, n))
    if n > 3:
        out[:] = M
        return out
    for i in range(n):
        for j in range(n):
            out[:, i, j] = M[i, j]
    return out


def _log_likelihood_of_branches(
    model: Model, z: NDArray, P: NDArray, branches: list, R: NDArray
) -> NDArray:
    """``log Σ_b π_b N(ν_b; 0, H_b P H_bᵀ + R)`` (N,) for the given branches."""
    terms = []
    for b in branches:
        S = innovation_covariance(b.H, P, R)  # eq. (9)
        terms.append(b.log_prior + log_gaussian(model.residual(z, b.zhat), S))
    if len(terms) == 1:
        return terms[0]
    if len(terms) == 2:
        return np.logaddexp(terms[0], terms[1])
    return logsumexp(np.stack(terms), axis=0)
