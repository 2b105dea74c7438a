"""Search policies: where each robot drives next, given the belief about its source.

A policy is built once per run, ``make_policy(name, grid, model, rng, **options)``, and
asked :meth:`Policy.decide` whenever a robot re-plans. It sees only what a field robot
has: the :class:`~gmfloc.filters.Mixture` belief of each source (keyed; robots whose
:class:`RobotState` carry the same ``belief`` key search the same source with one joint
belief), the robots' positions and the map (:class:`~gmfloc.radio.search.grid.PlanningGrid`).
It returns one :class:`Decision` per robot it moves: a waypoint (a free cell's centre) and
the A* polyline to it (:meth:`PlanningGrid.route`).

Policies (the registry :data:`POLICIES`, like the filters'):

``explore``
    The paper's belief-blind tour: waypoints drawn uniformly among the reachable free cells
    in batches of ``n_waypoints`` and visited in nearest-neighbour order, as the simulator's
    :func:`gmfloc.radio.sim.exploration_route`; the belief is never looked at.
``greedy``
    Drive to the belief's mean (snapped to the nearest reachable free cell).
``info``
    Drive to the candidate waypoint whose path maximises the expected information about the
    source per second of travel:

    .. math::  c^* = \\arg\\max_c \\; I(S; Z_c) \\, / \\, \\tau_c

    with ``S`` the source position, ``Z_c = (z_1 … z_L)`` the readings the robot would take
    along the shortest path to candidate ``c`` (one every ``v/f`` m, ``v`` the speed, ``f``
    the reading rate, at most ``horizon_m / (v/f)`` of them) and ``τ_c`` its travel time
    (geodesic length / ``v``, at least one reading interval). This is mutual-information
    control for radio-source localisation (Charrow, Kumar & Michael, "Approximate
    representations for multi-robot control policies that maximize mutual information",
    RSS 2013 / Autonomous Robots 2014) with the one-step-lookahead information-gain
    objective of POMDP search planners (e.g. the belief-space planners surveyed by
    Kochenderfer, *Decision Making Under Uncertainty*, 2015, ch. 6), per unit time.

**Approximation** of ``I(S; Z_c)`` (all vectorised over candidates × points):

1. the belief is subsampled to ``M = n_points`` equally weighted points ``s_j`` by
   systematic resampling of its weights (component means; the GMF's components are narrow);
2. each reading is the model's two-branch mixture moment-matched to one Gaussian: mean
   ``μ = π_LOS ẑ_LOS + π_NLOS ẑ_NLOS`` (paper eq. 17, :meth:`RadioSNR.branches`; for the
   map-aware model, :class:`~gmfloc.models.walls.WithWalls`, its mapped and unmapped
   lines, the walls between the cell and each point subtracted), clipped
   below at the noise floor (a point whose reading would be missing predicts the floor), and
   variance ``σ² = R(μ̄) + mean_j π_LOS π_NLOS (ẑ_LOS − ẑ_NLOS)²`` shared by the points
   (``R`` the model's adaptive noise at the points' mean prediction ``μ̄``);
3. ``Z | S = s_j ~ N(μ_j, diag σ²)``, so ``Z`` is an ``M``-component Gaussian mixture and
   ``I(S; Z) = H(Z) − H(Z | S)``; the pairwise-distance estimator of Kolchinsky & Tracey
   ("Estimating mixture entropy with pairwise distances", Entropy 2017) with the
   Bhattacharyya distance ``D_ij = ‖(μ_i − μ_j)/σ‖² / 8`` gives the lower bound
   ``Î = −(1/M) Σ_i log (1/M) Σ_j exp(−D_ij)`` (nats, ``0 ≤ Î ≤ log M``);
4. each reading counts as the robot's filter will weigh it: with the filter's tempering in
   the :class:`RobotState` its term in ``D_ij`` is multiplied by ``α_l`` (its noise by
   ``1/α_l``), the weight :meth:`gmfloc.radio.tempering.Tempering.worth` gives it after the
   cells' readings so far and the path's earlier ones (cells sized by the belief's RMS range
   ``√(‖p − μ‖² + tr P)``) — a place read often is worth little more.

**Several robots** (coordinated sequential greedy, as in Charrow et al.): robots decide in
order; a robot sharing a belief with robots that already chose counts their planned
readings, maximising the conditional gain ``I(S; Z_c | Z_planned) = I(S; Z_planned, Z_c) −
I(S; Z_planned)`` — in the estimator the pairwise distances of independent readings add.
Robots with different beliefs decide independently.

**Candidates**: the free cells on a lattice of ``lattice_m`` reachable within ``horizon_m``
of geodesic travel and at least ``min_travel_m`` away (at most ``n_candidates``, drawn from
the policy's generator when there are more); paths and travel distances from one Dijkstra
search per robot and decision (:meth:`PlanningGrid.distances`).

Every random draw comes from the ``rng`` the policy was built with; same seed, same
decisions.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from gmfloc.errors import GmflocError, OptionError
from gmfloc.filters import Mixture
from gmfloc.numerics.resampling import resample
from gmfloc.radio.search.grid import PlanningGrid

__all__ = [
    "POLICIES",
    "Decision",
    "Explore",
    "Greedy",
    "Info",
    "Policy",
    "RobotState",
    "available_policies",
    "check_policy_names",
    "make_policy",
    "reading_information",
    "register_policy",
]


@dataclass(frozen=True, eq=False)
class RobotState:
    """A robot as a policy sees it: ``id``, position ``xy`` (m) and the key of the
    belief it searches with (robots with the same key share one belief)."""

    id: str
    xy: Any
    belief: Hashable
    #: the robot's filter's reading weights (a :class:`~gmfloc.radio.tempering.Tempering`)
    #: or ``None``: ``info`` then counts a reading at a place read before as the filter will
    tempering: Any = None


@dataclass(frozen=True, eq=False)
class Decision:
    """Where a robot drives next: ``goal`` ``(2,)`` the waypoint (m), ``path`` ``(P, 2)`` the
    A* polyline from the robot to it (m), ``gain_nats`` the expected information of the
    readings on the way (``info``; NaN for the other policies) and ``score`` its gain per
    second of travel (nats/s; NaN likewise)."""

    goal: NDArray
    path: NDArray
    gain_nats: float = math.nan
    score: float = math.nan


class Policy:
    """Base class: ``grid`` the map, ``model`` the filters' measurement model (a
    :class:`~gmfloc.models.RadioSNR`), ``rng`` the policy's generator, ``speed_mps`` and
    ``rate_hz`` the robots' speed and reading rate. Subclasses implement
    :meth:`decide` and declare their keyword options in ``defaults``."""

    name: ClassVar[str] = ""
    defaults: ClassVar[dict[str, float]] = {}

    def __init__(self, grid: PlanningGrid, model: Any, rng: np.random.Generator,
                 speed_mps: float = 1.0, rate_hz: float = 1.0, **options: float) -> None:
        if not isinstance(rng, np.random.Generator):
            raise GmflocError(f"rng: expected a numpy.random.Generator, got {rng!r}")
        for key in options:
            if key not in self.defaults:
                raise OptionError(f"policy {self.name}: unknown option {key!r} (known: "
                                  f"{', '.join(sorted(self.defaults)) or 'none'})")
        opts = {**self.defaults, **options}
        for key, v in opts.items():
            if isinstance(v, bool) or not isinstance(v, int | float) or not (
                    math.isfinite(v) and v > 0):
                raise OptionError(f"policy {self.name}: option {key}: expected a positive "
                                  f"number, got {v!r}")
        for key, v in (("speed_mps", speed_mps), ("rate_hz", rate_hz)):
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise GmflocError(f"{key}: expected a positive number, got {v!r}")
        self.grid, self.model, self.rng = grid, model, rng
        self.speed_mps, self.rate_hz = float(speed_mps), float(rate_hz)
        self.options = opts

    def decide(self, beliefs: Mapping[Hashable, Mixture], robots: Sequence[RobotState]
               ) -> dict[str, Decision]:
        """One :class:`Decision` per robot in ``robots`` (by id)."""
        raise NotImplementedError

    def _to(self, robot: RobotState, goal: tuple[int, int], **extra: float) -> Decision:
        path = self.grid.route(robot.xy, goal)
        return Decision(path[-1].copy(), path, **extra)


#: name → policy class
POLICIES: dict[str, type[Policy]] = {}


def register_policy(cls: type[Policy]) -> type[Policy]:
    """Class decorator: register ``cls`` under ``cls.name``."""
    if not cls.name or cls.name in POLICIES:
        raise GmflocError(f"policy name {cls.name!r}: empty or taken")
    POLICIES[cls.name] = cls
    return cls


def available_policies() -> list[str]:
    """The registered policy names."""
    return list(POLICIES)


def make_policy(name: str, grid: PlanningGrid, model: Any, rng: np.random.Generator,
                speed_mps: float = 1.0, rate_hz: float = 1.0, **options: float) -> Policy:
    """The policy ``name`` (:data:`POLICIES`) on ``grid`` (see :class:`Policy`); an unknown
    name or option is an :class:`~gmfloc.errors.OptionError`."""
    if name not in POLICIES:
        raise OptionError(f"policy: unknown policy {name!r} (known: "
                          f"{', '.join(available_policies())})")
    return POLICIES[name](grid, model, rng, speed_mps, rate_hz, **options)


# ---------------------------------------------------------------------- explore
@register_policy
class Explore(Policy):
    """The belief-blind tour (module docstring); ``n_waypoints`` per batch."""

    name = "explore"
    defaults: ClassVar[dict[str, float]] = {"n_waypoints": 12}

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._todo: dict[str, list[int]] = {}
        self._goal: dict[str, int] = {}

    def decide(self, beliefs: Mapping[Hashable, Mixture], robots: Sequence[RobotState]
               ) -> dict[str, Decision]:
        g = self.grid
        out = {}
        for r in robots:
            here = g.cell_of(r.xy)
            goal = self._goal.get(r.id)
            if goal is None or g.flat(here) == goal:
                goal = self._next(r.id, here)
            out[r.id] = self._to(r, g.unflat(goal))
        return out

    def _next(self, rid: str, here: tuple[int, int]) -> int:
        g = self.grid
        todo = self._todo.get(rid)
        if not todo:
            reach = g.reachable(here)
            n = min(int(self.options["n_waypoints"]), reach.size)
            todo = self._todo[rid] = [int(k) for k in self.rng.choice(reach, n, replace=False)]
        d = np.sum((g.cell_xy[todo] - g.cell_xy[g.flat(here)]) ** 2, axis=1)
        goal = todo.pop(int(np.argmin(d)))
        self._goal[rid] = goal
        return goal


# ---------------------------------------------------------------------- greedy
@register_policy
class Greedy(Policy):
    """Drive to the belief's mean (module docstring)."""

    name = "greedy"

    def decide(self, beliefs: Mapping[Hashable, Mixture], robots: Sequence[RobotState]
               ) -> dict[str, Decision]:
        out = {}
        for r in robots:
            mean, _ = beliefs[r.belief].moments()
            here = self.grid.cell_of(r.xy)
            out[r.id] = self._to(r, self.grid.cell_of(mean[:2], reachable_from=here))
        return out


