"""Scenarios (building, robots, sources, radio) and the simulation of one run.

A scenario is a JSON or YAML mapping. Built-in: ``"los"`` and ``"nlos"``
(:data:`BUILTIN_SCENARIOS`, files in ``gmfloc/sim/scenarios/``); any other argument of
:func:`load_scenario` is a path to a ``.json`` / ``.yaml`` / ``.yml`` file. Schema (units:
metres, seconds, dB; ``[xmin, ymin, xmax, ymax]`` rectangles)::

    name: "los"                        # default: the file's stem
    description: "..."                 # optional
    floorplan:                         # either wall segments …
      walls: [[x1, y1, x2, y2, loss_db], ...]
      bounds: [xmin, ymin, xmax, ymax] # optional, default: box around walls and area
    floorplan:                         # … or a ROS map_server map
      map: "maps/floor.yaml"           # relative to the scenario file, or absolute
      wall_loss_db: 5.0                # loss of one wall (optional, default 5)
    area: [xmin, ymin, xmax, ymax]     # allowed exploration rectangle
    start_box: [xmin, ymin, xmax, ymax]
    robots: [{id: "r1", start: [x, y]}, ...]    # starts inside start_box
    sources: [{id: "s1", xy: [x, y]}, ...]   # + optional tx_power_db (default 0): the
                                       #   source's transmit power relative to snr_1m_db
    assignment: {"r1": "s1", ...}      # robot → the source it localises (every robot)
    duration_s: 300                    # optional; run length (K = duration_s · rate_hz rows
    speed_mps: 1.0                     #   per robot, t = 0, 1/rate_hz, …)
    rate_hz: 1.0
    pose_noise_m: 0.1                  # σ of the reported (SLAM) pose error per axis
    n_waypoints: 12                    # waypoints per tour batch (see gmfloc.radio.sim.route)
    grid_resolution_m: 0.5             # planning grid
    clearance_m: 0.3                   # distance the planner keeps from walls
    propagation: {snr_1m_db: 60, exponent: 2.2, d_min_m: 0.5, shadowing_db: 4,
                  shadowing_corr_m: 3, rician_k_db: 6, fading: true, noise_floor_db: 3}
    prior: {mean: [x, y], cov: [[.., ..], [.., ..]]}   # optional filter prior
    receiver_height_m: 20.0            # optional: the robots fly at this height above the
                                       #   sources (a drone over ground transmitters)

Every key except ``floorplan``, ``area``, ``start_box``, ``robots``, ``sources`` and
``assignment`` is optional (the defaults are shown; ``propagation`` keys default one by
one, see :class:`gmfloc.radio.sim.propagation.PropagationParams`). Unknown keys are errors, so
a typo is not silently ignored. The default prior is the centre of ``area`` with
covariance ``diag((w/2)², (h/2)²)`` for an area ``w × h``.

:func:`simulate` runs a scenario: for every robot (in the file's order) it draws an
exploration route (:func:`gmfloc.radio.sim.route.exploration_route`), the SNR of its assigned
source along it (:func:`gmfloc.radio.sim.propagation.snr_db`, the travelled distance driving
the shadowing correlation) and the reported pose ``xy = true + N(0, pose_noise_m² I)``.
All draws come from the one generator passed in, so a seed fixes the whole run.

``every_source=True`` makes every robot read every source (on its own channel: each
pair its own shadowing field and fading, each source at its own ``tx_power_db``), the
log then naming the source of each row (the ``source`` column, see
:mod:`gmfloc.radio.logs`). The assigned pairs are drawn first, exactly as without it,
so their rows are the same; the other pairs come from a generator spawned from one
draw of ``rng`` after them. With
``receiver_height_m`` the distances are 3-D (the receiver that height above its source)
and the log carries the ``z`` column (the height, exact), to be localised with the
radio model's ``source_height = 0``; without it the log has no ``z`` column.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gmfloc.errors import GmflocError
from gmfloc.radio.sim.floorplan import FloorPlan, load_occupancy_map
from gmfloc.radio.sim.propagation import PropagationParams, snr_db
from gmfloc.radio.sim.route import exploration_route

__all__ = ["BUILTIN_SCENARIOS", "Scenario", "SimResult", "load_scenario", "simulate"]

#: names accepted by :func:`load_scenario` besides file paths
BUILTIN_SCENARIOS: tuple[str, ...] = ("los", "nlos")

_REQUIRED = ("floorplan", "area", "start_box", "robots", "sources", "assignment")
_OPTIONAL = {
    "name": None,
    "description": "",
    "duration_s": 300.0,
    "speed_mps": 1.0,
    "rate_hz": 1.0,
    "pose_noise_m": 0.1,
    "n_waypoints": 12,
    "grid_resolution_m": 0.5,
    "clearance_m": 0.3,
    "propagation": None,
    "prior": None,
    "receiver_height_m": None,
}

XY = tuple[float, float]


# ---------------------------------------------------------------------- validation helpers
def _fail(where: str, key: str, problem: str) -> GmflocError:
    return GmflocError(f"{where}: key '{key}': {problem}")


def _number(where: str, key: str, v: Any, *, positive: bool = False,
            nonneg: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise _fail(where, key, f"expected a finite number, got {v!r}")
    if positive and not v > 0:
        raise _fail(where, key, f"expected > 0, got {v!r}")
    if nonneg and v < 0:
        raise _fail(where, key, f"expected >= 0, got {v!r}")
    return float(v)


def _vec(where: str, key: str, v: Any, n: int) -> tuple[float, ...]:
    if not isinstance(v, list | tuple) or len(v) != n:
        raise _fail(where, key, f"expected a list of {n} numbers, got {v!r}")
    return tuple(_number(where, f"{key}[{i}]", x) for i, x in enumerate(v))


def _rect(where: str, key: str, v: Any) -> tuple[float, float, float, float]:
    r = _vec(where, key, v, 4)
    if not (r[0] < r[2] and r[1] < r[3]):
        raise _fail(where, key, f"expected [xmin, ymin, xmax, ymax] with min < max, got {v!r}")
    return r  # type: ignore[return-value]


def _inside(xy: tuple[float, ...], rect: tuple[float, ...]) -> bool:
    return rect[0] <= xy[0] <= rect[2] and rect[1] <= xy[1] <= rect[3]


def _id_list(where: str, key: str, v: Any, entry: str,
             optional: tuple[str, ...] = ()) -> dict[str, XY]:
    if not isinstance(v, list) or not v:
        raise _fail(where, key, f"expected a non-empty list of {{id, {entry}}} entries")
    out: dict[str, XY] = {}
    for i, item in enumerate(v):
        k = f"{key}[{i}]"
        if not isinstance(item, Mapping):
            raise _fail(where, k, f"expected {{id: ..., {entry}: [x, y]}}, got {item!r}")
        extra = set(item) - {"id", entry, *optional}
        if extra:
            raise _fail(where, f"{k}.{sorted(extra)[0]}", "unknown key")
        if "id" not in item or not isinstance(item["id"], str) or not item["id"]:
            raise _fail(where, f"{k}.id", "expected a non-empty string")
        if item["id"] in out:
            raise _fail(where, f"{k}.id", f"duplicate id {item['id']!r}")
        if entry not in item:
            raise _fail(where, f"{k}.{entry}", "missing")
        out[item["id"]] = _vec(where, f"{k}.{entry}", item[entry], 2)  # type: ignore[assignment]
    return out


def _floorplan(where: str, spec: Any, area: tuple, start_box: tuple, base_dir: Path | None
               ) -> tuple[FloorPlan, dict[str, Any]]:
    """The FloorPlan and the JSON-able normalised spec (map paths made absolute)."""
    if not isinstance(spec, Mapping):
        raise _fail(where, "floorplan", "expected a mapping with 'walls' or 'map'")
    if ("walls" in spec) == ("map" in spec):
        raise _fail(where, "floorplan", "expected exactly one of 'walls' or 'map'")
    if "walls" in spec:
        extra = set(spec) - {"walls", "bounds"}
        if extra:
            raise _fail(where, f"floorplan.{sorted(extra)[0]}", "unknown key")
        raw = spec["walls"]
        if not isinstance(raw, list):
            raise _fail(where, "floorplan.walls", "expected a list of [x1, y1, x2, y2, loss_db]")
        rows = [_vec(where, f"floorplan.walls[{i}]", w, 5) for i, w in enumerate(raw)]
        arr = np.array(rows, dtype=float).reshape(-1, 5)
        if np.any(arr[:, 4] < 0):
            i = int(np.argmax(arr[:, 4] < 0))
            raise _fail(where, f"floorplan.walls[{i}]", "loss_db must be >= 0")
        if "bounds" in spec:
            bounds = _rect(where, "floorplan.bounds", spec["bounds"])
        else:
            pts = np.vstack([arr[:, :2], arr[:, 2:4], [area[:2], area[2:]]])
            bounds = (*pts.min(axis=0).tolist(), *pts.max(axis=0).tolist())
        fp = FloorPlan(walls=arr[:, :4].reshape(-1, 2, 2), wall_loss_db=arr[:, 4],
                       area=area, start_box=start_box, bounds=bounds)
        norm = {"walls": [list(r) for r in rows], "bounds": list(bounds)}
        return fp, norm
    extra = set(spec) - {"map", "wall_loss_db"}
    if extra:
        raise _fail(where, f"floorplan.{sorted(extra)[0]}", "unknown key")
    if not isinstance(spec["map"], str):
        raise _fail(where, "floorplan.map", f"expected a path string, got {spec['map']!r}")
    loss = _number(where, "floorplan.wall_loss_db", spec.get("wall_loss_db", 5.0), nonneg=True)
    mpath = Path(spec["map"]).expanduser()
    if not mpath.is_absolute() and base_dir is not None:
        mpath = base_dir / mpath
    fp = load_occupancy_map(mpath, wall_loss_db=loss, area=area, start_box=start_box)
    return fp, {"map": str(mpath.resolve()), "wall_loss_db": loss}


# ---------------------------------------------------------------------- Scenario
@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario (see the module docstring for the schema and units).

    ``robots`` maps robot id → start ``(x, y)``; ``sources`` maps source id → ``(x, y)``;
    ``assignment`` maps robot id → source id; ``tx_power_db`` maps source id → its
    transmit power (dB, added to ``propagation.snr_1m_db``; default 0). ``floorplan_spec``
    is the normalised ``floorplan`` entry (used by :meth:`to_dict`).
    """

    name: str
    floorplan: FloorPlan
    robots: dict[str, XY]
    sources: dict[str, XY]
    assignment: dict[str, str]
    floorplan_spec: dict[str, Any]
    description: str = ""
    duration_s: float = 300.0
    speed_mps: float = 1.0
    rate_hz: float = 1.0
    pose_noise_m: float = 0.1
    n_waypoints: int = 12
    grid_resolution_m: float = 0.5
    clearance_m: float = 0.3
    propagation: PropagationParams = field(default_factory=PropagationParams)
    prior: dict[str, Any] | None = None
    receiver_height_m: float | None = None
    tx_power_db: dict[str, float] = field(default_factory=dict)

    @classmethod
    def from_dict(cls, d: Any, where: str = "scenario", base_dir: str | os.PathLike | None = None
                  ) -> Scenario:
        """Validate a scenario mapping; ``where`` names it in errors and ``base_dir``
        resolves a relative ``floorplan.map``."""
        if not isinstance(d, Mapping):
            raise GmflocError(f"{where}: expected a mapping (JSON object) at the top level")
        for key in d:
            if key not in _REQUIRED and key not in _OPTIONAL:
                raise _fail(where, key, "unknown key (known: "
                            f"{', '.join(sorted((*_REQUIRED, *_OPTIONAL)))})")
        for key in _REQUIRED:
            if key not in d:
                raise _fail(where, key, "missing")
        area = _rect(where, "area", d["area"])
        start_box = _rect(where, "start_box", d["start_box"])
        fp, fspec = _floorplan(where, d["floorplan"], area, start_box,
                               Path(base_dir) if base_dir is not None else None)
        robots = _id_list(where, "robots", d["robots"], "start")
        sources = _id_list(where, "sources", d["sources"], "xy", ("tx_power_db",))
        power = {item["id"]: _number(where, f"sources[{i}].tx_power_db", item["tx_power_db"])
                 for i, item in enumerate(d["sources"]) if "tx_power_db" in item}
        for rid, start in robots.items():
            if not _inside(start, start_box):
                raise _fail(where, "robots", f"start {list(start)} of robot {rid!r} is outside "
                            f"start_box {list(start_box)}")
        assignment = d["assignment"]
        if not isinstance(assignment, Mapping):
            raise _fail(where, "assignment", "expected a mapping robot id -> source id")
        for rid, sid in assignment.items():
            if rid not in robots:
                raise _fail(where, f"assignment.{rid}", "no robot with this id")
            if sid not in sources:
                raise _fail(where, f"assignment.{rid}", f"no source with id {sid!r}")
        for rid in robots:
            if rid not in assignment:
                raise _fail(where, "assignment", f"robot {rid!r} has no source")
        opt = {k: d.get(k, v) for k, v in _OPTIONAL.items()}
        name = opt["name"] if opt["name"] is not None else where
        if not isinstance(name, str):
            raise _fail(where, "name", f"expected a string, got {name!r}")
        if not isinstance(opt["description"], str):
            raise _fail(where, "description", "expected a string")
        nums = {k: _number(where, k, opt[k], positive=True)
                for k in ("duration_s", "speed_mps", "rate_hz", "grid_resolution_m")}
        pose_noise = _number(where, "pose_noise_m", opt["pose_noise_m"], nonneg=True)
        clearance = _number(where, "clearance_m", opt["clearance_m"], nonneg=True)
        nwp = opt["n_waypoints"]
        if isinstance(nwp, bool) or not isinstance(nwp, int) or nwp < 1:
            raise _fail(where, "n_waypoints", f"expected an integer >= 1, got {nwp!r}")
        prop = PropagationParams.from_dict(opt["propagation"], where=f"{where}: propagation")
        height = opt["receiver_height_m"]
        if height is not None:
            height = _number(where, "receiver_height_m", height, nonneg=True)
            if height > 1e4:
                raise _fail(where, "receiver_height_m", f"expected at most 1e4 m, got {height}")
        prior = opt["prior"]
        if prior is not None:
            if not isinstance(prior, Mapping) or set(prior) != {"mean", "cov"}:
                raise _fail(where, "prior", "expected {mean: [x, y], cov: [[..], [..]]}")
            mean = _vec(where, "prior.mean", prior["mean"], 2)
            cov_raw = prior["cov"]
            if not isinstance(cov_raw, list | tuple) or len(cov_raw) != 2:
                raise _fail(where, "prior.cov", "expected a 2x2 nested list")
            cov = [list(_vec(where, f"prior.cov[{i}]", r, 2)) for i, r in enumerate(cov_raw)]
            c = np.array(cov)
            if not np.allclose(c, c.T) or np.any(np.linalg.eigvalsh(0.5 * (c + c.T)) <= 0):
                raise _fail(where, "prior.cov", "expected a symmetric positive definite matrix")
            prior = {"mean": list(mean), "cov": cov}
        return cls(
            name=name, floorplan=fp, robots=dict(robots), sources=dict(sources),
            assignment={str(k): str(v) for k, v in assignment.items()}, floorplan_spec=fspec,
            description=opt["description"], pose_noise_m=pose_noise, n_waypoints=nwp,
            clearance_m=clearance, propagation=prop, prior=prior, receiver_height_m=height,
            tx_power_db=power, **nums,
        )

    def prior_mean(self) -> NDArray[np.float64]:
        """Prior mean (2,) for the source position: ``prior.mean`` or the area's centre."""
        if self.prior is not None:
            return np.array(self.prior["mean"], dtype=float)
        x0, y0, x1, y1 = self.floorplan.area
        return np.array([(x0 + x1) / 2.0, (y0 + y1) / 2.0])

    def prior_cov(self) -> NDArray[np.float64]:
        """Prior covariance (2, 2): ``prior.cov`` or ``diag((w/2)², (h/2)²)`` of the area."""
        if self.prior is not None:
            return np.array(self.prior["cov"], dtype=float)
        x0, y0, x1, y1 = self.floorplan.area
        return np.diag([((x1 - x0) / 2.0) ** 2, ((y1 - y0) / 2.0) ** 2])

    def n_steps(self) -> int:
        """Rows per robot: ``round(duration_s · rate_hz)``."""
        return max(1, round(self.duration_s * self.rate_hz))

    def to_dict(self) -> dict[str, Any]:
        """The scenario as a JSON-able mapping in the file schema (``from_dict`` reads it
        back)."""
        fp = self.floorplan
        out = {
            "name": self.name,
            "description": self.description,
            "floorplan": json.loads(json.dumps(self.floorplan_spec)),
            "area": list(fp.area),
            "start_box": list(fp.start_box),
            "robots": [{"id": r, "start": list(xy)} for r, xy in self.robots.items()],
            "sources": [{"id": s, "xy": list(xy),
                         **({"tx_power_db": self.tx_power_db[s]} if s in self.tx_power_db
                            else {})} for s, xy in self.sources.items()],
            "assignment": dict(self.assignment),
            "duration_s": self.duration_s,
            "speed_mps": self.speed_mps,
            "rate_hz": self.rate_hz,
            "pose_noise_m": self.pose_noise_m,
            "n_waypoints": self.n_waypoints,
            "grid_resolution_m": self.grid_resolution_m,
            "clearance_m": self.clearance_m,
            "propagation": self.propagation.to_dict(),
            "prior": {"mean": self.prior_mean().tolist(), "cov": self.prior_cov().tolist()},
        }
        if self.receiver_height_m is not None:
            out["receiver_height_m"] = self.receiver_height_m
        return out


