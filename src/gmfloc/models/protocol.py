"""The model protocol: what every filter needs to know about a system.

A model is a set of *batched* functions of the state. ``x`` is always ``(N, n)``
(``N`` particles or component means), and step ``k`` refers to the time
``t_k``; the transition of step ``k`` takes the state from ``t_{k−1}`` to
``t_k`` (the paper's eq. 6–7: ``x_{k|k−1} = f(x_{k−1}, w_k)``).

Dynamics (``q`` = process-noise dimension)::

    f(x, k, w)     -> (N, n)     x_k = f(x_{k-1}, w_k); w (N, q) or None = noise-free
    F(x, k)        -> (N, n, n)  ∂f/∂x at (x, w = 0)   [or (n, n): the same for all rows]
    Gamma(x, k)    -> (N, n, q)  ∂f/∂w at (x, w = 0)   [or (n, q)]
    Q(k)           -> (q, q)     covariance of w_k

Measurement at step ``k`` (``m_k`` = number of channels measured then, possibly 0)::

    channels(k, context)          -> (m_k,) int   indices of the channels measured at k
    h(x, k, context)              -> (N, m_k)     predicted measurement
    H(x, k, context)              -> (N, m_k, n)  ∂h/∂x
    R(k, z, context)              -> (m_k, m_k)   noise covariance (may depend on z)
    residual(z, zhat)             -> (N, m_k)     z − ẑ, angles wrapped to (−π, π]
    log_likelihood(z, x, k, context) -> (N,)      log p(z | x)
    branches(x, k, context)       -> [Branch]     the likelihood's mixture branches

A model whose likelihood is a mixture of Gaussian branches (the radio model's
LOS / NLOS) lists them in ``branches``: each a :class:`Branch` ``(log_prior
(N,), zhat (N, m_k), H (N, m_k, n))``, so that ``p(z | x) = Σ_b π_b N(z; ẑ_b, R)``.
The default is the single branch ``(0, h(x), H(x))``; filters that linearise use
``h``/``H`` (the dominant branch), and GMF's ``weight_cov="S"`` and
``branches="split"`` use the list.

A model whose Jacobians do not depend on the state (linear dynamics, e.g. the
radio model's random walk) may return one shared ``(n, n)`` / ``(n, q)``
matrix: the filters then propagate all covariances with two large matrix
products instead of ``N`` small ones.

**Outliers** (optional): a model whose likelihood is ``(1 − ε) p(z | x) + ε U(z)`` —
a clean part and a broad outlier density — says so with ``outlier_terms(z, k,
context)`` returning ``(log(1 − ε), log(ε U(z)))`` (or ``None`` where it has none):
:func:`outlier_terms`. The Kalman-type filters then weigh each component's update
by the reading's posterior probability of being clean for that component
(:func:`gmfloc.numerics.kalman.outlier_gated`), so a reading that one component's
prediction cannot explain moves that component no more than it moves the PF.

``context`` is whatever the step needs beyond the state and is passed through
by the filters unchanged (for the radio model: the robot position ``(2,)``);
models that need none ignore it.

:class:`Model` supplies the defaults: every channel measured at every step,
plain subtraction as the residual, and the Gaussian log-likelihood
``log N(residual(z, h(x)); 0, R)``. A concrete model subclasses it and sets
``n``, ``q`` and ``m`` (the number of measurement channels). A model never
imports a filter. :class:`AppendedWalk` is the dynamics of a wrapper that appends one
random-walk state to its base model's (the offset, slope and wall-loss wrappers).
"""

from __future__ import annotations

import copy
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from gmfloc.errors import ShapeError, check_array
from gmfloc.numerics.gaussian import log_gaussian

__all__ = [
    "AppendedWalk",
    "Branch",
    "MeasurementTerms",
    "Model",
    "block_augment",
    "check_model",
    "generic_measurement_terms",
    "measurement_terms",
    "outlier_terms",
    "wrap_angle",
]


class Branch(NamedTuple):
    """One Gaussian branch of a measurement likelihood: ``log π_b`` (N,),
    ``ẑ_b`` (N, m_k) and its Jacobian ``H_b`` (N, m_k, n)."""

    log_prior: NDArray
    zhat: NDArray
    H: NDArray


class MeasurementTerms(NamedTuple):
    """What a linearising filter needs at one step: the dominant ``ẑ = h(x)`` (N, m_k),
    ``H(x)`` (N, m_k, n), the likelihood's ``branches`` and ``log p(z | x)`` (N,) (``None``
    when no ``z`` was given)."""

    zhat: NDArray
    H: NDArray
    branches: list[Branch]
    log_lik: NDArray | None


