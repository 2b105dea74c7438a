"""The posterior Cramér–Rao bound (PCRB) of any model of the protocol.

For ``x_k = f(x_{k−1}, w_k)``, ``w_k ~ N(0, Q_k)``, a prior ``x_0 ~ N(m_0, P_0)`` and readings
``z_k ~ p(z | x_k)``, every estimator ``x̂_k(z_{1:k})`` has a mean-square-error matrix
``E[(x̂_k − x_k)(x̂_k − x_k)ᵀ] ⪰ J_k⁻¹`` (Van Trees' Bayesian bound), with the filtering
information ``J_k`` of Tichavský, Muravchik and Nehorai's recursion (IEEE Trans. Signal
Processing 46(5), 1998)::

    J_0 = P_0⁻¹
    J_k = D22 − D21 (J_{k−1} + D11)⁻¹ D12 + J_z,k
    D11 = E[Fᵀ Q̃⁻¹ F],  D12 = D21ᵀ = −E[F]ᵀ Q̃⁻¹,  D22 = Q̃⁻¹,  Q̃ = E[Γ Q Γᵀ]

with ``F = ∂f/∂x``, ``Γ = ∂f/∂w`` at the true ``x_{k−1}`` and ``J_z,k = E[∇ log p(z_k | x_k)
∇ log p(z_k | x_k)ᵀ]`` the Fisher information of the step's reading (zero at a step without
one). The expectations are Monte Carlo means over true trajectories drawn from the prior and
the process noise, vectorised over trajectories. Writing ``F = F̄ + ΔF`` (``F̄ = E[F]``),
Woodbury's identity turns the recursion into the covariance form used here::

    P⁻_k = Q̃ + F̄ (J_{k−1} + C)⁻¹ F̄ᵀ,   C = E[ΔFᵀ Q̃⁺ ΔF],   J_k = (P⁻_k)⁻¹ + J_z,k

which needs no inverse of ``Q̃`` beyond ``C``: a singular ``Q̃`` (the tricyclist's
noise-free merry-go-round angles) is exact as long as ``F`` varies only in the directions
the noise reaches (``ΔF`` in the range of ``Q̃``, checked). On a linear-Gaussian model
``ΔF = 0`` and ``J_k⁻¹`` is the Kalman filter covariance.

The reading's information ``J_z``:

- a model with a Gaussian likelihood (one branch, no outlier component): ``E[Hᵀ R⁻¹ H]``,
  ``R`` from ``model.R`` at the trajectories' mean predicted reading;
- a model with a mixture likelihood (several branches, an outlier component) provides
  ``sample_readings(x, k, context, rng)`` (N, m_k) and ``score(z, x, k, context)`` (N, n),
  the gradient of ``log p(z_i | x_i)`` per row; ``J_z`` is then the Monte Carlo mean of
  ``score scoreᵀ`` over readings drawn at each trajectory (``n_readings`` per trajectory),
  the radio model's LOS/NLOS mixture for one, and its wrappers ``WithOffset`` /
  ``WithSlope`` (a radio of unknown power or path-loss slope: the same mixture score of
  their shifted or turned branches, with the offset's or slope's own entry).

Approximations, stated: a state-dependent ``Γ`` enters through ``Q̃ = E[Γ Q Γᵀ]`` (the
transition density's dependence of its covariance on ``x`` is left out); exact when ``Γ`` is
constant (linear models, the radio random walk).

Example::

    import numpy as np
    from gmfloc.metrics import pcrb
    from gmfloc.models.tricyclist import Tricyclist, X0, P0, N_STEPS

    bound = pcrb(Tricyclist(), X0, P0, N_STEPS, np.random.default_rng(0))
    print(bound.rmse([0, 1])[-1])     # the terminal position bound (m)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import GmflocError, NotPositiveDefiniteError, ShapeError, check_array
from gmfloc.models.protocol import Model
from gmfloc.numerics.gaussian import sqrt_psd, symmetrize

__all__ = ["DEFAULT_TRAJECTORIES", "PCRB", "measurement_information", "pcrb",
           "prediction_information"]

#: the default number of true trajectories the expectations are taken over
DEFAULT_TRAJECTORIES = 1000

#: the largest relative part of ``ΔF`` outside the range of ``Q̃`` accepted (module docstring)
_RANGE_TOL = 1e-8


class PCRB(NamedTuple):
    """The bound of one scenario: the information ``J_k`` and its inverse, the bound on the
    MSE matrix, for ``k = 0 … K`` (both (K + 1, n, n))."""

    info: NDArray
    cov: NDArray

    def rmse(self, states: Sequence[int] | slice = slice(None)) -> NDArray:
        """The bound on the RMSE of ``states`` (K + 1,): ``sqrt(tr J_k⁻¹[states, states])``
        (for a position ``[0, 1]``: the bound on ``sqrt(E‖(x̂, ŷ) − (x, y)‖²)``, m)."""
        idx = np.arange(self.cov.shape[-1])[states]
        return np.sqrt(np.einsum("kii->k", self.cov[:, idx][:, :, idx]))


def _spd_inverse(name: str, A: NDArray) -> NDArray:
    """``A⁻¹`` of a symmetric positive definite ``A``, or a clear error."""
    A = symmetrize(A)
    try:
        L = np.linalg.cholesky(A)
    except np.linalg.LinAlgError:
        lam = np.linalg.eigvalsh(A)[0] if np.all(np.isfinite(A)) else np.nan
        raise NotPositiveDefiniteError(
            f"pcrb: {name} is not positive definite (smallest eigenvalue {lam:.3g}); the "
            "bound is unbounded or infinite there") from None
    Li = np.linalg.inv(L)
    return Li.T @ Li


def _rows(M: NDArray, T: int, shape: tuple[int, int], what: str) -> NDArray:
    """A model's Jacobian as (T, a, b): a shared (a, b) is broadcast."""
    M = np.asarray(M, dtype=float)
    if M.shape == shape:
        return np.broadcast_to(M, (T, *shape))
    if M.shape != (T, *shape):
        raise ShapeError(f"pcrb: the model's {what} has shape {M.shape}; expected "
                         f"{shape} or {(T, *shape)}")
    return M


