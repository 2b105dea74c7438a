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
from numpy.typing import NDArray

from gmfloc.errors import GmflocError
from gmfloc.models.protocol import Branch, MeasurementTerms
from gmfloc.models.radio import RadioSNR, branch_log_densities

__all__ = ["UNMAPPED_PROB", "WithWalls"]

#: default prior of the unmapped (paper's NLOS) branch
UNMAPPED_PROB = 0.05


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
        _, _, (los, nlos), _ = super()._terms(x, context, jacobians=jacobians)
        N = x.shape[0]
        mapped = Branch(np.full(N, self._log_map), los.zhat - self.wall_loss(x, context)[:, None],
                        los.H)
        br = [mapped, Branch(np.full(N, self._log_unmap), nlos.zhat, nlos.H)]
        ll = None
        if z0 is not None:
            ll = np.logaddexp(*branch_log_densities(br, z0, R, math.log(R)))
        return mapped.zhat, mapped.H if jacobians else None, br, ll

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
