"""The planning grid a searching robot moves on: free cells, geodesic distances, paths.

One :class:`PlanningGrid` wraps a floor plan's occupancy grid
(:meth:`gmfloc.radio.sim.FloorPlan.occupancy`: True = blocked, cell ``(i, j)`` = row ``i``
(y), column ``j`` (x), centre ``origin + ((j + ½) h, (i + ½) h)``) and answers what a
policy asks between two readings:

- :meth:`PlanningGrid.cell_of` — the free cell a position is in, or the nearest free one;
- :meth:`PlanningGrid.distances` — the geodesic travel distance (m) from one cell to every
  other, and the shortest-path tree, by one Dijkstra search (``scipy.sparse.csgraph``) on
  the same 8-connected graph as :func:`gmfloc.radio.sim.astar` (step costs ``h`` and
  ``√2 h``, no corner cutting), optionally limited to a travel horizon;
- :meth:`PlanningGrid.tree_paths` — the cells of the shortest paths to many goals at once,
  walked back up the tree in one vectorised loop over the path length;
- :meth:`PlanningGrid.route` — the path the robot drives, planned by
  :func:`gmfloc.radio.sim.astar` (the simulator's planner) and returned as a polyline (m).

:class:`Mover` advances a robot along such a polyline at ``v / f`` metres per reading
(speed ``v`` m/s, reading rate ``f`` Hz), by arc length.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from gmfloc.errors import GmflocError
from gmfloc.radio.sim import FloorPlan, astar

__all__ = ["Mover", "PlanningGrid"]

_SQRT2 = math.sqrt(2.0)


class PlanningGrid:
    """The occupancy grid of ``floorplan`` at ``resolution`` m with ``clearance`` m from the
    walls, and its 8-connected graph (module docstring)."""

    def __init__(self, floorplan: FloorPlan, resolution: float = 0.5, clearance: float = 0.3
                 ) -> None:
        if not isinstance(floorplan, FloorPlan):
            raise GmflocError(f"map: expected a FloorPlan, got {type(floorplan).__name__}")
        self.floorplan = floorplan
        self.blocked, self.origin, self.h = floorplan.occupancy(resolution, clearance)
        if self.blocked.all():
            raise GmflocError("map: the allowed area has no free cell (check area, walls "
                              "and clearance)")
        ny, nx = self.blocked.shape
        self.shape = (ny, nx)
        free = ~self.blocked
        idx = np.arange(ny * nx).reshape(ny, nx)
        rows, cols, cost = [], [], []
        for di, dj, c in ((0, 1, 1.0), (1, 0, 1.0), (1, 1, _SQRT2), (1, -1, _SQRT2)):
            # source (i, j) -> (i + di, j + dj), both free; diagonals need both orthogonals
            i0, i1 = 0, ny - di
            j0, j1 = max(0, -dj), nx - max(0, dj)
            a = free[i0:i1, j0:j1] & free[i0 + di:i1 + di, j0 + dj:j1 + dj]
            if di and dj:
                a &= free[i0:i1, j0 + dj:j1 + dj] & free[i0 + di:i1 + di, j0:j1]
            s = idx[i0:i1, j0:j1][a]
            t = idx[i0 + di:i1 + di, j0 + dj:j1 + dj][a]
            rows += [s, t]
            cols += [t, s]
            cost += [np.full(2 * s.size, c * self.h)]
        r, q = np.concatenate(rows), np.concatenate(cols)
        self.graph = csr_matrix((np.concatenate(cost), (r, q)), shape=(ny * nx, ny * nx))
        self._labels, _ = ndimage.label(free)
        centres = self.centres(np.column_stack(np.nonzero(np.ones((ny, nx), bool))))
        self.cell_xy = centres  # (ny·nx, 2) centre of every cell, by flat index

    # --- cells and positions --------------------------------------------------------
    def centres(self, cells: ArrayLike) -> NDArray[np.float64]:
        """Centres ``(M, 2)`` (m) of ``(row, col)`` cells ``(M, 2)``."""
        c = np.asarray(cells, dtype=float).reshape(-1, 2)
        return self.origin + (c[:, ::-1] + 0.5) * self.h

    def flat(self, cell: tuple[int, int]) -> int:
        """The flat index ``i · nx + j`` of cell ``(i, j)``."""
        return int(cell[0]) * self.shape[1] + int(cell[1])

    def unflat(self, k: int) -> tuple[int, int]:
        """Cell ``(i, j)`` of flat index ``k``."""
        return divmod(int(k), self.shape[1])

    def cell_of(self, xy: ArrayLike, reachable_from: tuple[int, int] | None = None
                ) -> tuple[int, int]:
        """The free cell containing ``xy`` (m), else the nearest free cell (Euclidean); with
        ``reachable_from`` only cells connected to that cell count."""
        p = np.asarray(xy, dtype=float).reshape(-1)[:2]
        if p.shape != (2,) or not np.all(np.isfinite(p)):
            raise GmflocError(f"position: expected finite (x, y) in metres, got {xy!r}")
        ny, nx = self.shape
        j = min(max(math.floor((p[0] - self.origin[0]) / self.h), 0), nx - 1)
        i = min(max(math.floor((p[1] - self.origin[1]) / self.h), 0), ny - 1)
        ok = ~self.blocked
        if reachable_from is not None:
            ok = self._labels == self._labels[reachable_from]
        if ok[i, j]:
            return int(i), int(j)
        cand = np.flatnonzero(ok.ravel())
        d2 = np.sum((self.cell_xy[cand] - p) ** 2, axis=1)
        return self.unflat(int(cand[int(np.argmin(d2))]))

    def reachable(self, cell: tuple[int, int]) -> NDArray[np.int64]:
        """Flat indices of the free cells connected to ``cell`` (itself included)."""
        return np.flatnonzero((self._labels == self._labels[cell]).ravel())

    # --- distances and paths --------------------------------------------------------
    def distances(self, start: tuple[int, int], limit_m: float = np.inf
                  ) -> tuple[NDArray[np.float64], NDArray[np.int32]]:
        """Geodesic distance (m, ``inf`` beyond ``limit_m`` or unreachable) from ``start``
        to every cell (flat index) and the predecessor of each in the shortest-path tree
        (``-9999`` for none)."""
        dist, pred = dijkstra(self.graph, directed=False, indices=self.flat(start),
                              return_predecessors=True, limit=float(limit_m))
        return dist, pred

    @staticmethod
    def tree_paths(pred: NDArray[np.int32], start: int, goals: ArrayLike) -> NDArray[np.int64]:
        """Shortest paths ``(G, L)`` (flat cell indices, start excluded, goal last,
        left-padded with ``-1``) from ``start`` to each of ``goals`` along the tree ``pred``
        of :meth:`distances`: one vectorised step up the tree per cell of the longest path."""
        cur = np.asarray(goals, dtype=np.int64).reshape(-1)
        cols = []
        live = cur != start
        while live.any():
            cols.append(np.where(live, cur, -1))
            nxt = pred[np.maximum(cur, 0)].astype(np.int64)
            cur = np.where(live, nxt, cur)
            live = live & (cur != start) & (cur >= 0)
        if not cols:
            return np.full((cur.size, 0), -1, dtype=np.int64)
        return np.column_stack(cols[::-1])

    def route(self, start_xy: ArrayLike, goal: tuple[int, int]) -> NDArray[np.float64]:
        """The polyline ``(P, 2)`` (m) from ``start_xy`` through the cell centres of the A*
        path (:func:`gmfloc.radio.sim.astar`) from its cell to ``goal``."""
        start = self.cell_of(start_xy)
        goal = self.cell_of(self.centres([goal])[0], reachable_from=start)
        cells = astar(self.blocked, start, goal)
        p = np.asarray(start_xy, dtype=float).reshape(-1)[:2]
        return np.vstack([p, self.centres(cells)])


class Mover:
    """A robot driving along a polyline: :meth:`advance` moves it ``step_m`` metres of arc
    length (clamped at the end); :attr:`xy` is where it is, :attr:`done` whether it has
    arrived, :attr:`travelled_m` the distance driven in all (over every polyline)."""

    def __init__(self, xy: ArrayLike) -> None:
        self.xy = np.asarray(xy, dtype=float).reshape(-1)[:2].copy()
        self._poly = self.xy[None, :].copy()
        self._arc = np.zeros(1)
        self._s = 0.0
        self.travelled_m = 0.0

    def follow(self, polyline: ArrayLike) -> None:
        """Drive along ``polyline`` ``(P, 2)`` (m) from now on, from its first point."""
        poly = np.asarray(polyline, dtype=float).reshape(-1, 2)
        seg = np.hypot(*np.diff(poly, axis=0).T)
        keep = np.concatenate([[True], seg > 0])
        self._poly = poly[keep]
        self._arc = np.concatenate([[0.0], np.cumsum(seg[seg > 0])])
        self._s = 0.0

    @property
    def done(self) -> bool:
        """Whether the robot is at the end of its polyline."""
        return self._s >= self._arc[-1] - 1e-9

    def advance(self, step_m: float) -> NDArray[np.float64]:
        """Move ``step_m`` m along the polyline; return the new position ``(2,)``."""
        s = min(self._s + float(step_m), float(self._arc[-1]))
        new = np.array([np.interp(s, self._arc, self._poly[:, 0]),
                        np.interp(s, self._arc, self._poly[:, 1])])
        self.travelled_m += s - self._s
        self._s = s
        self.xy = new
        return new.copy()
