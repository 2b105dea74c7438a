"""Floor plans for the radio simulator: wall segments, each with a penetration loss.

A :class:`FloorPlan` is a set of ``W`` straight walls ``a_w → b_w`` (metres, shape
``(W, 2, 2)``), each with the loss ``L_w`` in dB that a radio path pays for crossing it,
plus three axis-aligned rectangles ``(xmin, ymin, xmax, ymax)``: the building ``bounds``,
the ``area`` the robots are allowed to explore and the ``start_box`` they start in.

Crossing test
-------------
The path ``p → q`` and the wall ``a → b`` meet where ``p + t r = a + u s`` with
``r = q − p`` and ``s = b − a``. With the 2-D cross product ``x × y = x₀y₁ − x₁y₀``::

    t = ((a − p) × s) / (r × s),      u = ((a − p) × r) / (r × s).

The wall is *crossed* when ``r × s ≠ 0`` (parallel or collinear paths never cross),
``0 < t < 1`` (strictly inside the path: a robot or a source standing on a wall is not
behind it) and ``0 ≤ u < 1`` (a wall owns its start point but not its end point, so a path
through the joint of two chained walls, e.g. a wall and the door set into it, pays once).
The multi-wall loss of a path is ``Σ_w L_w · crossed_w`` and the path is line of sight
when it crosses nothing. Both are computed for ``K`` paths against ``W`` walls at once as
``(K, W)`` arrays (chunked over ``K`` to bound memory).

Occupancy grid
--------------
For path planning, :meth:`FloorPlan.occupancy` rasterises the plan on a square grid over
``bounds`` (cell ``(i, j)`` has its centre at ``origin + ((j + ½) h, (i + ½) h)`` for
resolution ``h``): a cell is blocked when its centre lies outside ``area`` or within
``max(clearance, h/√2)`` of a wall. The ``h/√2`` floor guarantees that the straight move
between two free 8-neighbours never crosses a wall.

ROS occupancy maps
------------------
:func:`load_occupancy_map` reads a ROS ``map_server`` map (YAML + PGM). A pixel value
``v ∈ [0, 255]`` has occupancy probability ``p = (255 − v)/255`` (``v/255`` when
``negate: 1``); ``p > occupied_thresh`` is occupied. Every boundary edge between an
occupied cell and a non-occupied one becomes a wall face, collinear neighbouring edges are
merged into one segment, and each face carries ``wall_loss_db / 2``, so a path through a
solid wall (in one face, out the other) pays ``wall_loss_db``. Only the faces are walls: the
inside of an occupied region thicker than twice the clearance rasterises as free, but its
blocked outline cuts it off from the rest of the map, so a planner that stays in the start's
connected component (as :func:`gmfloc.radio.sim.route.exploration_route` does) never enters it.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import GmflocError, ShapeError
from gmfloc.numerics import kernels

__all__ = ["FloorPlan", "load_occupancy_map"]

Rect = tuple[float, float, float, float]

# Largest number of (path, wall) pairs evaluated in one vectorised block.
_PAIR_BLOCK = 1 << 21


def _rect(name: str, value: object) -> Rect:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError(f"{name}: expected (xmin, ymin, xmax, ymax), got {value!r}") from None
    if arr.shape != (4,) or not np.all(np.isfinite(arr)):
        raise ShapeError(f"{name}: expected 4 finite numbers (xmin, ymin, xmax, ymax), "
                         f"got {value!r}")
    if not (arr[0] < arr[2] and arr[1] < arr[3]):
        raise GmflocError(f"{name}: expected xmin < xmax and ymin < ymax, got {value!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]), float(arr[3]))


def _points(name: str, value: ArrayLike) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ShapeError(f"{name}: expected shape (2,) or (K, 2), got {np.shape(value)}")
    return arr


@dataclass(frozen=True, eq=False)
class FloorPlan:
    """Walls with per-wall loss and the rectangles of the building.

    Attributes
    ----------
    walls : (W, 2, 2) float — segment endpoints ``walls[w] = [[x1, y1], [x2, y2]]``, metres.
    wall_loss_db : (W,) float — loss of crossing each wall, dB (≥ 0).
    area : (xmin, ymin, xmax, ymax) — the rectangle the robots may explore.
    start_box : (xmin, ymin, xmax, ymax) — where the robots start.
    bounds : (xmin, ymin, xmax, ymax) — the building (extent of the occupancy grid).
    """

    walls: NDArray[np.float64]
    wall_loss_db: NDArray[np.float64]
    area: Rect
    start_box: Rect
    bounds: Rect

    def __post_init__(self) -> None:
        try:
            walls = np.array(self.walls, dtype=float)
            loss = np.array(self.wall_loss_db, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ShapeError("walls / wall_loss_db: expected arrays of numbers") from None
        if walls.size == 0:
            walls = np.zeros((0, 2, 2))
        if walls.ndim != 3 or walls.shape[1:] != (2, 2):
            raise ShapeError(f"walls: expected shape (W, 2, 2), got {walls.shape}")
        if loss.shape != (walls.shape[0],):
            raise ShapeError(f"wall_loss_db: expected shape ({walls.shape[0]},), "
                             f"got {np.shape(self.wall_loss_db)}")
        if not (np.all(np.isfinite(walls)) and np.all(np.isfinite(loss))):
            raise ShapeError("walls / wall_loss_db: contain NaN or inf")
        if np.any(loss < 0):
            raise GmflocError("wall_loss_db: losses must be >= 0 dB")
        walls.setflags(write=False)
        loss.setflags(write=False)
        object.__setattr__(self, "walls", walls)
        object.__setattr__(self, "wall_loss_db", loss)
        for name in ("area", "start_box", "bounds"):
            object.__setattr__(self, name, _rect(name, getattr(self, name)))

    @property
    def n_walls(self) -> int:
        """Number of wall segments ``W``."""
        return int(self.walls.shape[0])

    # ------------------------------------------------------------------ radio geometry
    def crossings(self, p: ArrayLike, q: ArrayLike) -> NDArray[np.bool_]:
        """``(K, W)`` bool: does path ``p[k] → q[k]`` cross wall ``w`` (module docstring)?

        ``p`` and ``q`` are ``(K, 2)``, or one of them ``(2,)`` (broadcast)."""
        p, q = _points("p", p), _points("q", q)
        if p.shape[0] != q.shape[0]:
            if p.shape[0] == 1:
                p = np.broadcast_to(p, q.shape)
            elif q.shape[0] == 1:
                q = np.broadcast_to(q, p.shape)
            else:
                raise ShapeError(f"p, q: expected the same number of points, got "
                                 f"{p.shape[0]} and {q.shape[0]}")
        K, W = p.shape[0], self.n_walls
        out = np.zeros((K, W), dtype=bool)
        if K == 0 or W == 0:
            return out
        a = self.walls[:, 0, :]
        s = self.walls[:, 1, :] - a
        step = max(1, _PAIR_BLOCK // W)
        for k0 in range(0, K, step):
            pk, rk = p[k0:k0 + step], q[k0:k0 + step] - p[k0:k0 + step]
            ap_x = a[None, :, 0] - pk[:, None, 0]
            ap_y = a[None, :, 1] - pk[:, None, 1]
            rx, ry = rk[:, None, 0], rk[:, None, 1]
            denom = rx * s[None, :, 1] - ry * s[None, :, 0]
            t_num = ap_x * s[None, :, 1] - ap_y * s[None, :, 0]
            u_num = ap_x * ry - ap_y * rx
            with np.errstate(divide="ignore", invalid="ignore"):
                t = t_num / denom
                u = u_num / denom
            out[k0:k0 + step] = (denom != 0) & (t > 0) & (t < 1) & (u >= 0) & (u < 1)
        return out

    def wall_losses(self, p: ArrayLike, q: ArrayLike) -> NDArray[np.float64]:
        """``(K,)`` total wall loss (dB) crossed by the paths ``p[k] → q[k]`` (shapes as
        :meth:`crossings`): compiled (:func:`gmfloc.numerics.kernels.wall_losses`) when the
        kernels are on, else the crossing table times the losses — the same sums."""
        if kernels.ENABLED and self.n_walls:
            p, q = _points("p", p), _points("q", q)
            if q.shape[0] == 1 and p.shape[0] > 1:
                q = np.broadcast_to(q, p.shape)
            if p.shape[0] in (1, q.shape[0]):
                a = self.walls[:, 0, :]
                return kernels.wall_losses(p, q, a, self.walls[:, 1, :] - a, self.wall_loss_db)
        return self.crossings(p, q).astype(float) @ self.wall_loss_db

    def line_of_sight(self, p: ArrayLike, q: ArrayLike) -> NDArray[np.bool_]:
        """``(K,)`` bool: the path ``p[k] → q[k]`` crosses no wall."""
        return ~self.crossings(p, q).any(axis=1)

    # ------------------------------------------------------------------ planning grid
    def occupancy(
        self, resolution: float = 0.25, clearance: float = 0.3
    ) -> tuple[NDArray[np.bool_], NDArray[np.float64], float]:
        """Rasterise for path planning: ``(grid (ny, nx) bool True = blocked, origin (2,),
        resolution)``. Blocked: centre outside ``area`` or within ``max(clearance, h/√2)``
        of a wall (module docstring)."""
        h = float(resolution)
        if not (h > 0 and math.isfinite(h)):
            raise GmflocError(f"resolution: expected metres > 0, got {resolution!r}")
        if not (clearance >= 0 and math.isfinite(clearance)):
            raise GmflocError(f"clearance: expected metres >= 0, got {clearance!r}")
        bx0, by0, bx1, by1 = self.bounds
        nx = max(1, math.ceil((bx1 - bx0) / h - 1e-9))
        ny = max(1, math.ceil((by1 - by0) / h - 1e-9))
        origin = np.array([bx0, by0])
        xc = bx0 + (np.arange(nx) + 0.5) * h
        yc = by0 + (np.arange(ny) + 0.5) * h
        ax0, ay0, ax1, ay1 = self.area
        grid = ~((yc[:, None] >= ay0) & (yc[:, None] <= ay1)
                 & (xc[None, :] >= ax0) & (xc[None, :] <= ax1))
        rad = max(float(clearance), h / math.sqrt(2.0))
        rad2 = rad * rad
        # Loop over walls, each touching only the cells of its own bounding box (+ radius).
        for (x1, y1), (x2, y2) in self.walls:
            j0 = max(0, math.floor((min(x1, x2) - rad - bx0) / h))
            j1 = min(nx, math.ceil((max(x1, x2) + rad - bx0) / h) + 1)
            i0 = max(0, math.floor((min(y1, y2) - rad - by0) / h))
            i1 = min(ny, math.ceil((max(y1, y2) + rad - by0) / h) + 1)
            if j0 >= j1 or i0 >= i1:
                continue
            px = xc[None, j0:j1] - x1
            py = yc[i0:i1, None] - y1
            dx, dy = x2 - x1, y2 - y1
            len2 = dx * dx + dy * dy
            tt = np.clip((px * dx + py * dy) / len2, 0.0, 1.0) if len2 > 0 else 0.0
            d2 = (px - tt * dx) ** 2 + (py - tt * dy) ** 2
            grid[i0:i1, j0:j1] |= d2 <= rad2
        return grid, origin, h


# ---------------------------------------------------------------------- ROS maps
def _read_pgm(path: Path) -> NDArray[np.float64]:
    """Pixel values of a ROS map image as float ``(rows, cols)`` on 0…255, read by Pillow:
    PGM (P5 binary or P2 ASCII, any ``maxval``: Pillow scales it to the full 8- or 16-bit
    range), or any greyscale/colour image Pillow reads (PNG, …; colour is converted to
    luminance). 16-bit images are rescaled to 0…255."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            im.load()
            mode = im.mode
            if mode in ("I", "I;16", "I;16B", "I;16L"):
                pix = np.asarray(im, dtype=np.float64) * (255.0 / 65535.0)
            else:
                pix = np.asarray(im.convert("L"), dtype=np.float64)
    except UnidentifiedImageError:
        raise GmflocError(f"{path}: not a PGM image (P5, P2) nor another image Pillow "
                          "reads") from None
    except (OSError, ValueError, SyntaxError) as exc:  # truncated or malformed
        raise GmflocError(f"{path}: cannot read map image ({exc})") from None
    if pix.ndim != 2 or pix.size == 0:
        raise GmflocError(f"{path}: expected a 2-D greyscale image, got shape {pix.shape}")
    return pix


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int, int]]:
    """Maximal runs of True along axis 1 of ``mask``: ``(row, start, stop)``."""
    padded = np.zeros((mask.shape[0], mask.shape[1] + 2), dtype=np.int8)
    padded[:, 1:-1] = mask
    diff = np.diff(padded, axis=1)
    rows_s, starts = np.nonzero(diff == 1)
    rows_e, stops = np.nonzero(diff == -1)
    # nonzero returns row-major order, so starts and stops pair up one to one.
    assert np.array_equal(rows_s, rows_e)
    return list(zip(rows_s.tolist(), starts.tolist(), stops.tolist(), strict=True))