# ---------------------------------------------------------------------- info
def _moment_matched(model: Any, points: NDArray, where: NDArray, floor_db: float
                    ) -> tuple[NDArray, NDArray]:
    """Predicted readings ``(Q, M)`` at ``where`` ``(Q, 2)`` of sources at ``points``
    ``(M, 2)`` (the branch mixture moment-matched, clipped below at ``floor_db``) and their
    shared standard deviation ``(Q,)`` (module docstring, step 2)."""
    Q, M = where.shape[0], points.shape[0]
    diff = (points[None, :, :2] - where[:, None, :]).reshape(Q * M, 2)
    walls = getattr(model, "walls", None)  # a map-aware model: its lines, then the walls
    los, nlos = (model.paper if walls is not None else model).branches(diff, 0, np.zeros(2))
    pi = np.exp(los.log_prior).reshape(Q, M)
    zl, zn = los.zhat[:, 0].reshape(Q, M), nlos.zhat[:, 0].reshape(Q, M)
    if walls is not None:
        zl = zl - walls.wall_losses(np.repeat(where, M, axis=0),
                                    np.tile(points[:, :2], (Q, 1))).reshape(Q, M)
        pi = np.full((Q, M), 1.0 - model.unmapped_prob)
    mu = np.maximum(pi * zl + (1.0 - pi) * zn, floor_db)
    spread = np.mean(pi * (1.0 - pi) * (zl - zn) ** 2, axis=1)
    zbar = mu.mean(axis=1)
    lo, hi = float(model.z_lo), float(model.z_hi)
    R = np.interp(zbar, [lo, hi], [model.noise_var(np.array([lo])),
                                   model.noise_var(np.array([hi]))])
    return mu, np.sqrt(R + spread)