def _parse_file(path: Path) -> Any:
    try:
        text = path.read_text()
    except OSError as exc:
        raise GmflocError(f"{path}: cannot read scenario ({exc.strerror or exc})") from None
    if path.suffix.lower() == ".json":
        try:
            return json.loads(text)
        except json.JSONDecodeError as exc:
            raise GmflocError(f"{path}: not valid JSON ({exc})") from None
    import yaml

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise GmflocError(f"{path}: not valid YAML ({exc})") from None


def load_scenario(name_or_path: str | os.PathLike | Scenario) -> Scenario:
    """A built-in scenario by name (:data:`BUILTIN_SCENARIOS`) or one read from a
    ``.json`` / ``.yaml`` / ``.yml`` file (a :class:`Scenario` is returned as is)."""
    if isinstance(name_or_path, Scenario):
        return name_or_path
    text = os.fspath(name_or_path)
    if not isinstance(name_or_path, os.PathLike) and text in BUILTIN_SCENARIOS:
        res = resources.files("gmfloc.radio.sim").joinpath("scenarios", f"{text}.json")
        data = json.loads(res.read_text())
        return Scenario.from_dict(data, where=f"built-in scenario '{text}'")
    path = Path(text).expanduser()
    if path.suffix.lower() not in (".json", ".yaml", ".yml"):
        raise GmflocError(f"scenario: unknown scenario {text!r}; built-in: "
                          f"{', '.join(BUILTIN_SCENARIOS)}, or a path to a .json/.yaml file")
    if not path.is_file():
        raise GmflocError(f"scenario: file not found: {path}")
    data = _parse_file(path)
    if isinstance(data, Mapping) and "name" not in data:
        data = {**data, "name": path.stem}
    return Scenario.from_dict(data, where=str(path), base_dir=path.parent)


