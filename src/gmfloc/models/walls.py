"""A radio model that knows the building: the map's walls in the likelihood.

The paper's model (:class:`~gmfloc.models.radio.RadioSNR`, eq. 17) cannot tell a reading
that went through walls from one that came from far away: its NLOS branch reads the walls'
loss as distance, so a radio hidden in a room is placed metres off, and the belief stays a
broad ring. A robot that plans on a floor plan knows where the walls are; this model puts
them in the likelihood (the multi-wall, Motley–Keenan, term of indoor propagation). For a
source at ``s`` and a receiver at ``p``, with ``d`` and ``H`` as in the paper's model:

    ẑ_map   = p1_los · log10 d + p2_los − L(p, s)        π = 1 − unmapped_prob
    ẑ_unmap = p1_nlos · log10 d + p2_nlos                π = unmapped_prob

``L(p, s)`` (dB) is the total loss of the walls the straight path ``p → s`` crosses (the
map's ``wall_losses``). The first branch is the LOS line with the mapped walls subtracted;
the second is the paper's NLOS line, kept with a small prior for what the map does not
show (furniture, people, a wall missing from the plan). ``L`` is piecewise constant in
``s``, so ``H`` is the LOS line's ``p1_los / (ln 10 · d) · (s − p)ᵀ / d`` (the linearised
filters see the walls through ``ẑ``; the GMF's weights and the particle filter through
the full likelihood). The dominant branch is the mapped one. Everything else — noise
``R_k``, outlier component, tempering context, receiver height — is the paper's model's.

The map is any object with ``wall_losses(p, q)`` — ``(K,)`` dB of the paths ``p → q``
(``p`` one point, ``q`` ``(K, 2)``) — and ``wall_loss_db`` (the walls' losses, dB); a
simulator floor plan (:class:`gmfloc.radio.sim.FloorPlan`) is one. The walls are 2-D: a
3-D state's height does not enter ``L``.

The outlier bound of ``R`` (:meth:`RadioSNR.outlier_responsibility`) takes every line's
range down to −∞ (:attr:`below_db`): a wall can lower the LOS line at any distance, so a
weak reading is never taken for junk; a reading too strong for any line still is.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import GmflocError
from gmfloc.models.protocol import AppendedWalk, Branch, MeasurementTerms, block_augment
from gmfloc.models.radio import RadioSNR, branch_log_densities

__all__ = ["LOSS_SCALE_Q", "LOSS_SCALE_STD", "UNMAPPED_PROB", "WithLossScale", "WithWalls"]

#: default prior of the unmapped (paper's NLOS) branch
UNMAPPED_PROB = 0.05
#: default prior deviation of the relative loss error ``c`` of :class:`WithLossScale` (a map
#: whose losses are half or one and a half times the truth lies within about 2σ)
LOSS_SCALE_STD = 0.5
#: default random-walk variance of ``c`` per step: a constant, with a little diversity
LOSS_SCALE_Q = 1e-5


class WithWalls(RadioSNR):
    """The paper's radio model with a map's walls in the LOS line (module docstring).

    ``walls``: the map (``wall_losses(p, q)``, ``wall_loss_db``); ``unmapped_prob`` in
    ``(0, 0.5]``; the other keyword arguments are :class:`RadioSNR`'s."""

    below_db = math.inf

    def __init__(self, walls: Any, *, unmapped_prob: float = UNMAPPED_PROB, dim: int = 2,
                 **params: float) -> None:
        super().__init__(dim=dim, **params)
        if not (callable(getattr(walls, "wall_losses", None))
                and hasattr(walls, "wall_loss_db")):
            raise GmflocError("walls: expected a map with wall_losses(p, q) and wall_loss_db "
                              f"(e.g. a FloorPlan), got {walls!r}")
        if isinstance(unmapped_prob, bool) or not (
                isinstance(unmapped_prob, int | float) and 0.0 < unmapped_prob <= 0.5):
            raise GmflocError(f"unmapped_prob: expected a probability in (0, 0.5], got "
                              f"{unmapped_prob!r}")
        self.walls = walls
        #: the paper's model with the same parameters (the lines without the walls)
        self.paper = RadioSNR(dim=dim, **params)
        self.unmapped_prob = float(unmapped_prob)
        self._log_map = math.log1p(-self.unmapped_prob)
        self._log_unmap = math.log(self.unmapped_prob)

    def __repr__(self) -> str:
        return (f"WithWalls({len(np.asarray(self.walls.wall_loss_db))} walls, "
                f"unmapped_prob={self.unmapped_prob!r}, {super().__repr__()})")

    def to_dict(self) -> dict[str, Any]:
        """The line parameters, ``unmapped_prob`` and a summary of the map (its wall count
        and total loss: the map itself is the caller's)."""
        return {**super().to_dict(), "unmapped_prob": self.unmapped_prob,
                "walls": {"n_walls": len(np.asarray(self.walls.wall_loss_db)),
                          "total_loss_db": float(np.sum(self.walls.wall_loss_db))}}

    def for_time_step(self, dt: float) -> WithWalls:
        """The random walk over ``dt`` s (as :meth:`RadioSNR.for_time_step`), same map."""
        return WithWalls(self.walls, unmapped_prob=self.unmapped_prob, dim=self.n,
                         **{**self.params, "q_var": self.q_var * float(dt)})

    def wall_loss(self, x: NDArray, context: object) -> NDArray:
        """``L(p, s_i)`` (N,) dB: the mapped walls between the receiver and each row of
        ``x`` (its first two entries)."""
        p, _ = self._robot(context)
        return np.asarray(self.walls.wall_losses(p[:2], x[:, :2]), dtype=float)

    def _terms(
        self, x: NDArray, context: object, z0: float | None = None, R: float | None = None,
        jacobians: bool = True,
    ) -> tuple[NDArray, NDArray | None, list[Branch], NDArray | None]:
        """The paper's model's two lines, the LOS one lowered by the walls (module
        docstring); the dominant branch is the mapped one."""
        br = self.lowered(x, context, None, jacobians)
        mapped = br[0]
        ll = None
        if z0 is not None:
            ll = np.logaddexp(*branch_log_densities(br, z0, R, math.log(R)))
        return mapped.zhat, mapped.H if jacobians else None, br, ll

    def lowered(self, x: NDArray, context: object, c: NDArray | None = None,
                jacobians: bool = True) -> list[Branch]:
        """The mapped and unmapped branches of the rows of ``x`` (N, n): the LOS line
        lowered by ``(1 + c) L`` — ``c`` ``(N, 1)`` a relative error of the map's losses
        (:class:`WithLossScale`; ``None``: 0) — with ``∂ẑ/∂c = −L`` (0 for the unmapped
        line) appended to ``H`` when ``c`` is given."""
        _, _, (los, nlos), _ = RadioSNR._terms(self, x, context, jacobians=jacobians)
        N = x.shape[0]
        L = self.wall_loss(x, context)[:, None]
        Hl, Hn = los.H, nlos.H
        if c is not None and jacobians:
            Hl = np.concatenate([Hl, -L[:, :, None]], axis=2)
            Hn = np.concatenate([Hn, np.zeros((N, 1, 1))], axis=2)
        if c is not None:
            L = L * (1.0 + c)
        return [Branch(np.full(N, self._log_map), los.zhat - L, Hl),
                Branch(np.full(N, self._log_unmap), nlos.zhat, Hn)]

    def h(self, x: NDArray, k: int, context: object = None) -> NDArray:
        return self._terms(x, context, jacobians=False)[0]

    def H(self, x: NDArray, k: int, context: object = None) -> NDArray:
        H = self._terms(x, context)[1]
        assert H is not None
        return H

    def measurement_terms(
        self, x: NDArray, k: int, context: object = None, z: NDArray | None = None,
        branches: bool = True,
    ) -> MeasurementTerms:
        """``h``, ``H``, ``branches`` and ``log_likelihood`` from one geometry and one wall
        count (as :meth:`RadioSNR.measurement_terms`)."""
        return self.fused_terms(WithWalls, x, k, context, z, branches)