def _boundary_segments(occ: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Boundary edges of the occupied cells, merged into maximal collinear segments, in
    cell units with ``(x, y) = (col, row)`` measured from the grid's lower-left corner
    (``occ`` row 0 is the bottom row)."""
    ny, nx = occ.shape
    pad = np.zeros((ny + 2, nx + 2), dtype=bool)
    pad[1:-1, 1:-1] = occ
    # Horizontal grid line y = r (r = 0 … ny) between rows r−1 and r: edge where they differ.
    horiz = pad[1:, 1:-1] != pad[:-1, 1:-1]          # (ny + 1, nx)
    # Vertical grid line x = c between columns c−1 and c.
    vert = (pad[1:-1, 1:] != pad[1:-1, :-1]).T        # (nx + 1, ny)
    segs = [((c0, r), (c1, r)) for r, c0, c1 in _runs(horiz)]
    segs += [((c, r0), (c, r1)) for c, r0, r1 in _runs(vert)]
    return np.array(segs, dtype=float).reshape(-1, 2, 2)


def _yaml_load(path: Path) -> Any:
    try:
        import yaml
    except ImportError:  # pragma: no cover - pyyaml is a dependency
        raise GmflocError(f"{path}: reading YAML needs the 'pyyaml' package") from None
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise GmflocError(f"{path}: file not found") from None
    except OSError as exc:
        raise GmflocError(f"{path}: cannot read ({exc.strerror or exc})") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise GmflocError(f"{path}: not valid YAML ({exc})") from None


def load_occupancy_map(
    yaml_path: str | os.PathLike,
    wall_loss_db: float = 5.0,
    area: ArrayLike | None = None,
    start_box: ArrayLike | None = None,
) -> FloorPlan:
    """Floor plan from a ROS ``map_server`` map (YAML + PGM image).

    The YAML must hold ``image`` (relative to the YAML's folder, or absolute),
    ``resolution`` (m/pixel), ``origin`` ``[x, y, yaw]`` (pose of the lower-left pixel;
    a non-zero yaw rotates the walls about it), ``negate``, ``occupied_thresh`` and
    ``free_thresh``. Occupied cells become wall faces of ``wall_loss_db / 2`` each (module
    docstring). ``bounds`` is the map's extent; ``area`` defaults to the bounding box of the
    free cells and ``start_box`` to ``area``.
    """
    path = Path(yaml_path)
    doc = _yaml_load(path)
    if not isinstance(doc, dict):
        raise GmflocError(f"{path}: expected a YAML mapping of map_server keys")
    for key in ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh"):
        if key not in doc:
            raise GmflocError(f"{path}: missing key '{key}'")
    try:
        res = float(doc["resolution"])
        origin = [float(v) for v in doc["origin"]]
        negate = bool(int(doc["negate"]))
        occ_t = float(doc["occupied_thresh"])
        free_t = float(doc["free_thresh"])
    except (TypeError, ValueError):
        raise GmflocError(f"{path}: resolution, origin, negate, occupied_thresh and "
                          f"free_thresh must be numbers") from None
    if not res > 0:
        raise GmflocError(f"{path}: key 'resolution' must be > 0, got {doc['resolution']!r}")
    if len(origin) not in (2, 3):
        raise GmflocError(f"{path}: key 'origin' must be [x, y, yaw], got {doc['origin']!r}")
    if not 0 <= free_t <= occ_t <= 1:
        raise GmflocError(f"{path}: expected 0 <= free_thresh <= occupied_thresh <= 1")
    img_path = Path(str(doc["image"]))
    if not img_path.is_absolute():
        img_path = path.parent / img_path
    if not img_path.is_file():
        raise GmflocError(f"{path}: map image {img_path} not found")
    pix = _read_pgm(img_path)
    prob = pix / 255.0 if negate else (255.0 - pix) / 255.0
    occ = (prob > occ_t)[::-1]          # row 0 = bottom (lowest y)
    free = (prob < free_t)[::-1]
    ny, nx = occ.shape
    segs = _boundary_segments(occ) * res
    yaw = origin[2] if len(origin) == 3 else 0.0
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s], [s, c]])
    ox, oy = origin[0], origin[1]
    segs = segs @ rot.T + np.array([ox, oy])
    corners = np.array([[0, 0], [nx, 0], [0, ny], [nx, ny]], float) * res @ rot.T + [ox, oy]
    bounds = (*corners.min(axis=0), *corners.max(axis=0))
    if area is None:
        rows, cols = np.nonzero(free)
        if rows.size == 0:
            raise GmflocError(f"{path}: the map has no free cells (check free_thresh/negate)")
        fc = np.array([[cols.min(), rows.min()], [cols.max() + 1, rows.min()],
                       [cols.min(), rows.max() + 1], [cols.max() + 1, rows.max() + 1]], float)
        fc = fc * res @ rot.T + [ox, oy]
        area = (*fc.min(axis=0), *fc.max(axis=0))
    if start_box is None:
        start_box = area
    loss = np.full(segs.shape[0], float(wall_loss_db) / 2.0)
    return FloorPlan(walls=segs, wall_loss_db=loss, area=tuple(area),
                     start_box=tuple(start_box), bounds=tuple(float(v) for v in bounds))