def generic_measurement_terms(
    model: Model, x: NDArray, k: int, context: object = None, z: NDArray | None = None,
    branches: bool = True,
) -> MeasurementTerms:
    """:class:`MeasurementTerms` from the protocol methods: ``h`` and ``H``, ``branches``
    (``None`` unless ``branches``) and ``log_likelihood`` (``None`` unless ``z`` is given)."""
    return MeasurementTerms(
        model.h(x, k, context),
        model.H(x, k, context),
        model.branches(x, k, context) if branches else None,
        None if z is None else model.log_likelihood(z, x, k, context),
    )


def measurement_terms(
    model: Model, x: NDArray, k: int, context: object = None, z: NDArray | None = None,
    branches: bool = True,
) -> MeasurementTerms:
    """:class:`MeasurementTerms` of ``model`` at ``x``: through the model's optional fused
    method ``measurement_terms(x, k, context, z, branches)`` when it has one (the radio
    model: one geometry instead of four), else :func:`generic_measurement_terms`. Both give
    the same values (a fused method may fill ``branches`` even when not asked); it is an
    optimisation only, never required of a model."""
    fused = getattr(model, "measurement_terms", None)
    if fused is None:
        return generic_measurement_terms(model, x, k, context, z, branches)
    return fused(x, k, context, z, branches)


def outlier_terms(model: Model, z: NDArray, k: int, context: object = None
                  ) -> tuple[float, float] | None:
    """``(log(1 − ε), log(ε U(z)))`` of a model with an outlier component (its optional
    ``outlier_terms`` method, module docstring), else ``None``."""
    fn = getattr(model, "outlier_terms", None)
    return None if fn is None else fn(z, k, context)


def wrap_angle(a: NDArray) -> NDArray:
    """Wrap angles (rad) to ``(−π, π]``."""
    w = np.mod(np.asarray(a, dtype=float) + np.pi, 2.0 * np.pi) - np.pi
    return np.where(w == -np.pi, np.pi, w)


class Model:
    """Base class of the model protocol (see the module docstring)."""

    #: state dimension
    n: int
    #: process-noise dimension
    q: int
    #: number of measurement channels (the most that can be measured at one step)
    m: int

    # --- dynamics --------------------------------------------------------------
    def f(self, x: NDArray, k: int, w: NDArray | None = None) -> NDArray:
        raise NotImplementedError

    def F(self, x: NDArray, k: int) -> NDArray:
        raise NotImplementedError

    def Gamma(self, x: NDArray, k: int) -> NDArray:
        raise NotImplementedError

    def Q(self, k: int) -> NDArray:
        raise NotImplementedError

    def for_time_step(self, dt: float) -> Model:
        """The model whose transition spans ``dt`` seconds instead of one step
        (``Filter.predict(k, dt=dt)``, for variable-rate streams). The default refuses: a
        model with a fixed step (e.g. the tricyclist's sampled dynamics) says so."""
        from gmfloc.errors import GmflocError

        raise GmflocError(f"{type(self).__name__}: a fixed time step; predict(k, dt=...) "
                          "needs a model whose transition takes a time step (for_time_step)")

    # --- measurement -----------------------------------------------------------
    def channels(self, k: int, context: object = None) -> NDArray:
        """Indices of the channels measured at step ``k`` (default: all ``m``)."""
        return np.arange(self.m)

    def h(self, x: NDArray, k: int, context: object = None) -> NDArray:
        raise NotImplementedError

    def H(self, x: NDArray, k: int, context: object = None) -> NDArray:
        raise NotImplementedError

    def R(self, k: int, z: NDArray, context: object = None) -> NDArray:
        raise NotImplementedError

    def residual(self, z: NDArray, zhat: NDArray) -> NDArray:
        """``z − ẑ`` (override to wrap angular channels)."""
        return z - zhat

    def log_likelihood(
        self, z: NDArray, x: NDArray, k: int, context: object = None
    ) -> NDArray:
        """``log p(z | x)``; default Gaussian ``log N(residual(z, h(x)); 0, R)``."""
        nu = self.residual(z, self.h(x, k, context))
        return log_gaussian(nu, self.R(k, z, context))

    def branches(self, x: NDArray, k: int, context: object = None) -> list[Branch]:
        """The likelihood's Gaussian branches (default: one, ``(0, h(x), H(x))``)."""
        return [Branch(np.zeros(x.shape[0]), self.h(x, k, context), self.H(x, k, context))]