class WithLossScale(AppendedWalk):
    """A map-aware model (:class:`WithWalls`) whose losses are known only up to a common
    factor: the relative error ``c`` (dimensionless) appended to the state, ``x' = (x, c)``,
    a slow random walk (``q_scale`` per step):

        ẑ_map = p1_los log10 d + p2_los − (1 + c) L(p, s),   ∂ẑ_map/∂c = −L,

    the unmapped line unchanged (``∂/∂c = 0``). ``c = 0.5``: every wall loses 1.5 × the
    map's figure. :meth:`prior` extends a position prior with ``c ~ N(c0, scale_std²)``.
    ``R``, the outlier component and the tempering context are the base model's."""

    walk_q = "q_scale"

    def __init__(self, base: WithWalls, q_scale: float = LOSS_SCALE_Q,
                 scale_std: float = LOSS_SCALE_STD) -> None:
        if not isinstance(base, WithWalls):
            raise GmflocError(f"base: expected a map-aware model (WithWalls), got {base!r}")
        for name, v, hi in (("q_scale", q_scale, 1.0), ("scale_std", scale_std, 10.0)):
            if isinstance(v, bool) or not isinstance(v, int | float) or not 0 < v <= hi:
                raise GmflocError(f"{name}: expected a number in (0, {hi:g}], got {v!r}")
        self.base, self.q_scale, self.scale_std = base, float(q_scale), float(scale_std)
        self.n, self.q, self.m = base.n + 1, base.q + 1, 1

    def __repr__(self) -> str:
        return f"WithLossScale({self.base!r}, q_scale={self.q_scale!r})"

    @property
    def scale_index(self) -> int:
        """The index of ``c`` in the state (the last entry)."""
        return self.base.n

    def prior(self, mean: ArrayLike, cov: ArrayLike, scale: float = 0.0,
              scale_std: float | None = None) -> tuple[NDArray, NDArray]:
        """``(mean (n + 1,), cov (n + 1, n + 1))``: the base prior and ``c ~ N(scale,
        scale_std²)`` (default :attr:`scale_std`), independent."""
        std = self.scale_std if scale_std is None else scale_std
        mean = np.asarray(mean, dtype=float).reshape(-1)
        cov = np.asarray(cov, dtype=float)
        n0 = self.base.n
        if mean.shape != (n0,) or cov.shape != (n0, n0) or not (
                math.isfinite(scale) and math.isfinite(std) and std > 0):
            raise GmflocError(f"prior: expected mean ({n0},), cov ({n0}, {n0}) and a finite "
                              f"scale with a positive std, got {mean.shape}, {cov.shape}, "
                              f"{scale!r}, {std!r}")
        return np.append(mean, float(scale)), block_augment(cov, None, float(std) ** 2)

    # --- measurement ---------------------------------------------------------------
    def branches(self, x: NDArray, k: int, context: object = None) -> list[Branch]:
        n0 = self.base.n
        return self.base.lowered(x[:, :n0], context, x[:, n0:])

    def h(self, x: NDArray, k: int, context: object = None) -> NDArray:
        n0 = self.base.n
        return self.base.lowered(x[:, :n0], context, x[:, n0:], jacobians=False)[0].zhat

    def H(self, x: NDArray, k: int, context: object = None) -> NDArray:
        return self.branches(x, k, context)[0].H

    def R(self, k: int, z: NDArray, context: object = None) -> NDArray:
        return self.base.R(k, z, context)

    def residual(self, z: NDArray, zhat: NDArray) -> NDArray:
        return self.base.residual(z, zhat)

    def outlier_terms(self, z: NDArray, k: int, context: object = None
                      ) -> tuple[float, float] | None:
        return self.base.outlier_terms(z, k, context)

    def log_likelihood(self, z: NDArray, x: NDArray, k: int, context: object = None
                       ) -> NDArray:
        """``log((1 − ε) Σ_β π_β N(z; ẑ_β, R) + ε U)`` of the lowered branches."""
        n0 = self.base.n
        return self._log_lik(self.base.lowered(x[:, :n0], context, x[:, n0:], jacobians=False),
                             z, context)

    def measurement_terms(self, x: NDArray, k: int, context: object = None,
                          z: NDArray | None = None, branches: bool = True) -> MeasurementTerms:
        """``h``, ``H``, ``branches`` and (given ``z``) ``log_likelihood`` from one geometry
        and one wall count."""
        br = self.branches(x, k, context)
        return MeasurementTerms(br[0].zhat, br[0].H, br,
                                None if z is None else self._log_lik(br, z, context))

    def _log_lik(self, br: list[Branch], z: NDArray, context: object) -> NDArray:
        """The base's mixture likelihood (its ``R``, its outlier component) of ``br``."""
        b = self.base
        R = b.noise_var(z, context)
        z0 = float(np.asarray(z, dtype=float).reshape(-1)[0])
        return b.mix_outlier(np.logaddexp(*branch_log_densities(br, z0, R, math.log(R))), z)

    def sample_readings(self, x: NDArray, k: int, context: object,
                        rng: np.random.Generator) -> NDArray:
        return self.base.readings_of_branches(self.branches(x, k, context), context, rng)

    def score(self, z: NDArray, x: NDArray, k: int, context: object = None) -> NDArray:
        return self.base.score_of_branches(self.branches(x, k, context), z, context)
