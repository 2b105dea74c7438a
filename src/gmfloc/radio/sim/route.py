"""Robot routes for the simulator: grid A* and a waypoint exploration tour.

Planning grid
-------------
Routes are planned on :meth:`gmfloc.radio.sim.FloorPlan.occupancy` (True = blocked; cell
``(i, j)`` = row ``i`` (y), column ``j`` (x), centre ``origin + ((j + ½) h, (i + ½) h)``).
:func:`astar` searches it 8-connected with step costs 1 (orthogonal) and √2 (diagonal) in
cells, the admissible and consistent octile heuristic
``h(Δi, Δj) = max(|Δi|, |Δj|) + (√2 − 1) min(|Δi|, |Δj|)``, and no corner cutting (a
diagonal move needs both orthogonal neighbours free), so every point of the resulting
polyline lies in a free cell.

Exploration tour
----------------
:func:`exploration_route` mimics a robot exploring the allowed area:

1. the robot's start is snapped to the nearest free cell (if its own cell is blocked);
   only the free cells 4-connected to it are reachable (with no corner cutting,
   4-connectivity is exactly A*'s reachability);
2. ``n_waypoints`` waypoints are drawn uniformly (without replacement) among the
   reachable cells and visited in greedy nearest-neighbour order (Euclidean), with A*
   between consecutive ones;
3. when the tour is shorter than the run, a fresh batch of waypoints is drawn and toured
   from where the robot is;
4. the polyline (start, cell centres…) is resampled at constant speed: sample ``k`` is at
   arc length ``k · v / f`` (``v`` = speed_mps, ``f`` = rate_hz), for
   ``k = 0 … round(duration_s · f) − 1``.

Consecutive samples are therefore exactly ``v/f`` apart *along the path*; their straight
distance is shorter only where the path turns within a step. A robot whose reachable set
is a single cell stands still. All randomness comes from ``rng``.
"""

from __future__ import annotations

import heapq
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import GmflocError
from gmfloc.radio.sim.floorplan import FloorPlan

__all__ = ["astar", "exploration_route"]

Cell = tuple[int, int]
_SQRT2 = math.sqrt(2.0)
# (di, dj, cost) of the 8 moves.
_MOVES = (
    (-1, 0, 1.0), (1, 0, 1.0), (0, -1, 1.0), (0, 1, 1.0),
    (-1, -1, _SQRT2), (-1, 1, _SQRT2), (1, -1, _SQRT2), (1, 1, _SQRT2),
)
# Safety cap on waypoint batches when a tour cannot get longer.
_MAX_BATCHES = 1000


def _check_cell(grid: NDArray[np.bool_], cell: object, name: str) -> Cell:
    try:
        i, j = (int(v) for v in cell)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise GmflocError(f"{name}: expected a (row, col) cell, got {cell!r}") from None
    ny, nx = grid.shape
    if not (0 <= i < ny and 0 <= j < nx):
        raise GmflocError(f"{name}: cell {(i, j)} is outside the {ny}x{nx} grid")
    if grid[i, j]:
        raise GmflocError(f"{name}: cell {(i, j)} is blocked")
    return i, j


def astar(grid: ArrayLike, start_cell: Cell, goal_cell: Cell) -> list[Cell]:
    """Shortest 8-connected path (no corner cutting) from ``start_cell`` to ``goal_cell``
    on ``grid`` (True = blocked), as a list of ``(row, col)`` cells including both ends.

    Raises :class:`GmflocError` when an end is blocked / off the grid or the goal is
    unreachable."""
    g = np.asarray(grid, dtype=bool)
    if g.ndim != 2:
        raise GmflocError(f"grid: expected a 2-D bool array, got shape {g.shape}")
    start = _check_cell(g, start_cell, "start_cell")
    goal = _check_cell(g, goal_cell, "goal_cell")
    if start == goal:
        return [start]
    ny, nx = g.shape
    free = (~g).ravel().tolist()
    gi, gj = goal
    best = {start: 0.0}
    parent: dict[Cell, Cell] = {}
    closed: set[Cell] = set()
    counter = 0
    heap: list[tuple[float, int, float, Cell]] = [(0.0, counter, 0.0, start)]
    while heap:
        _, _, cost, cell = heapq.heappop(heap)
        if cell in closed:
            continue
        if cell == goal:
            path = [cell]
            while cell in parent:
                cell = parent[cell]
                path.append(cell)
            return path[::-1]
        closed.add(cell)
        i, j = cell
        for di, dj, step in _MOVES:
            ni, nj = i + di, j + dj
            if not (0 <= ni < ny and 0 <= nj < nx) or not free[ni * nx + nj]:
                continue
            if di and dj and not (free[i * nx + nj] and free[ni * nx + j]):
                continue  # no corner cutting
            nxt = (ni, nj)
            if nxt in closed:
                continue
            nc = cost + step
            if nc < best.get(nxt, math.inf):
                best[nxt] = nc
                parent[nxt] = cell
                ai, aj = abs(gi - ni), abs(gj - nj)
                heur = max(ai, aj) + (_SQRT2 - 1.0) * min(ai, aj)
                counter += 1
                heapq.heappush(heap, (nc + heur, counter, nc, nxt))
    raise GmflocError(f"astar: goal {goal} is unreachable from {start}")


