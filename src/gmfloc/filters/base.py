"""What every filter shares: the belief type, the interface, input checks.

Every filter is used the same way::

    filt = gmfloc.make_filter("gmf", model, n_particles=3000, rng=np.random.default_rng(1))
    filt.initialize(mean, cov)
    for k in range(1, K + 1):
        filt.predict(k)                      # x_{k|k-1}
        filt.update(k, z_k, context=c_k)     # z_k None: no measurement, predict only
        x_hat, P_hat = filt.estimate()

``filt.belief`` is a :class:`Mixture` (weights, means, covariances, or
``covs=None`` for the point masses of a particle filter) for plotting and
inspection, and ``filt.n_components`` the number of mixture components in use.

A filter class registers itself under its name with
:func:`gmfloc.filters.registry.register`; its options are the fields of its
``Options`` declaration (a :class:`~gmfloc.filters.options.FilterOptions`
dataclass), given as keywords and kept, checked, in ``filt.options``.

Beyond the loop: ``filt.log_evidence`` is ``log p(z_k | z_{1:k−1})`` of the last
update under the filter's own predictive belief (NaN before the first update and after a
predict-only step); ``filt.set_bounds(lower, upper)`` keeps every particle, component
mean or estimate inside a box (each one outside is projected onto it, coordinate by
coordinate, after initialisation, every predict, update and rejuvenation);
``filt.rejuvenate(fraction, mean, cov)`` replaces the lowest-weight ``fraction`` of the
particles or components by draws from ``N(mean, cov)`` (the augmented-MCL recovery).

Input checks: the prior must be finite, symmetric positive definite and no entry
beyond ``1e100`` (:data:`MAX_ABS_ENTRY`: their squares stay finite); an
:meth:`Filter.estimate` that is not finite (a model returning NaN or inf) raises
:class:`~gmfloc.errors.GmflocError` rather than returning NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import GmflocError, NotPositiveDefiniteError, ShapeError, check_array
from gmfloc.filters.options import FilterOptions
from gmfloc.models.protocol import Model
from gmfloc.numerics.gaussian import mixture_moments, sqrt_psd

__all__ = [
    "MAX_ABS_ENTRY",
    "Filter",
    "Mixture",
    "SingleGaussian",
    "check_finite_estimate",
    "replace_lowest",
    "uniform_log_w",
]

#: the largest magnitude of a prior mean or covariance entry a filter accepts
MAX_ABS_ENTRY = 1e100
#: the largest time step ``predict(k, dt)`` accepts (s): a year
MAX_DT_S = 3.2e7


@dataclass(frozen=True)
class Mixture:
    """A weighted set of Gaussians ``Σ w_i N(means_i, covs_i)``.

    ``log_w`` ``(N,)`` normalised log-weights, ``means`` ``(N, n)``,
    ``covs`` ``(N, n, n)`` or ``None`` for point masses (particles).
    """

    log_w: NDArray
    means: NDArray
    covs: NDArray | None = None

    @property
    def weights(self) -> NDArray:
        """Linear weights ``exp(log_w)``."""
        return np.exp(self.log_w)

    def __len__(self) -> int:
        return int(self.means.shape[0])

    def copy(self) -> Mixture:
        """A copy that owns its arrays (a snapshot the filter's later steps cannot change)."""
        return Mixture(self.log_w.copy(), self.means.copy(),
                       None if self.covs is None else self.covs.copy())

    def moments(self) -> tuple[NDArray, NDArray]:
        """Mean and covariance of the mixture
        (:func:`~gmfloc.numerics.gaussian.mixture_moments`)."""
        return mixture_moments(self.log_w, self.means, self.covs)


def check_finite_estimate(name: str, k: int | None, mean: NDArray, cov: NDArray) -> None:
    """A :class:`GmflocError` naming filter ``name`` and step ``k`` unless ``mean`` and
    ``cov`` are finite."""
    if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(cov))):
        raise GmflocError(f"{name}: the estimate at step {k} is not finite (NaN or inf): "
                          "the model's measurement or dynamics gave NaN or inf")


def uniform_log_w(N: int) -> NDArray:
    """Log-weights ``log(1/N)``."""
    return np.full(N, -np.log(N))


