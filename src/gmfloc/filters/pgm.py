"""PGM-DS and PGM-DU — particle Gaussian mixture filters with DBSCAN.

Particles as in the PF, with a Gaussian mixture built from them at every step
that has a measurement (Kim et al., the paper's §II-B and Table I). The options
are declared once in :class:`PGMDSOptions` and :class:`PGMDUOptions`; the steps
below name the ones they use.

1. predict the particles as in the PF;
2. cluster them with DBSCAN (``eps``, ``min_pts``; ``dbscan_method`` ``"auto"`` runs
   the fastest of the exact variants of :mod:`gmfloc.numerics.dbscan`, which give
   identical labels, or forces one); noise points (label −1) take
   no part (``noise="drop"``, the paper's) or form one more cluster
   (``noise="component"``: :func:`noise_component`); no cluster at all → one cluster
   of all particles;
3. merge, repeatedly, the two clusters whose Mahalanobis distance between
   means under the average of their covariances (+1e-8 I) is smallest and
   below ``merge_threshold`` (default ``χ²⁻¹(0.05, n)``, compared with the
   distance itself, as the reference code does); drop clusters with fewer than
   2 members; ``π_c = |c| / Σ|c|``, ``μ_c, Σ_c`` the clusters' sample mean and
   covariance (eq. 3);
4. update each component:

   * **PGM-DS** (``"pgm-ds"``): ``ζ_j = h(x_j)`` (``innovation="consistent"``, the
     default); ``ẑ_c`` their cluster mean, ``P_xz, P_zz`` the cluster sample
     cross/auto covariances, ``P_zz += R`` — exact on linear-Gaussian models.
     ``innovation="reference"`` draws ``ζ_j = h(x_j) + v_j``, ``v_j ~ N(0, R)`` (the
     reference code's form, which reproduces the paper's numbers): ``R`` then enters
     ``P_zz`` twice, so the posterior covariance is too large (by 50 % on a
     linear-Gaussian model with ``H P Hᵀ = R``);
   * **PGM-DU** (``"pgm-du"``): ``ẑ_c, P_xz, P_zz`` from the unscented
     transform of ``(μ_c, Σ_c)`` (``alpha, beta, kappa``);

   then ``K = P_xz P_zz⁻¹``, ``μ_c += K (z − ẑ_c)``, ``Σ_c −= K P_zz Kᵀ`` and
   ``π_c ∝ π_c N(z − ẑ_c; 0, R)`` (the reference) or ``N(z − ẑ_c; 0, P_zz)``
   (``weight_cov``);
5. symmetrise and eigen-floor every ``Σ_c``, draw ``N`` new particles from
   ``Σ π_c N(μ_c, Σ_c)`` (components chosen by ``scheme``).

Estimate: right after an update the mixture's mean and covariance; after a
prediction with no update, the particles' mean and covariance. ``belief`` is
the mixture built at the last update (a single Gaussian, the prior, before the
first); ``particles`` the current particle cloud. ``n_components`` is the
number of clusters of the last update.

Evidence: ``log p(z_k | z_{1:k−1}) ≈ log Σ_c π_c N(ν_c; 0, P_zz,c)`` (the clusters'
weights before the update). A model with an outlier component (the protocol's
``outlier_terms``) has each cluster's update weighed by the reading's posterior
probability of being clean for it, and ``(1 − ε) N + ε U`` in its weight and the evidence
(:func:`gmfloc.numerics.kalman.outlier_gated`). Bounds project the particles and the
component means.
``rejuvenate``: a random ``fraction`` of the (equally weighted) particles, chosen with
the filter's generator, is redrawn from the given Gaussian, and the belief becomes
``(1 − f) · mixture + f · N(mean, cov)``.

``refine="kmeans"`` also fits K-means with ``K = 1 … C−1`` clusters (at most 8)
and keeps the mixture with the highest likelihood of the particles, as the
reference implementation tried.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from gmfloc.filters.base import Filter, Mixture, uniform_log_w
from gmfloc.filters.options import FilterOptions, Range, Scheme, option
from gmfloc.filters.registry import register
from gmfloc.models.protocol import Model, outlier_terms
from gmfloc.numerics.dbscan import dbscan
from gmfloc.numerics.gaussian import (
    cholesky,
    cluster_moments,
    floor_eigenvalues,
    log_gaussian,
    logsumexp,
    mixture_log_pdf,
    sample_gaussian,
    symmetrize,
    weighted_mean_cov,
)
from gmfloc.numerics.kalman import (
    check_ut_params,
    gain_update,
    outlier_gated,
    sigma_points,
    unscented_measurement,
)
from gmfloc.numerics.resampling import normalize_log_weights, resample

__all__ = [
    "PGMDS",
    "PGMDU",
    "PGMDSOptions",
    "PGMDUOptions",
    "PGMOptions",
    "cluster_moments",
    "dbscan_clusters",
    "merge_clusters",
    "noise_component",
]


@dataclass(frozen=True)
class PGMOptions(FilterOptions):
    """The options PGM-DS and PGM-DU share (eps, min_pts: the paper's tricyclist values)."""

    eps: float = option(5.0, "DBSCAN neighbourhood radius", within=Range(0.0, lo_open=True))
    min_pts: int = option(8, "DBSCAN minimum neighbours of a core point", within=Range(1))
    merge_threshold: float | None = option(
        None, "merge clusters closer than this Mahalanobis distance; None: χ²⁻¹(0.05, n)",
        within=Range(0.0))
    weight_cov: Literal["R", "S"] = option(
        "R", "reweight components by N(z − ẑ_c; 0, R) or N(z − ẑ_c; 0, P_zz)")
    refine: Literal["kmeans"] | None = option(
        None, "also try K-means with fewer clusters, keep the likeliest mixture")
    scheme: Scheme = option("systematic", "how the new particles' components are drawn")  # noqa: RUF009
    noise: Literal["drop", "component"] = option(
        "drop", "DBSCAN's noise points: take no part (the paper's) or form one more "
        "component, so the mixture keeps the cloud's mass and spread")
    dbscan_method: Literal["auto", "grid", "pairs", "sklearn"] = option(
        "auto", "DBSCAN implementation, all with the same labels (auto: the fastest by a "
        "cost model corrected by measured times)")


@dataclass(frozen=True)
class PGMDSOptions(PGMOptions):
    """PGM-DS's options: the shared ones and the innovation form."""

    innovation: Literal["reference", "consistent"] = option(
        "consistent", "predicted measurements h(x_j) (exact on linear models) or "
        "h(x_j) + v_j (the reference code: R counted twice)")


@dataclass(frozen=True)
class PGMDUOptions(PGMOptions):
    """PGM-DU's options: the shared ones and the UT parameters (the paper's values)."""

    alpha: float = option(0.01, "UT spread α", allowed="a number > 0, finite")
    beta: float = option(2.0, "UT prior-knowledge parameter β", allowed="a finite number")
    kappa: float = option(0.0, "UT secondary scaling κ", allowed="a finite number")

    def check(self) -> None:
        check_ut_params(self.alpha, self.beta, self.kappa)


def dbscan_clusters(
    x: NDArray, eps: float, min_pts: int, method: str = "auto"
) -> tuple[NDArray, int]:
    """DBSCAN labels (−1 = noise) and cluster count; all one cluster if none is found.

    ``method`` picks the implementation (:func:`gmfloc.numerics.dbscan.dbscan`; the
    labels do not depend on it).
    """
    labels = dbscan(x, eps, min_pts, method)
    C = int(labels.max()) + 1
    if C == 0:
        return np.zeros(x.shape[0], dtype=np.intp), 1
    return labels, C


def noise_component(labels: NDArray, C: int) -> tuple[NDArray, int]:
    """The unclustered points (label −1) as cluster ``C`` when there are at least two
    (option ``noise="component"``): on a cloud much wider than ``eps`` DBSCAN finds a
    few dense spots and calls most particles noise, and a mixture of the spots alone
    would put all the belief's weight there — sure of a place the particles barely
    favour. With the component the mixture keeps the cloud's mass and spread."""
    noise = labels < 0
    if np.count_nonzero(noise) < 2:
        return labels, C
    out = labels.copy()
    out[noise] = C
    return out, C + 1


def merge_clusters(
    x: NDArray, labels: NDArray, C: int, threshold: float
) -> tuple[NDArray, int]:
    """Merge clusters closer than ``threshold`` (Mahalanobis), drop those below 2 members.

    Loops over merges (at most ``C − 1``), never over particles; pooled moments
    of two merged clusters are exact. Returns relabelled ``labels`` (−1 =
    unused) with clusters numbered ``0 … C'−1``.
    """
    n = x.shape[1]
    counts, means, covs = cluster_moments(x, labels, C)
    alive = np.ones(C, dtype=bool)
    eye = 1e-8 * np.eye(n)
    while alive.sum() > 1:
        idx = np.flatnonzero(alive)
        i, j = np.triu_indices(idx.size, k=1)
        a, b = idx[i], idx[j]
        delta = means[a] - means[b]
        S = 0.5 * (covs[a] + covs[b]) + eye
        d2 = np.einsum("pi,pi->p", delta, np.linalg.solve(S, delta[..., None])[..., 0])
        p = int(np.argmin(d2))
        if not np.sqrt(max(d2[p], 0.0)) < threshold:
            break
        ca, cb = a[p], b[p]
        na, nb = counts[ca], counts[cb]
        nt = na + nb
        mu = (na * means[ca] + nb * means[cb]) / nt
        second = (
            (na - 1) * covs[ca] + na * np.outer(means[ca], means[ca])
            + (nb - 1) * covs[cb] + nb * np.outer(means[cb], means[cb])
            - nt * np.outer(mu, mu)
        )
        counts[ca], means[ca], covs[ca] = nt, mu, symmetrize(second / max(nt - 1.0, 1.0))
        alive[cb] = False
        labels = np.where(labels == cb, ca, labels)
    alive &= counts >= 2
    new_id = np.full(C + 1, -1, dtype=np.intp)  # index C maps label −1 to −1
    new_id[np.flatnonzero(alive)] = np.arange(int(alive.sum()))
    labels = new_id[labels]
    C_new = int(alive.sum())
    if C_new == 0:  # nothing survived: one cluster of all particles
        return np.zeros_like(labels), 1
    return labels, C_new


class _PGM(Filter):
    """Common machinery of PGM-DS and PGM-DU (see the module docstring)."""

    options: PGMOptions

    def __init__(
        self,
        model: Model,
        n_particles: int = 1000,
        rng: np.random.Generator | int | None = None,
        **options: Any,
    ) -> None:
        super().__init__(model, n_particles, rng, **options)
        mt = self.options.merge_threshold
        from scipy.special import chdtri

        self.merge_threshold = float(chdtri(model.n, 0.95)) if mt is None else mt  # χ²⁻¹(0.05, n)

    # --- belief ------------------------------------------------------------------
    @property
    def belief(self) -> Mixture:
        """The Gaussian mixture built at the last measurement update."""
        self._require_ready()
        return self._mix

    @property
    def particles(self) -> Mixture:
        """The current, equally weighted particle cloud (``covs=None``)."""
        self._require_ready()
        return Mixture(uniform_log_w(self.N), self._x, None)

    def estimate(self) -> tuple[NDArray, NDArray]:
        self._require_ready()
        if self._fresh:
            return self._mix.moments()
        mean, cov = weighted_mean_cov(self._x)
        return mean, cov

    # --- steps -------------------------------------------------------------------
    def _initialize(self, mean: NDArray, cov: NDArray, L: NDArray) -> None:
        self._x = sample_gaussian(self.rng, mean, L, size=self.N)
        self._mix = Mixture(np.zeros(1), mean[None].copy(), cov[None].copy())
        self._fresh = True

    def _predict(self, k: int) -> None:
        self._x = self.model.f(self._x, k, self._noise(k, self.N))
        self._fresh = False

    def _update(self, k: int, z: NDArray, context: object) -> float:
        x = self._x
        labels, C = self._clusters(x)
        counts, mu, Sigma = cluster_moments(x, labels, C)
        log_pi = np.log(counts / counts.sum())
        R = self.model.R(k, z, context)
        zhat, Pxz, Pzz, Sigma = self._measurement_moments(k, z, context, x, labels, C, mu, Sigma, R)
        nu = self.model.residual(z, zhat)
        prior_mu, prior_Sigma = mu, Sigma
        mu, Sigma = gain_update(mu, Sigma, nu, Pxz, Pzz)
        log_pred = log_gaussian(nu, Pzz)
        outlier = outlier_terms(self.model, z, k, context)
        if outlier is not None:  # each cluster's update weighed by how clean z is for it
            mu, Sigma, log_pred = outlier_gated(prior_mu, prior_Sigma, mu, Sigma, log_pred,
                                                outlier)
        evidence = logsumexp(log_pi + log_pred)
        S_w = R if self.options.weight_cov == "R" else Pzz
        log_pi = normalize_log_weights(log_pi + (log_pred if S_w is Pzz else log_gaussian(nu, S_w)))
        Sigma = floor_eigenvalues(Sigma, rel=1e-9, abs_floor=1e-12)
        comp = resample(self.options.scheme, log_pi, self.rng, self.N)
        self._x = sample_gaussian(self.rng, mu[comp], cholesky(Sigma), index=comp)
        self._mix = Mixture(log_pi, mu, Sigma)
        self._fresh = True
        return float(evidence)

    def _apply_bounds(self) -> None:
        self._x = self._clip(self._x)
        m = self._mix
        self._mix = Mixture(m.log_w, self._clip(m.means), m.covs)

    def _rejuvenate(self, fraction: float, mean: NDArray, cov: NDArray, L: NDArray,
                    weight: float | None = None) -> None:
        # equally weighted particles: the re-drawn share is their weight
        M = self._n_replaced(fraction if weight is None else weight)
        idx = self.rng.choice(self.N, size=M, replace=False)
        x = self._x.copy()
        x[idx] = sample_gaussian(self.rng, mean, L, size=M)
        self._x = x
        f = M / self.N
        m = self._mix
        log_w = np.concatenate([m.log_w + np.log1p(-f) if f < 1.0 else
                                np.full(m.log_w.shape, -np.inf), [np.log(f)]])
        keep = np.isfinite(log_w)
        self._mix = Mixture(normalize_log_weights(log_w[keep]),
                            np.concatenate([m.means, mean[None]])[keep],
                            np.concatenate([m.covs, cov[None]])[keep])

    def _clusters(self, x: NDArray) -> tuple[NDArray, int]:
        o = self.options
        labels, C = dbscan_clusters(x, o.eps, o.min_pts, o.dbscan_method)
        labels, C = merge_clusters(x, labels, C, self.merge_threshold)
        if o.refine == "kmeans" and C > 1:
            labels, C = self._kmeans_refine(x, labels, C)
        if o.noise == "component":
            labels, C = noise_component(labels, C)
        return labels, C

    def _kmeans_refine(self, x: NDArray, labels: NDArray, C: int) -> tuple[NDArray, int]:
        """Keep the best-likelihood mixture among DBSCAN's and K-means with K < C."""
        from sklearn.cluster import KMeans  # scikit-learn loads on first use (fast start)

        def score(lab: NDArray, c: int) -> float:
            counts, mu, Sigma = cluster_moments(x, lab, c)
            ok = counts >= 2
            Sigma = floor_eigenvalues(Sigma[ok], rel=1e-9, abs_floor=1e-12)
            return float(mixture_log_pdf(x, np.log(counts[ok]), mu[ok], Sigma).sum())

        best = (score(labels, C), labels, C)
        for K in range(1, min(C - 1, 8) + 1):
            seed = int(self.rng.integers(2**31 - 1))
            lab = KMeans(n_clusters=K, n_init=1, random_state=seed).fit_predict(x).astype(np.intp)
            s = score(lab, K)
            if s > best[0]:
                best = (s, lab, K)
        return best[1], best[2]

    def _measurement_moments(
        self, k: int, z: NDArray, context: object, x: NDArray, labels: NDArray, C: int,
        mu: NDArray, Sigma: NDArray, R: NDArray,
    ) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        raise NotImplementedError


@register("pgm-ds")
class PGMDS(_PGM):
    """PGM filter with DBSCAN and sample (particle) statistics for the update;
    options: :class:`PGMDSOptions`."""

    Options = PGMDSOptions
    options: PGMDSOptions

    def _measurement_moments(self, k, z, context, x, labels, C, mu, Sigma, R):
        model, n = self.model, self.model.n
        zeta = model.h(x, k, context)
        if self.options.innovation == "reference":
            zeta = zeta + sample_gaussian(self.rng, np.zeros(R.shape[0]), cholesky(R), x.shape[0])
        ref = model.h(mu, k, context)  # angles are averaged relative to h(μ_c)
        dz = model.residual(zeta, ref[np.maximum(labels, 0)])
        _, m_joint, C_joint = cluster_moments(np.hstack([x, dz]), labels, C)
        zhat = ref + m_joint[:, n:]
        Pxz = C_joint[:, :n, n:]
        Pzz = symmetrize(C_joint[:, n:, n:] + R)
        return zhat, Pxz, Pzz, C_joint[:, :n, :n]


@register("pgm-du")
class PGMDU(_PGM):
    """PGM filter with DBSCAN and the unscented transform for the update;
    options: :class:`PGMDUOptions`."""

    Options = PGMDUOptions
    options: PGMDUOptions

    def _measurement_moments(self, k, z, context, x, labels, C, mu, Sigma, R):
        n, o = self.model.n, self.options
        Sigma = floor_eigenvalues(Sigma, rel=1e-9, abs_floor=1e-12)
        X, Wm, Wc = sigma_points(mu, Sigma, o.alpha, o.beta, o.kappa)
        Z = self.model.h(X.reshape(-1, n), k, context).reshape(C, X.shape[1], -1)
        zhat, Pxz, Pzz = unscented_measurement(X, Z, Wm, Wc, R, self.model.residual)
        return zhat, Pxz, Pzz, Sigma