def _worth(tempering: Any, xy: NDArray, valid: NDArray, mean: NDArray, tr_P: float
           ) -> NDArray:
    """``α`` ``(C, L)`` of the readings along each path (positions ``xy`` ``(C, L, 2)``,
    ``valid`` ``(C, L)``; 0 where not valid) under the filter's tempering, at the belief's
    RMS range ``√(‖p − μ‖² + tr P)`` (:meth:`gmfloc.radio.tempering.Tempering.worth`)."""
    rng = np.sqrt(np.sum((xy - mean) ** 2, axis=-1) + tr_P)
    out = np.zeros(valid.shape)
    for c in range(valid.shape[0]):
        v = valid[c]
        out[c, v] = tempering.worth(xy[c, v], rng[c, v])
    return out


def reading_information(sq: NDArray, overwrite: bool = False) -> NDArray:
    """The pairwise-distance estimate ``Î = −(1/M) Σ_i log (1/M) Σ_j exp(−sq_ij / 8)``
    (nats, ``(...,)``) from standardised squared distances ``sq`` ``(..., M, M)`` between
    the points' predicted readings (module docstring, step 3). ``sq_ii = 0``, so every inner
    sum is at least 1: no log-sum-exp shift is needed. ``overwrite``: use ``sq`` as the
    work array (it is destroyed)."""
    M = sq.shape[-1]
    a = sq if overwrite else sq.copy()
    np.multiply(a, -0.125, out=a)
    np.exp(a, out=a)
    inner = a.sum(axis=-1, dtype=np.float64)
    return -(np.log(inner).mean(axis=-1) - math.log(M))