def check_model(
    model: Model,
    x: NDArray,
    k: int = 1,
    z: NDArray | None = None,
    context: object = None,
) -> None:
    """Call every protocol function once on the batch ``x`` and check its output.

    Raises :class:`~gmfloc.errors.ShapeError` naming the function, the shape it
    returned and the shape the protocol expects (or NaN/inf in its output).
    Use it when writing a model: a wrong shape otherwise surfaces as a NumPy
    broadcasting error deep inside a filter. ``z`` defaults to ``h`` of the
    first row (the measurement functions are checked only if channels are
    measured at ``k``).
    """
    x = np.asarray(x, dtype=float)
    n, q = model.n, model.q
    if x.ndim != 2 or x.shape[1] != n:
        raise ShapeError(f"x: expected shape (N, {n}), got {x.shape}")
    N = x.shape[0]

    def expect(name: str, value: object, shape: tuple[int, ...]) -> NDArray:
        return check_array(f"model.{name}", value, shape)

    expect("f(x, k, None)", model.f(x, k, None), (N, n))
    expect("f(x, k, w)", model.f(x, k, np.zeros((N, q))), (N, n))
    F, G = np.asarray(model.F(x, k)), np.asarray(model.Gamma(x, k))
    expect("F", F, (n, n) if F.ndim == 2 else (N, n, n))
    expect("Gamma", G, (n, q) if G.ndim == 2 else (N, n, q))
    expect("Q", model.Q(k), (q, q))
    ch = np.asarray(model.channels(k, context))
    if ch.ndim != 1:
        raise ShapeError(f"model.channels: returned shape {ch.shape}, expected (m_k,)")
    m_k = ch.shape[0]
    if m_k == 0:
        return
    zhat = expect("h", model.h(x, k, context), (N, m_k))
    expect("H", model.H(x, k, context), (N, m_k, n))
    z = zhat[0] if z is None else np.asarray(z, dtype=float)
    expect("R", model.R(k, z, context), (m_k, m_k))
    expect("residual", model.residual(z, zhat), (N, m_k))
    expect("log_likelihood", model.log_likelihood(z, x, k, context), (N,))


def block_augment(A: NDArray, N: int | None, corner: float) -> NDArray:
    """``[[A, 0], [0, corner]]`` for a shared (n, r) or per-row (N, n, r) matrix ``A``: a
    model's ``F``, ``Γ`` or ``Q`` with one random-walk state appended (the augmented
    models :class:`~gmfloc.models.offset.WithOffset` and
    :class:`~gmfloc.models.slope.WithSlope`)."""
    A = np.asarray(A, dtype=float)
    if A.ndim == 2:
        out = np.zeros((A.shape[0] + 1, A.shape[1] + 1))
        out[:-1, :-1] = A
        out[-1, -1] = corner
        return out
    out = np.zeros((A.shape[0], A.shape[1] + 1, A.shape[2] + 1))
    out[:, :-1, :-1] = A
    out[:, -1, -1] = corner
    return out


class AppendedWalk(Model):
    """A wrapper model that appends one random-walk state to its ``base`` model's:
    ``x' = (x, c)``, ``x_k = f(x_{k−1}, w_k)``, ``c_k = c_{k−1} + u_k``, ``u_k ~ N(0, q_c)``
    (:class:`~gmfloc.models.offset.WithOffset`'s offset, :class:`~gmfloc.models.slope.
    WithSlope`'s slope change, :class:`~gmfloc.models.walls.WithLossScale`'s loss error).
    A subclass sets ``base``, ``n``/``q`` (the base's plus one) and names the attribute
    holding ``q_c`` (per 1-s step) in :attr:`walk_q`; the dynamics are here."""

    #: the name of the attribute holding the appended state's random-walk variance
    walk_q: str = ""
    base: Model

    def f(self, x: NDArray, k: int, w: NDArray | None = None) -> NDArray:
        n0, q0 = self.base.n, self.base.q
        xb = self.base.f(x[:, :n0], k, None if w is None else w[:, :q0])
        c = x[:, n0:] if w is None else x[:, n0:] + w[:, q0:]
        return np.concatenate([xb, c], axis=1)

    def F(self, x: NDArray, k: int) -> NDArray:
        return block_augment(self.base.F(x[:, : self.base.n], k), x.shape[0], 1.0)

    def Gamma(self, x: NDArray, k: int) -> NDArray:
        return block_augment(self.base.Gamma(x[:, : self.base.n], k), x.shape[0], 1.0)

    def Q(self, k: int) -> NDArray:
        return block_augment(self.base.Q(k), None, getattr(self, self.walk_q))

    def for_time_step(self, dt: float) -> AppendedWalk:
        """The base over ``dt`` s and the appended walk's variance times ``dt`` (a random
        walk's variance grows linearly in time)."""
        out = copy.copy(self)
        out.base = self.base.for_time_step(dt)  # type: ignore[attr-defined]
        setattr(out, self.walk_q, getattr(self, self.walk_q) * float(dt))
        return out