def prediction_information(model: Model, X: NDArray, k: int, J: NDArray) -> NDArray:
    """The information ``(P⁻_k)⁻¹`` (n, n) of ``x_k`` before step ``k``'s reading, from
    ``J = J_{k−1}`` and the true states ``X`` (T, n) at ``k − 1`` (module docstring)."""
    T, n = X.shape
    F = _rows(model.F(X, k), T, (n, n), "F")
    G = _rows(model.Gamma(X, k), T, (n, model.q), "Gamma")
    Q = np.asarray(model.Q(k), dtype=float)
    Qt = symmetrize(np.einsum("tiq,qr,tjr->ij", G, Q, G) / T)
    Fbar = F.mean(axis=0)
    dF = F - Fbar
    M = J
    if np.any(dF):
        Qp = np.linalg.pinv(Qt, hermitian=True)
        outside = dF - np.einsum("ij,jk,tkl->til", Qt, Qp, dF)
        scale = max(float(np.abs(dF).max()), 1e-300)
        if float(np.abs(outside).max()) > _RANGE_TOL * scale:
            raise GmflocError(
                f"pcrb: at step {k} the dynamics' Jacobian F varies in a direction the process "
                "noise does not reach (singular Γ Q Γᵀ): the bound is not finite there; give "
                "those states some process noise")
        M = J + symmetrize(np.einsum("tji,jk,tkl->il", dF, Qp, dF) / T)
    P_pred = Qt + Fbar @ _spd_inverse(f"J_{k - 1} + C", M) @ Fbar.T
    return _spd_inverse(f"the predicted bound P⁻_{k}", P_pred)