_BLAS: list[Any] = []  # the threadpoolctl controller, made on first use


def _one_blas_thread() -> Any:
    """A context with BLAS limited to one thread (the small batched products of
    :func:`_pairwise` only lose by threading, badly on a loaded machine)."""
    if not _BLAS:
        try:
            from threadpoolctl import ThreadpoolController
        except ImportError:  # pragma: no cover - threadpoolctl comes with scikit-learn
            _BLAS.append(None)
        else:
            _BLAS.append(ThreadpoolController())
    if _BLAS[0] is None:  # pragma: no cover
        return contextlib.nullcontext()
    return _BLAS[0].limit(limits=1, user_api="blas")


def _pairwise(u: NDArray) -> NDArray:
    """``‖u_i − u_j‖²`` ``(C, M, M)`` float32 of ``u`` ``(C, L, M)`` (readings × points)."""
    u = u.astype(np.float32)
    nrm = np.einsum("clm,clm->cm", u, u)
    with _one_blas_thread():
        sq = np.matmul(np.ascontiguousarray(u.transpose(0, 2, 1)), u)
    sq *= -2.0
    sq += nrm[:, :, None]
    sq += nrm[:, None, :]
    np.maximum(sq, 0.0, out=sq)
    return sq


@register_policy
class Info(Policy):
    """Expected information gain per second of travel (module docstring)."""

    name = "info"
    defaults: ClassVar[dict[str, float]] = {
        "n_points": 128, "n_candidates": 32, "horizon_m": 30.0, "lattice_m": 2.0,
        "min_travel_m": 2.0, "noise_floor_db": 3.0,
    }

    def decide(self, beliefs: Mapping[Hashable, Mixture], robots: Sequence[RobotState]
               ) -> dict[str, Decision]:
        points: dict[Hashable, NDArray] = {}
        spread: dict[Hashable, tuple[NDArray, float]] = {}
        planned: dict[Hashable, NDArray] = {}
        out = {}
        for r in robots:
            if r.belief not in points:
                points[r.belief] = self._points(beliefs[r.belief])
                mean, cov = beliefs[r.belief].moments()
                spread[r.belief] = (np.asarray(mean, float)[:2],
                                    float(np.trace(np.asarray(cov, float)[:2, :2])))
            pts = points[r.belief]
            dec, sq = self._best(r, pts, planned.get(r.belief), spread[r.belief])
            planned[r.belief] = sq if r.belief not in planned else planned[r.belief] + sq
            out[r.id] = dec
        return out

    def _points(self, belief: Mixture) -> NDArray:
        M = int(self.options["n_points"])
        idx = resample("systematic", belief.log_w, self.rng, M)
        return np.asarray(belief.means[idx, :2], dtype=float)

    def candidates(self, here: tuple[int, int]) -> tuple[NDArray, NDArray, NDArray]:
        """``(cells, dist, pred)``: candidate flat cells, the geodesic distance (m) of every
        cell from ``here`` within the horizon and the shortest-path tree."""
        g, o = self.grid, self.options
        dist, pred = g.distances(here, o["horizon_m"])
        ny, nx = g.shape
        s = max(1, round(o["lattice_m"] / g.h))
        ii, jj = np.divmod(np.arange(ny * nx), nx)
        ok = np.isfinite(dist) & (dist >= o["min_travel_m"]) & (ii % s == 0) & (jj % s == 0)
        cells = np.flatnonzero(ok)
        if cells.size == 0:  # cornered: any reachable cell but this one
            cells = np.flatnonzero(np.isfinite(dist) & (dist > 0))
        n = int(o["n_candidates"])
        if cells.size > n:
            cells = np.sort(self.rng.choice(cells, n, replace=False))
        return cells, dist, pred

    def _best(self, r: RobotState, pts: NDArray, prior_sq: NDArray | None,
              spread: tuple[NDArray, float]) -> tuple[Decision, NDArray]:
        g, o = self.grid, self.options
        here = g.cell_of(r.xy)
        cells, dist, pred = self.candidates(here)
        M = pts.shape[0]
        if cells.size == 0:  # nowhere to go: stay
            return Decision(np.asarray(r.xy, float)[:2].copy(),
                            np.asarray(r.xy, float)[None, :2].copy(), 0.0, 0.0), np.zeros((M, M))
        step = self.speed_mps / self.rate_hz
        paths = g.tree_paths(pred, g.flat(here), cells)               # (C, Lp)
        D = np.where(paths >= 0, dist[np.maximum(paths, 0)], -np.inf)
        L = max(1, int(o["horizon_m"] // step))
        s = step * np.arange(1, L + 1)                                 # arc of each reading
        goal_d = dist[cells]
        k = np.argmax(D[:, None, :] >= s[None, :, None] - 1e-9, axis=2)  # (C, L)
        valid = s[None, :] <= goal_d[:, None] + 1e-9
        k = np.where(valid, k, paths.shape[1] - 1)
        flat_cells = paths[np.arange(cells.size)[:, None], k]           # (C, L)
        uniq, inv = np.unique(flat_cells, return_inverse=True)  # paths share their first cells
        mu, sd = _moment_matched(self.model, pts, g.cell_xy[uniq], o["noise_floor_db"])
        u = (mu / sd[:, None])[inv.reshape(-1)].reshape(cells.size, L, M)
        u *= valid[:, :, None]
        if r.tempering is not None:  # each reading as the filter will weigh it
            u *= np.sqrt(_worth(r.tempering, g.cell_xy[flat_cells], valid, *spread))[:, :, None]
        sq = _pairwise(u)
        base = 0.0
        if prior_sq is not None:
            sq += prior_sq
            base = float(reading_information(prior_sq))
        gain = reading_information(sq, overwrite=True) - base
        tau = np.maximum(goal_d / self.speed_mps, 1.0 / self.rate_hz)
        score = gain / tau
        b = int(np.argmax(score))
        dec = self._to(r, g.unflat(int(cells[b])), gain_nats=float(gain[b]),
                       score=float(score[b]))
        own = _pairwise(u[b:b + 1])[0]
        return dec, own


def check_policy_names(names: Sequence[str]) -> list[str]:
    """``names``, each a registered policy (an :class:`OptionError` otherwise, or when
    empty)."""
    out = []
    for n in names:
        if n not in POLICIES:
            raise OptionError(f"policy: unknown policy {n!r} (known: "
                              f"{', '.join(available_policies())})")
        out.append(n)
    if not out:
        raise OptionError("policy: expected at least one policy name")
    return out