def _resample(poly: NDArray[np.float64], step: float, K: int) -> NDArray[np.float64]:
    """``K`` points at arc lengths ``0, step, 2 step, …`` along ``poly`` (clamped at its
    end)."""
    seg = np.hypot(*np.diff(poly, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    keep = np.concatenate([[True], seg > 0])  # drop repeated vertices for np.interp
    arc, poly = arc[keep], poly[keep]
    s = np.minimum(np.arange(K) * step, arc[-1])
    return np.column_stack([np.interp(s, arc, poly[:, 0]), np.interp(s, arc, poly[:, 1])])


def exploration_route(
    floorplan: FloorPlan,
    start_xy: ArrayLike,
    rng: np.random.Generator,
    n_waypoints: int = 12,
    speed_mps: float = 1.0,
    rate_hz: float = 1.0,
    duration_s: float = 300.0,
    *,
    resolution: float = 0.5,
    clearance: float = 0.3,
) -> NDArray[np.float64]:
    """True positions ``(K, 2)`` (metres) of a robot touring the allowed area, sampled
    every ``1/rate_hz`` s at ``speed_mps``, ``K = round(duration_s · rate_hz)``
    (module docstring). ``resolution`` / ``clearance`` (m) set the planning grid."""
    if not isinstance(rng, np.random.Generator):
        raise GmflocError(f"rng: expected a numpy.random.Generator, got {type(rng).__name__}")
    if int(n_waypoints) != n_waypoints or n_waypoints < 1:
        raise GmflocError(f"n_waypoints: expected an integer >= 1, got {n_waypoints!r}")
    for name, v in (("speed_mps", speed_mps), ("rate_hz", rate_hz), ("duration_s", duration_s)):
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise GmflocError(f"{name}: expected a positive number, got {v!r}")
    start = np.asarray(start_xy, dtype=float).reshape(-1)
    if start.shape != (2,) or not np.all(np.isfinite(start)):
        raise GmflocError(f"start_xy: expected (x, y), got {start_xy!r}")
    K = max(1, round(duration_s * rate_hz))
    step = speed_mps / rate_hz
    need = step * (K - 1)

    grid, origin, h = floorplan.occupancy(resolution, clearance)
    ny, nx = grid.shape
    free = ~grid
    if not free.any():
        raise GmflocError("exploration_route: the allowed area has no free cell "
                          "(check area, walls and clearance)")
    j0 = min(max(math.floor((start[0] - origin[0]) / h), 0), nx - 1)
    i0 = min(max(math.floor((start[1] - origin[1]) / h), 0), ny - 1)

    def centres(cells: ArrayLike) -> NDArray[np.float64]:
        """Centres (M, 2) of (row, col) cells (M, 2)."""
        return origin + (np.asarray(cells, float).reshape(-1, 2)[:, ::-1] + 0.5) * h

    if grid[i0, j0]:
        fi, fj = np.nonzero(free)
        c = centres(np.column_stack([fi, fj]))
        k = int(np.argmin(np.hypot(*(c - start).T)))
        i0, j0 = int(fi[k]), int(fj[k])
        poly_pts = [centres([(i0, j0)])[0]]
    else:
        poly_pts = [start, centres([(i0, j0)])[0]]
    from scipy import ndimage  # SciPy loads on first use (fast start)

    labels, _ = ndimage.label(free)
    ri, rj = np.nonzero(labels == labels[i0, j0])
    reach = np.column_stack([ri, rj])
    reach_xy = centres(reach)

    length = float(np.hypot(*(poly_pts[-1] - poly_pts[0]))) if len(poly_pts) > 1 else 0.0
    cur: Cell = (i0, j0)
    batches = 0
    while length < need and len(reach) > 1 and batches < _MAX_BATCHES:
        batches += 1
        pick = rng.choice(len(reach), size=min(int(n_waypoints), len(reach)), replace=False)
        todo = list(pick.tolist())
        while todo and length < need:
            cur_xy = centres([cur])[0]
            dist = np.hypot(*(reach_xy[todo] - cur_xy).T)
            nxt = todo.pop(int(np.argmin(dist)))
            goal = (int(reach[nxt, 0]), int(reach[nxt, 1]))
            if goal == cur:
                continue
            cells = astar(grid, cur, goal)[1:]
            pts = centres(cells)
            prev = poly_pts[-1]
            length += float(np.sum(np.hypot(*np.diff(np.vstack([prev, pts]), axis=0).T)))
            poly_pts.extend(pts)
            cur = goal
    return _resample(np.vstack(poly_pts), step, K)