def measurement_information(
    model: Model, X: NDArray, k: int, context: object = None,
    rng: np.random.Generator | None = None, n_readings: int = 1,
) -> NDArray:
    """The Fisher information ``J_z,k`` (n, n) of step ``k``'s reading, averaged over the
    true states ``X`` (T, n) (module docstring): analytic for a Gaussian likelihood, the
    Monte Carlo mean of ``score scoreᵀ`` over ``n_readings`` readings per state for a model
    with ``sample_readings`` and ``score``. Zero when no channel is measured at ``k``."""
    T, n = X.shape
    if len(model.channels(k, context)) == 0:
        return np.zeros((n, n))
    score = getattr(model, "score", None)
    sample = getattr(model, "sample_readings", None)
    if score is not None and sample is not None:
        if not isinstance(rng, np.random.Generator):
            raise GmflocError(f"rng: expected a numpy.random.Generator, got {rng!r}")
        info = np.zeros((n, n))
        for _ in range(n_readings):  # a few draws per trajectory, each vectorised
            s = score(sample(X, k, context, rng), X, k, context)
            info += s.T @ s
        return symmetrize(info / (T * n_readings))
    if len(model.branches(X[:1], k, context)) > 1 or hasattr(model, "outlier_terms"):
        raise GmflocError(
            f"pcrb: {type(model).__name__} has a mixture likelihood; its Fisher information "
            "needs the model's sample_readings and score methods")
    H = np.asarray(model.H(X, k, context), dtype=float)
    m = H.shape[1]
    R = check_array("R", model.R(k, model.h(X, k, context).mean(axis=0), context), (m, m))
    Ri = _spd_inverse(f"R at step {k}", R)
    return symmetrize(np.einsum("tai,ab,tbj->ij", H, Ri, H) / T)


def pcrb(
    model: Model,
    mean0: ArrayLike,
    cov0: ArrayLike,
    n_steps: int,
    rng: np.random.Generator,
    *,
    n_trajectories: int = DEFAULT_TRAJECTORIES,
    contexts: Sequence[object] | Callable[[int], object] | None = None,
    measured: Sequence[bool] | None = None,
    n_readings: int = 1,
) -> PCRB:
    """The PCRB of ``model`` for ``k = 0 … n_steps`` (module docstring).

    ``mean0``, ``cov0``: the prior of ``x_0`` (n,), (n, n) SPD; ``rng``: the draws of the
    true trajectories (``n_trajectories`` of them, from the prior and the process noise)
    and of the readings; ``contexts``: each step's measurement context (a sequence indexed
    by ``k``, of length ``n_steps + 1``, or a function of ``k``; the radio model's robot
    position); ``measured``: which steps have a reading (default: every step ``k ≥ 1``
    whose ``model.channels(k)`` is not empty); ``n_readings``: readings drawn per
    trajectory and step for a mixture likelihood.
    """
    if not isinstance(rng, np.random.Generator):
        raise GmflocError(f"rng: expected a numpy.random.Generator, got {rng!r}")
    n = int(model.n)
    K = int(n_steps)
    if K < 0:
        raise GmflocError(f"n_steps: expected a non-negative integer, got {n_steps!r}")
    T = int(n_trajectories)
    if T < 2:
        raise GmflocError(f"n_trajectories: expected at least 2, got {n_trajectories!r}")
    if int(n_readings) < 1:
        raise GmflocError(f"n_readings: expected a positive integer, got {n_readings!r}")
    m0 = check_array("mean0", mean0, (n,))
    P0 = check_array("cov0", cov0, (n, n))
    if measured is not None and len(measured) != K + 1:
        raise ShapeError(f"measured: expected {K + 1} flags (k = 0 … {K}), got {len(measured)}")
    if contexts is not None and not callable(contexts) and len(contexts) != K + 1:
        raise ShapeError(f"contexts: expected {K + 1} entries (k = 0 … {K}), got {len(contexts)}")

    def context(k: int) -> object:
        if contexts is None:
            return None
        return contexts(k) if callable(contexts) else contexts[k]

    J = _spd_inverse("cov0", P0)
    X = m0 + rng.standard_normal((T, n)) @ sqrt_psd(symmetrize(P0)).T
    info = np.empty((K + 1, n, n))
    info[0] = J
    for k in range(1, K + 1):
        J_pred = prediction_information(model, X, k, J)
        L = sqrt_psd(np.asarray(model.Q(k), dtype=float))
        X = model.f(X, k, rng.standard_normal((T, L.shape[0])) @ L.T)
        J = J_pred
        if measured is None or measured[k]:
            J = J + measurement_information(model, X, k, context(k), rng, int(n_readings))
        info[k] = symmetrize(J)
    cov = np.stack([_spd_inverse(f"J_{k}", info[k]) for k in range(K + 1)])
    return PCRB(info, cov)