class Filter:
    """Base class of all filters: validation and the shared interface.

    Subclasses implement ``_initialize(mean, cov, L)``, ``_predict(k)``,
    ``_update(k, z, context)`` and the ``belief`` property, and declare their options
    as ``Options``. ``options`` are keywords of that declaration (an unknown one or a
    bad value is an :class:`~gmfloc.errors.OptionError`), kept in ``self.options``.

    A deterministic filter (``stochastic = False``: EKF, UKF) accepts any positive
    integer ``n_particles`` and any ``rng`` (generator, int seed or ``None``) and
    ignores them: ``N = 1`` and ``rng`` is ``None``.
    """

    name: ClassVar[str] = ""
    #: False for deterministic filters (EKF, UKF), which need no generator
    stochastic: ClassVar[bool] = True
    #: the option declaration (set by ``register``)
    Options: ClassVar[type[FilterOptions]]

    def __init__(
        self,
        model: Model,
        n_particles: int = 1000,
        rng: np.random.Generator | int | None = None,
        **options: Any,
    ) -> None:
        for attr in ("n", "q", "m", "f", "h"):
            if not hasattr(model, attr):
                raise GmflocError(f"model: {type(model).__name__} lacks {attr!r} of the protocol")
        if isinstance(n_particles, bool) or not isinstance(n_particles, int | np.integer):
            raise GmflocError(f"n_particles: expected a positive integer, got {n_particles!r}")
        if n_particles < 1 or (self.stochastic and n_particles < 2):
            raise GmflocError(f"n_particles: expected an integer >= 2, got {n_particles}")
        self.model = model
        self.N = int(n_particles) if self.stochastic else 1
        self.rng: np.random.Generator | None
        seed = isinstance(rng, int | np.integer) and not isinstance(rng, bool)
        if not (isinstance(rng, np.random.Generator) or seed or (
                rng is None and not self.stochastic)):
            raise GmflocError(
                f"rng: expected a numpy.random.Generator or an int seed, got {rng!r}"
            )
        if not self.stochastic:
            self.rng = None  # never drawn from
        elif isinstance(rng, np.random.Generator):
            self.rng = rng
        else:
            self.rng = np.random.default_rng(int(rng))  # type: ignore[arg-type]
        self.options = type(self).Options.from_mapping(options)
        self._ready = False
        self.k: int | None = None
        #: ``log p(z_k | z_{1:k−1})`` of the last update; NaN before one / after a predict
        self.log_evidence: float = float("nan")
        self._bounds: tuple[NDArray, NDArray] | None = None

    def __repr__(self) -> str:
        """``GMF(model=RadioModel(n=2), n_particles=3000, k=12, options={…})``: the filter's
        name, model, size, last step (``None`` before ``initialize``) and the options that
        differ from their defaults."""
        defaults = type(self).Options().as_dict()
        changed = {k: v for k, v in self.options.as_dict().items() if defaults.get(k) != v}
        size = f", n_particles={self.N}" if self.stochastic else ""
        extra = f", options={changed!r}" if changed else ""
        return (f"{type(self).__name__}(model={type(self.model).__name__}(n={self.model.n})"
                f"{size}, k={self.k}{extra})")

    # --- public interface ------------------------------------------------------
    def initialize(self, mean: ArrayLike, cov: ArrayLike) -> None:
        """Start from the prior ``N(mean, cov)``; ``cov`` must be SPD ``(n, n)``."""
        n = self.model.n
        mean = check_array("mean", mean, (n,))
        cov = np.asarray(cov, dtype=float)
        if cov.shape != (n, n):
            raise ShapeError(f"cov: expected shape ({n}, {n}), got {cov.shape}")
        if not np.all(np.isfinite(cov)):
            raise NotPositiveDefiniteError("cov: contains NaN or inf")
        for name, a in (("mean", mean), ("cov", cov)):
            if np.max(np.abs(a), initial=0.0) > MAX_ABS_ENTRY:
                raise GmflocError(f"{name}: an entry beyond {MAX_ABS_ENTRY:g} (got "
                                  f"{np.max(np.abs(a)):g}): too large to filter with")
        if not np.allclose(cov, cov.T, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(cov).max())):
            raise NotPositiveDefiniteError("cov: expected a symmetric matrix")
        cov = 0.5 * (cov + cov.T)
        try:
            L = np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:
            lam = np.linalg.eigvalsh(cov)[0]
            raise NotPositiveDefiniteError(
                "cov: expected a symmetric positive definite matrix "
                f"(smallest eigenvalue {lam:.3g})"
            ) from None
        self._initialize(mean, cov, L)
        self._ready = True
        self.k = 0
        self.log_evidence = float("nan")
        if self._bounds is not None:
            self._apply_bounds()

    def predict(self, k: int, dt: float | None = None) -> None:
        """Time update from step ``k−1`` to ``k`` (the model's transition of step ``k``).

        ``dt`` (s, optional): the time since the last step, for a variable-rate stream — the
        transition of ``model.for_time_step(dt)`` is used for this step only (for the random
        walks of the radio models: ``Q = q · dt``). A model with a fixed step refuses it
        (:class:`~gmfloc.errors.GmflocError`, nothing changed)."""
        self._require_ready()
        if dt is None:
            self._predict(int(k))
        else:
            if isinstance(dt, bool) or not isinstance(dt, int | float | np.floating | np.integer) \
                    or not (math.isfinite(dt) and 0 < dt <= MAX_DT_S):
                raise GmflocError(f"dt: expected a time step in (0, {MAX_DT_S:g}] s, got {dt!r}")
            model = self.model
            self.model = model.for_time_step(float(dt))
            try:
                self._predict(int(k))
            finally:
                self.model = model
        self.k = int(k)
        self.log_evidence = float("nan")
        if self._bounds is not None:
            self._apply_bounds()

    def update(self, k: int, z: ArrayLike | None = None, context: object = None) -> None:
        """Measurement update with ``z`` of step ``k``; ``z=None`` means no measurement.

        ``z`` has one value per channel measured at ``k`` (``model.channels(k, context)``);
        a scalar is accepted for a single channel. ``context`` goes to the
        model's measurement functions unchanged.
        """
        self._require_ready()
        if z is None:
            self.log_evidence = float("nan")
            return
        z = self._check_z(int(k), z, context)
        if z.shape[0] == 0:
            self.log_evidence = float("nan")
            return
        evidence = self._update(int(k), z, context)
        self.log_evidence = float("nan") if evidence is None else float(evidence)
        self.k = int(k)
        if self._bounds is not None:
            self._apply_bounds()

    def step(self, k: int, z: ArrayLike | None = None, context: object = None) -> None:
        """``predict(k)`` then ``update(k, z, context)``."""
        self.predict(k)
        self.update(k, z, context)

    def estimate(self) -> tuple[NDArray, NDArray]:
        """Posterior mean ``(n,)`` and covariance ``(n, n)``; a :class:`GmflocError` when
        they are not finite (the model gave NaN or inf)."""
        self._require_ready()
        mean, cov = self.belief.moments()
        check_finite_estimate(self.name, self.k, mean, cov)
        return mean, cov

    # --- bounds and recovery -----------------------------------------------------
    @property
    def bounds(self) -> tuple[NDArray, NDArray] | None:
        """The box ``(lower, upper)`` (copies, ``(n,)`` each) or ``None`` (no box)."""
        if self._bounds is None:
            return None
        return self._bounds[0].copy(), self._bounds[1].copy()

    def set_bounds(self, lower: ArrayLike | None, upper: ArrayLike | None = None) -> None:
        """Keep the state inside ``lower ≤ x ≤ upper`` (``(n,)`` each, ``±inf`` allowed;
        ``lower=None`` with ``upper=None`` clears the box).

        From now on every particle or component mean (the EKF/UKF: the mean) outside the
        box is projected onto it, ``x ← min(max(x, lower), upper)``, after initialisation
        (the prior draws), every predict, update and :meth:`rejuvenate`; when the filter
        is already initialised, the projection is applied at once. NaN, a wrong shape or
        ``lower > upper`` anywhere is a :class:`GmflocError`.
        """
        if lower is None and upper is None:
            self._bounds = None
            return
        n = self.model.n
        lo = np.full(n, -np.inf) if lower is None else np.asarray(lower, dtype=float)
        hi = np.full(n, np.inf) if upper is None else np.asarray(upper, dtype=float)
        for name, a in (("lower", lo), ("upper", hi)):
            if a.shape != (n,):
                raise ShapeError(f"{name}: expected shape ({n},), got {a.shape}")
            if np.any(np.isnan(a)):
                raise GmflocError(f"{name}: contains NaN (use ±inf for no bound)")
        if np.any(lo > hi):
            raise GmflocError(f"bounds: lower {lo.tolist()} exceeds upper {hi.tolist()}")
        if np.any(lo == np.inf) or np.any(hi == -np.inf):
            raise GmflocError("bounds: lower = +inf or upper = −inf leaves no state")
        self._bounds = (lo.copy(), hi.copy())
        if self._ready:
            self._apply_bounds()

    def rejuvenate(self, fraction: float, mean: ArrayLike, cov: ArrayLike,
                   weight: float | None = None) -> None:
        """Replace the lowest-weight ``fraction`` ∈ (0, 1] of the particles or components
        by draws from ``N(mean, cov)`` (projected into the bounds), with this filter's
        generator; what each filter does exactly is in its ``_rejuvenate``. ``mean``
        ``(n,)``, ``cov`` SPD ``(n, n)``."""
        self._require_ready()
        if isinstance(fraction, bool) or not isinstance(
                fraction, int | float | np.integer | np.floating) or not 0.0 < fraction <= 1.0:
            raise GmflocError(f"fraction: expected a number in (0, 1], got {fraction!r}")
        n = self.model.n
        mean = check_array("mean", mean, (n,))
        cov = np.asarray(cov, dtype=float)
        if cov.shape != (n, n):
            raise ShapeError(f"cov: expected shape ({n}, {n}), got {cov.shape}")
        if not np.all(np.isfinite(cov)) or not np.allclose(cov, cov.T, rtol=1e-9):
            raise NotPositiveDefiniteError("cov: expected a finite symmetric matrix")
        cov = 0.5 * (cov + cov.T)
        try:
            L = np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:
            raise NotPositiveDefiniteError(
                "cov: expected a symmetric positive definite matrix") from None
        if weight is not None and not (isinstance(weight, int | float | np.floating)
                                       and 0.0 < weight < 1.0):
            raise GmflocError(f"weight: expected a number in (0, 1), got {weight!r}")
        self._rejuvenate(float(fraction), mean, cov, L, weight)
        if self._bounds is not None:
            self._apply_bounds()

    def _n_replaced(self, fraction: float, M: int | None = None) -> int:
        """``⌈fraction · M⌉`` (at least 1, at most ``M``), the count :meth:`rejuvenate`
        replaces among ``M`` particles or components (default ``N``)."""
        M = self.N if M is None else int(M)
        return int(min(M, max(1, np.ceil(fraction * M - 1e-9))))

    def _clip(self, x: NDArray) -> NDArray:
        """``x`` ``(N, n)`` projected into the bounds (unchanged rows stay bit-identical)."""
        lo, hi = self._bounds  # type: ignore[misc]
        out = np.array(x, dtype=float)  # a copy: the caller's array is left alone
        # column by column, bounded columns only (broadcasting over a trailing axis of
        # 2 or 3 costs several times a plain pass; an unbounded offset column is skipped)
        for j in range(out.shape[1]):
            if lo[j] > -np.inf:
                np.maximum(out[:, j], lo[j], out=out[:, j])
            if hi[j] < np.inf:
                np.minimum(out[:, j], hi[j], out=out[:, j])
        return out

    def _apply_bounds(self) -> None:
        """Project the filter's means / particles into ``self._bounds`` (subclasses)."""
        self._x = self._clip(self._x)  # type: ignore[has-type]

    def _rejuvenate(self, fraction: float, mean: NDArray, cov: NDArray, L: NDArray,
                    weight: float | None = None) -> None:
        raise NotImplementedError

    @property
    def belief(self) -> Mixture:
        raise NotImplementedError

    @property
    def n_components(self) -> int:
        """Number of mixture components in use."""
        self._require_ready()
        return len(self.belief)

    # --- helpers ---------------------------------------------------------------
    def _require_ready(self) -> None:
        if not self._ready:
            raise GmflocError(f"{self.name}: call initialize(mean, cov) first")

    def _check_z(self, k: int, z: ArrayLike, context: object) -> NDArray:
        try:
            z_arr = np.asarray(z, dtype=float)
        except (TypeError, ValueError):
            raise ShapeError(f"z: expected numbers, got {z!r}") from None
        m_k = len(self.model.channels(k, context))
        if z_arr.ndim == 0:
            z_arr = z_arr.reshape(1)
        if z_arr.shape != (m_k,):
            raise ShapeError(
                f"z: expected shape ({m_k},) for the channels measured at step {k}, "
                f"got {z_arr.shape}"
            )
        if not np.all(np.isfinite(z_arr)):
            raise ShapeError(f"z: contains NaN or inf at step {k} (pass z=None for no measurement)")
        return z_arr

    def _noise(self, k: int, N: int) -> NDArray:
        """Process-noise draws ``w ~ N(0, Q(k))`` shaped ``(N, q)``.

        ``G = sqrt_psd(Q)`` is cached while ``Q(k)`` keeps its value; a diagonal ``G``
        scales the draws column by column (the same numbers as ``ε Gᵀ``, whose other
        terms are exact zeros, without the small-matrix product).
        """
        Q = np.asarray(self.model.Q(k), dtype=float)
        cache = self.__dict__.get("_noise_cache")
        if cache is None or cache[0].shape != Q.shape or not np.array_equal(cache[0], Q):
            G = sqrt_psd(Q)
            diag = np.diag(G).copy() if np.count_nonzero(G - np.diag(np.diag(G))) == 0 else None
            cache = self._noise_cache = (Q.copy(), G, diag)
        _, G, diag = cache
        eps = self.rng.standard_normal((N, G.shape[1]))  # type: ignore[union-attr]
        if diag is None or G.shape[0] != G.shape[1]:
            return eps @ G.T
        for j in range(diag.shape[0]):
            eps[:, j] *= diag[j]
        return eps

    def _initialize(self, mean: NDArray, cov: NDArray, L: NDArray) -> None:
        raise NotImplementedError

    def _predict(self, k: int) -> None:
        raise NotImplementedError

    def _update(self, k: int, z: NDArray, context: object) -> float:
        """The measurement update; returns ``log p(z_k | z_{1:k−1})`` (the evidence)."""
        raise NotImplementedError