# ---------------------------------------------------------------------- simulation
@dataclass(frozen=True, eq=False)
class SimResult:
    """One simulated run.

    ``log`` the :class:`gmfloc.radio.logs.RadioLog` (reported poses, whole-dB SNR, NaN = no
    reading; rows sorted by ``t`` then robot id); per row of the log: ``true_xy`` (K, 2)
    the robot's true position, ``los`` (K,) True where robot and its source see each other,
    ``snr_clean`` (K,) the SNR before rounding and the noise floor (``los`` and
    ``snr_clean`` of the row's own source with ``every_source``).
    """

    log: Any
    true_xy: NDArray[np.float64]
    los: NDArray[np.bool_]
    snr_clean: NDArray[np.float64]


def simulate(scenario: Scenario | str, rng: np.random.Generator,
             every_source: bool = False) -> SimResult:
    """Simulate one run of ``scenario`` (a :class:`Scenario` or a name/path for
    :func:`load_scenario`) with every draw from ``rng`` (module docstring);
    ``every_source``: every robot reads every source (the log's ``source`` column)."""
    from gmfloc.radio.logs import RadioLog

    if not isinstance(rng, np.random.Generator):
        raise GmflocError(f"rng: expected a numpy.random.Generator, got {type(rng).__name__}")
    sc = load_scenario(scenario)
    fp = sc.floorplan
    K = sc.n_steps()
    t_one = np.arange(K) / sc.rate_hz
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("t", "robot", "xy", "snr", "true",
                                                          "los", "clean", "source")}
    routes: dict[str, tuple[NDArray, NDArray, NDArray]] = {}  # true, travelled, reported

    def read(rid: str, sid: str, gen: np.random.Generator) -> None:
        true, travelled, _ = routes[rid]
        src = np.array(sc.sources[sid], dtype=float)
        prop = sc.propagation
        if sc.tx_power_db.get(sid, 0.0) != 0.0:
            prop = replace(prop, snr_1m_db=prop.snr_1m_db + sc.tx_power_db[sid])
        snr, clean, los = snr_db(fp, src, true, travelled, gen, prop,
                                 height_m=sc.receiver_height_m or 0.0)
        for key, v in (("t", t_one), ("robot", np.full(K, rid, dtype=object)),
                       ("source", np.full(K, sid, dtype=object)), ("snr", snr),
                       ("true", true), ("los", los), ("clean", clean)):
            parts[key].append(v)

    for rid, start in sc.robots.items():
        true = exploration_route(
            fp, start, rng, n_waypoints=sc.n_waypoints, speed_mps=sc.speed_mps,
            rate_hz=sc.rate_hz, duration_s=sc.duration_s,
            resolution=sc.grid_resolution_m, clearance=sc.clearance_m,
        )
        travelled = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(true, axis=0).T))])
        routes[rid] = (true, travelled, true)
        read(rid, sc.assignment[rid], rng)
        reported = true + rng.normal(0.0, sc.pose_noise_m, size=true.shape)
        routes[rid] = (true, travelled, reported)
        parts["xy"].append(reported)
    if every_source:  # the other pairs, after every draw of the assigned ones
        others = np.random.default_rng(int(rng.integers(2**63)))
        for rid in sc.robots:
            for sid in sc.sources:
                if sid != sc.assignment[rid]:
                    read(rid, sid, others)
                    parts["xy"].append(routes[rid][2])
    cat = {k: np.concatenate(v) for k, v in parts.items()}
    keys = (cat["source"].astype(str), cat["robot"].astype(str), cat["t"])
    order = np.lexsort(keys if every_source else keys[1:])
    meta = {
        "scenario": sc.to_dict(),
        "sources": {s: list(xy) for s, xy in sc.sources.items()},
        "assignment": dict(sc.assignment),
        "seed": None,
    }
    z = None if sc.receiver_height_m is None else np.full(order.shape, sc.receiver_height_m)
    log = RadioLog(t=cat["t"][order], robot=cat["robot"][order].astype(str),
                   xy=cat["xy"][order], snr=cat["snr"][order], meta=meta, z=z,
                   source=cat["source"][order].astype(str) if every_source else None)
    return SimResult(log=log, true_xy=cat["true"][order], los=cat["los"][order],
                     snr_clean=cat["clean"][order])