def replace_lowest(log_w: NDArray, M: int, weight: float | None = None
                   ) -> tuple[NDArray, NDArray]:
    """The indices of the ``M`` lowest log-weights (ties: the first ones) and the new
    normalised log-weights: with ``weight=None`` those ``M`` set to ``log(1/N)`` before
    renormalising; else the ``M`` share ``weight`` equally and the others keep their
    proportions in ``1 − weight``."""
    N = log_w.shape[0]
    idx = np.argsort(log_w, kind="stable")[:M]
    lw = log_w.copy()
    if weight is None:
        lw[idx] = -np.log(N)
        return idx, lw - float(np.logaddexp.reduce(lw))
    keep = np.ones(N, bool)
    keep[idx] = False
    if M < N:
        lw[keep] += np.log1p(-weight) - float(np.logaddexp.reduce(lw[keep]))
    lw[idx] = np.log(weight / M) if M < N else -np.log(N)
    return idx, lw


class SingleGaussian(Filter):
    """Base of the one-Gaussian filters (EKF, UKF): belief ``N(x, P)``, no randomness."""

    stochastic = False

    @property
    def belief(self) -> Mixture:
        self._require_ready()
        return Mixture(np.zeros(1), self._x, self._P)

    def _initialize(self, mean: NDArray, cov: NDArray, L: NDArray) -> None:
        self._x, self._P = mean[None].copy(), cov[None].copy()

    def _rejuvenate(self, fraction: float, mean: NDArray, cov: NDArray, L: NDArray,
                    weight: float | None = None) -> None:
        """The moments of the mixture ``(1 − f) N(x, P) + f N(mean, cov)`` (``f`` the
        ``weight`` when given, else ``fraction``): ``x ← x + f d``, ``P ← (1 − f) P +
        f cov + f (1 − f) d dᵀ`` with ``d = mean − x`` (a single Gaussian cannot hold the
        alternative beside the belief, so it takes their moments)."""
        f = fraction if weight is None else weight
        with np.errstate(divide="ignore"):  # f = 1: the belief's weight is 0
            log_w = np.log([1.0 - f, f])
        x, P = mixture_moments(log_w, np.stack([self._x[0], mean]), np.stack([self._P[0], cov]))
        self._x, self._P = x[None], P[None]
