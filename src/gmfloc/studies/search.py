"""Autonomous search in simulation: the closed loop and its Monte Carlo study.

:func:`closed_loop` runs one search on a scenario (:mod:`gmfloc.radio.sim`): every robot
drives at ``speed_mps`` (default 1 m/s) on the scenario's planning grid (walls are
obstacles, paths by :func:`gmfloc.radio.sim.astar` through
:class:`~gmfloc.radio.search.PlanningGrid`), reads the SNR of its source once per
``1/rate_hz`` s from the simulator's propagation model, feeds a
:class:`~gmfloc.radio.tracking.Tracker` (the online filter, with the scenario's prior and
area) and re-plans from the belief through a search policy
(:mod:`gmfloc.radio.search.policies`): when it reaches its waypoint, and every
``replan_s`` s for the policies that use the belief (``greedy``, ``info``; ``explore``
only re-plans at its waypoints). Per step, in robot order: move ``v/f`` m along the path,
read, update, apply the stop rule (:class:`~gmfloc.radio.search.FoundRule`: 95 % region
below ``found_area`` m² for ``hold_s`` s); then the robots due re-plan together (one
coordinated :meth:`~gmfloc.radio.search.Policy.decide`). Each source's belief is one
:class:`~gmfloc.radio.fusion.JointFilter` (the tracker's guard: area, recovery, tempering;
a step per time stamp). By default robot ``r`` reads only its assigned source, as in the
paper's experiments, and stops when it is found. With ``fuse`` every robot reads every
source (each pair its own sensor: the assigned pair's stream is the default's), each
source's belief takes all their readings of a time stamp as one step, a robot serves its
assigned source and, once that is found, the next unfound one (robots serving one source
decide together, counting each other's planned readings); the run ends when every source
is found or at ``max_time_s``.

**The sensor** (one reading at a time, the equations of :mod:`gmfloc.radio.sim.propagation`):
path loss, walls and fading from :func:`~gmfloc.radio.sim.snr_db` at the robot's true
position; the correlated shadowing as the same AR(1) process in the travelled distance,
``X_k = ρ_k X_{k−1} + σ_X √(1 − ρ_k²) e_k``, ``ρ_k = exp(−Δs_k / L)``, carried between
readings (a standing robot sees a constant ``X``); whole-dB readings, no reading below the
noise floor; the reported pose is the true one plus ``N(0, pose_noise_m² I)``.

**Seeds**: the sensor of robot ``r`` draws from ``filter_seed(data_seed(run), "sensor/r")``
(with ``fuse``, its sensor of another source ``s`` from ``"sensor/r/s"``), the filter of
the source assigned to ``r`` from ``filter_seed(run, "r/filter")``, the policy from
``filter_seed(run, "policy/NAME")``: every policy meets the same sensor and filter streams
(common random numbers), and a run is reproduced by its seed alone.

:func:`run_search_study` runs ``n_runs`` closed loops per scenario and policy on the Monte
Carlo harness (:mod:`gmfloc.studies.montecarlo`; workers, a Dask scheduler, a crash-safe
checkpoint) and summarises, per scenario and policy (:data:`POLICY_METRICS`):

- ``success_rate``: the fraction of runs in which every source was found within
  ``max_time_s``, each declared within ``found_radius_m`` (default 3 m) of the truth (a
  declaration farther away is a false find, counted in ``false_find_rate``);
- ``median_time_to_find_s`` / ``p90_time_to_find_s``: quantiles over (run, source) of the
  time of the declaration (``null`` when the quantile falls on unfound sources);
- ``final_error_m``: the median over (run, source) of the error of the reported estimate
  at the stop (at ``max_time_s`` for a source never found);
- ``path_length_m``: the mean distance a robot drove until its source was found (or the end);
- ``decision_time_ms``: the mean wall time of one robot's decision (its share of a
  :meth:`~gmfloc.radio.search.Policy.decide` call), ``decision_time_p95_ms`` its 95th
  percentile.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import platform
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import gmfloc
from gmfloc.errors import GmflocError, check_positive_int
from gmfloc.filters import make_filter
from gmfloc.models.radio import RadioSNR
from gmfloc.radio.fusion import JointFilter, Reading
from gmfloc.radio.guard import Guard, Recovery
from gmfloc.radio.localize import validate_setup
from gmfloc.radio.search import (
    FoundRule,
    Mover,
    PlanningGrid,
    RobotState,
    check_policy_names,
    make_policy,
)
from gmfloc.radio.sim import load_scenario, snr_db
from gmfloc.radio.tempering import Tempering
from gmfloc.studies.checkpoints import claim_manifest, locked
from gmfloc.studies.common import data_seed, filter_seed, markdown_table, study_model
from gmfloc.studies.montecarlo import default_workers, run_study
from gmfloc.studies.radio import scenario_checkpoint_dir

__all__ = [
    "DEFAULT_POLICIES",
    "DEFAULT_SETTINGS",
    "POLICY_METRICS",
    "SEARCH_MANIFEST",
    "SEARCH_MODEL_DEFAULTS",
    "RadioSensor",
    "closed_loop",
    "format_table",
    "run_search_study",
    "search_model",
    "search_run",
    "summarize_policy",
]

#: the CLI's default policies
DEFAULT_POLICIES = ("info", "greedy", "explore")

#: the keys of each ``report["scenarios"][s]["policies"][p]`` the issue names, first
POLICY_METRICS = (
    "success_rate",
    "median_time_to_find_s",
    "p90_time_to_find_s",
    "final_error_m",
    "path_length_m",
    "decision_time_ms",
    "decision_time_p95_ms",
    "false_find_rate",
)

#: the closed loop's settings (units in the names) and their defaults
DEFAULT_SETTINGS: dict[str, float] = {
    "speed_mps": 1.0,
    "max_time_s": 600.0,
    "found_area_m2": 4.0,
    "hold_s": 10.0,
    "replan_s": 5.0,
    "found_radius_m": 3.0,
}

#: the filter model's defaults for a search, under the user's ``--model``: the paper's
#: random walk ``Q = 0.5`` m² per step puts a floor of ``π χ²₂(0.95) · 0.5 ≈ 9.4`` m² under
#: the 95 % region, above the 4 m² stop threshold; a search uses ``q_var = 0.05`` m²
SEARCH_MODEL_DEFAULTS: dict[str, float] = {"q_var": 0.05}

#: the study's manifest in a checkpoint directory
SEARCH_MANIFEST = "search.json"
_FORMAT = "gmfloc-radio-search/1"
_FRAME_EVERY_S = 10.0


class RadioSensor:
    """The simulator's SNR of one source, read one position at a time (module docstring).

    ``scenario`` a :class:`~gmfloc.radio.sim.Scenario`, ``source_xy`` (2,) m, ``rng`` the
    sensor's generator. :meth:`read` ``(true_xy, travelled_m)`` returns the whole-dB reading
    (NaN: below the noise floor) and :meth:`pose` the reported position."""

    def __init__(self, scenario: Any, source_xy: Any, rng: np.random.Generator) -> None:
        self.sc, self.rng = scenario, rng
        self.src = np.asarray(source_xy, dtype=float)
        self.params = scenario.propagation
        self._no_shadow = dataclasses.replace(self.params, shadowing_db=0.0)
        self._x: float | None = None
        self._s = 0.0

    def read(self, true_xy: NDArray, travelled_m: float) -> float:
        p = self.params
        _, clean, _ = snr_db(self.sc.floorplan, self.src, np.asarray(true_xy, float)[None, :2],
                             [0.0], self.rng, self._no_shadow,
                             height_m=self.sc.receiver_height_m or 0.0)
        e = float(self.rng.standard_normal())
        if p.shadowing_db == 0:
            x = 0.0
        elif self._x is None or p.shadowing_corr_m <= 0:
            x = p.shadowing_db * e
        else:
            rho = math.exp(-max(travelled_m - self._s, 0.0) / p.shadowing_corr_m)
            x = rho * self._x + p.shadowing_db * math.sqrt(1.0 - rho * rho) * e
        self._x, self._s = x, float(travelled_m)
        reading = float(np.rint(clean[0] - x))
        return math.nan if reading < p.noise_floor_db else reading

    def pose(self, true_xy: NDArray) -> NDArray:
        return np.asarray(true_xy, float)[:2] + self.rng.normal(0.0, self.sc.pose_noise_m, 2)


def search_model(model_params: Mapping[str, Any] | None = None, floorplan: Any = None
                 ) -> RadioSNR:
    """The filters' model of a search: :data:`SEARCH_MODEL_DEFAULTS` under
    ``model_params`` (:func:`gmfloc.studies.common.study_model`: ``"walls": true`` makes it
    the map-aware model on the scenario's ``floorplan`` — the robots plan on the map, and
    their filters read it too)."""
    return study_model(model_params, floorplan, SEARCH_MODEL_DEFAULTS)


def _settings(settings: Mapping[str, float] | None) -> dict[str, float]:
    out = dict(DEFAULT_SETTINGS)
    for k, v in (settings or {}).items():
        if k not in DEFAULT_SETTINGS:
            raise GmflocError(f"search setting {k!r}: unknown (known: "
                              f"{', '.join(DEFAULT_SETTINGS)})")
        if isinstance(v, bool) or not isinstance(v, int | float) or not (
                math.isfinite(v) and v > 0):
            raise GmflocError(f"search setting {k}: expected a positive number, got {v!r}")
        out[k] = float(v)
    return out


def closed_loop(
    scenario: Any,
    policy: str,
    seed_seq: np.random.SeedSequence,
    n_particles: int = 3000,
    filter_name: str = "gmf",
    options: Mapping[str, Any] | None = None,
    model: RadioSNR | None = None,
    settings: Mapping[str, float] | None = None,
    policy_options: Mapping[str, float] | None = None,
    capture: bool = False,
    grid: PlanningGrid | None = None,
    n_robots: int | None = None,
    fuse: bool = False,
) -> dict[str, Any]:
    """One closed-loop search (module docstring) of ``policy`` on ``scenario``.

    Returns ``{"end_s", "sources": {sid: {"robot", "found_s" (None: not found),
    "estimate" [x, y], "error_m", "area_m2"}}, "robots": {rid: {"path_length_m",
    "steps"}}, "decision_ms" [per robot decision]}``; with ``capture`` also ``"capture"``:
    the true tracks, the belief of every robot at its stop and the first robot's belief
    frames (every 10 s) for the figures. ``n_robots``: the scenario's first ``n_robots``
    robots only (default: all). ``fuse``: every robot reads every source and each source
    has one belief from all their readings (module docstring)."""
    sc = load_scenario(scenario)
    cfg = _settings(settings)
    model = model if model is not None else search_model()
    team = _team(sc, n_robots)
    grid = grid if grid is not None else PlanningGrid(sc.floorplan, sc.grid_resolution_m,
                                                      sc.clearance_m)
    pol = make_policy(policy, grid, model, np.random.default_rng(
        filter_seed(seed_seq, f"policy/{policy}")), cfg["speed_mps"], sc.rate_hz,
        **dict(policy_options or {}))
    periodic = policy != "explore"
    dseed = data_seed(seed_seq)
    own = {rid: sc.assignment[rid] for rid in team}
    srcs = list(sc.sources) if fuse else list(dict.fromkeys(own.values()))
    hears = {rid: srcs if fuse else [own[rid]] for rid in team}
    first_of = {sid: next((r for r in team if own[r] == sid), team[0]) for sid in srcs}
    joints = {sid: _source_filter(sc, model, filter_name, n_particles, options, np.random.
                                  default_rng(filter_seed(seed_seq, f"{first_of[sid]}/filter")),
                                  sc.robots[first_of[sid]]) for sid in srcs}
    rules = {sid: FoundRule(cfg["found_area_m2"], cfg["hold_s"]) for sid in srcs}
    finder: dict[str, str] = {}
    bots: dict[str, dict[str, Any]] = {}
    for rid in team:
        bots[rid] = {
            "mover": Mover(sc.robots[rid]), "serves": own[rid], "sensors": {
                sid: RadioSensor(sc, sc.sources[sid], np.random.default_rng(filter_seed(
                    dseed, f"sensor/{rid}" if sid == own[rid] else f"sensor/{rid}/{sid}")))
                for sid in hears[rid]},
            "planned_at": -math.inf, "done": False, "track": [], "xy": None, "steps": 0,
        }
    step_m = cfg["speed_mps"] / sc.rate_hz
    K = round(cfg["max_time_s"] * sc.rate_hz)
    decision_ms: list[float] = []
    frames: list[dict[str, Any]] = []
    stop_beliefs: dict[str, Any] = {}
    first = team[0]
    end_s = 0.0
    for k in range(K + 1):
        t = k / sc.rate_hz
        active = [rid for rid, b in bots.items() if not b["done"]]
        if not active:
            break
        end_s = t
        for rid in active:  # move, read every source it hears
            b = bots[rid]
            true = b["mover"].advance(step_m) if k else b["mover"].xy.copy()
            b["xy"] = b["sensors"][own[rid]].pose(true)
            for sid, sensor in b["sensors"].items():
                z = sensor.read(true, b["mover"].travelled_m)
                joints[sid].push(Reading(t, rid, b["xy"], None if math.isnan(z) else z))
            b["steps"] += 1
            if capture:
                b["track"].append(true)
        for sid in srcs:  # one fused step per source and time
            for st in joints[sid].advance(t):
                if sid not in finder and rules[sid].update(t, st.cov):
                    finder[sid] = next((r for r in active if bots[r]["serves"] == sid),
                                       first_of[sid])
        for rid in active:  # a robot whose source is found moves on to the next unfound
            b = bots[rid]
            if b["serves"] in finder:
                if capture and rid not in stop_beliefs:
                    stop_beliefs[rid] = joints[b["serves"]].guard.filt.belief.copy()
                todo = [sid for sid in hears[rid] if sid not in finder]
                if todo:
                    b["serves"], b["planned_at"] = todo[0], -math.inf
                else:
                    b["done"] = True
            if capture and rid == first and (t % _FRAME_EVERY_S < 1e-9 or b["done"]):
                sid = own[rid]
                frames.append({"time": t, "robot_xy": np.asarray(b["track"][-1]).copy(),
                               "track": np.array(b["track"]),
                               "source": np.asarray(sc.sources[sid], float),
                               "belief": joints[sid].guard.filt.belief.copy()})
        due = [rid for rid in active if not bots[rid]["done"] and (
            bots[rid]["mover"].done or (periodic and t - bots[rid]["planned_at"]
                                        >= cfg["replan_s"] - 1e-9))]
        if not due:
            continue
        states = [RobotState(rid, bots[rid]["xy"], bots[rid]["serves"],
                             joints[bots[rid]["serves"]].guard.tempering) for rid in due]
        beliefs = {b.belief: joints[b.belief].guard.filt.belief for b in states}
        t0 = time.perf_counter()
        decisions = pol.decide(beliefs, states)
        dt = (time.perf_counter() - t0) * 1e3 / len(due)
        decision_ms += [dt] * len(due)
        for rid in due:
            path = np.array(decisions[rid].path, dtype=float)
            path[0] = bots[rid]["mover"].xy
            bots[rid]["mover"].follow(path)
            bots[rid]["planned_at"] = t
    sources: dict[str, Any] = {}
    for sid in srcs:
        last = joints[sid].last
        mean = np.asarray(last.mean if last is not None else sc.prior_mean(), float)[:2]
        truth = np.asarray(sc.sources[sid], float)
        sources[sid] = {
            "robot": finder.get(sid, first_of[sid]), "found_s": rules[sid].found_at,
            "estimate": mean.tolist(), "error_m": float(np.hypot(*(mean - truth))),
            "area_m2": float(rules[sid].area),
        }
    robots = {rid: {"path_length_m": float(b["mover"].travelled_m), "steps": b["steps"]}
              for rid, b in bots.items()}
    out: dict[str, Any] = {"end_s": end_s, "sources": sources, "robots": robots,
                           "decision_ms": decision_ms}
    if capture:
        out["capture"] = {
            "tracks": {rid: np.array(b["track"]) for rid, b in bots.items()},
            "stop_beliefs": {rid: stop_beliefs.get(
                rid, joints[own[rid]].guard.filt.belief.copy()) for rid in bots},
            "frames": frames, "first_robot": first,
        }
    return out


def _source_filter(sc: Any, model: RadioSNR, filter_name: str, n_particles: int,
                   options: Mapping[str, Any] | None, rng: np.random.Generator,
                   start: Any) -> JointFilter:
    """One source's filter of a closed loop: the scenario's prior and area, recovery and
    tempering (as the :class:`~gmfloc.radio.tracking.Tracker`'s), fed through a
    :class:`~gmfloc.radio.fusion.JointFilter` (a step per time stamp, no latency)."""
    opts = validate_setup([filter_name], n_particles, {filter_name: dict(options or {})},
                          model)[filter_name]
    filt = make_filter(filter_name, model, n_particles=int(n_particles), rng=rng, **opts)
    joint = JointFilter(Guard(filt, sc.floorplan.area, Recovery(), Tempering()))
    joint.start((sc.prior_mean(), sc.prior_cov()), np.asarray(start, float))
    return joint


def _team(sc: Any, n_robots: int | None) -> list[str]:
    """The ids of the scenario's first ``n_robots`` robots (all for ``None``)."""
    ids = list(sc.robots)
    if n_robots is None:
        return ids
    if isinstance(n_robots, bool) or not isinstance(n_robots, int) or not (
            1 <= n_robots <= len(ids)):
        raise GmflocError(f"robots: expected 1 to {len(ids)} (the scenario {sc.name!r} has "
                          f"{len(ids)} robots), got {n_robots!r}")
    return ids[:n_robots]


def search_run(
    run_index: int,
    seed_seq: np.random.SeedSequence,
    scenario: str,
    policies: Sequence[str],
    n_particles: int,
    filter_name: str = "gmf",
    options: Mapping[str, Any] | None = None,
    model_params: Mapping[str, Any] | None = None,
    settings: Mapping[str, float] | None = None,
    capture: bool | None = None,
    n_robots: int | None = None,
    fuse: bool = False,
) -> dict[str, Any]:
    """One run of the study: :func:`closed_loop` of every policy on ``scenario`` with the
    run's seed; ``{"run", "policies": {p: closed_loop(...)}}`` (run 0, or ``capture``, with
    the figures' capture)."""
    sc = load_scenario(scenario)
    grid = PlanningGrid(sc.floorplan, sc.grid_resolution_m, sc.clearance_m)
    model = search_model(model_params, sc.floorplan)
    capture = run_index == 0 if capture is None else capture
    return {"run": int(run_index), "policies": {
        p: closed_loop(sc, p, seed_seq, n_particles, filter_name, options, model, settings,
                       capture=capture, grid=grid, n_robots=n_robots, fuse=fuse)
        for p in policies}}


def _quantile(x: NDArray, q: float) -> float | None:
    """The ``q`` quantile (lower, no interpolation across ``inf``); ``None`` if ``inf``."""
    if x.size == 0:
        return None
    v = float(np.quantile(x, q, method="inverted_cdf"))
    return v if math.isfinite(v) else None


def summarize_policy(runs: Sequence[Mapping[str, Any]], scenario: Any,
                     settings: Mapping[str, float] | None = None) -> dict[str, Any]:
    """The metrics (:data:`POLICY_METRICS`, module docstring) of one policy's closed loops
    ``runs`` on ``scenario``."""
    cfg = _settings(settings)
    sc = load_scenario(scenario)
    times, errors, false_finds, successes = [], [], 0, 0
    for r in runs:
        ok_all = True
        for sid, s in r["sources"].items():
            truth = np.asarray(sc.sources[sid], float)
            err = float(np.hypot(*(np.asarray(s["estimate"], float) - truth)))
            errors.append(err)
            found = s["found_s"] is not None and s["found_s"] <= cfg["max_time_s"]
            good = found and err <= cfg["found_radius_m"]
            false_finds += int(found and not good)
            ok_all &= good
            times.append(s["found_s"] if good else math.inf)
        successes += int(ok_all)
    dec = np.concatenate([np.asarray(r["decision_ms"], float) for r in runs]) if runs else []
    tt = np.asarray(times, float)
    paths = [v["path_length_m"] for r in runs for v in r["robots"].values()]
    n_src = max(len(times), 1)
    return {
        "success_rate": successes / max(len(runs), 1),
        "median_time_to_find_s": _quantile(tt, 0.5),
        "p90_time_to_find_s": _quantile(tt, 0.9),
        "final_error_m": float(np.median(errors)) if errors else None,
        "path_length_m": float(np.mean(paths)) if paths else None,
        "decision_time_ms": float(np.mean(dec)) if len(dec) else None,
        "decision_time_p95_ms": float(np.percentile(dec, 95)) if len(dec) else None,
        "false_find_rate": false_finds / n_src,
        "n_decisions": len(dec),
        "times_to_find_s": [None if not math.isfinite(v) else v for v in times],
        "errors_m": errors,
    }


def run_search_study(
    scenarios: Sequence[str],
    policies: Sequence[str] = DEFAULT_POLICIES,
    n_particles: int = 3000,
    n_runs: int = 20,
    seed: int = 1,
    filter_name: str = "gmf",
    workers: int | None = None,
    scheduler: str | None = None,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    model_params: Mapping[str, Any] | None = None,
    settings: Mapping[str, float] | None = None,
    n_robots: int | None = None,
    fuse: bool = False,
    progress: bool = True,
    checkpoint_dir: str | Path | None = None,
    checkpoint_meta: Any = None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Run the search study (module docstring) on the Monte Carlo harness.

    Returns ``(report, captures)``: ``report = {"config", "scenarios": {s: {"policies":
    {p: metrics}, "n_runs_ok"}}, "failed_runs"}`` and run 0's capture per scenario.
    ``checkpoint_dir``: the finished runs are written there (``DIR/<scenario>/``, the
    study's settings in ``DIR/search.json``) and a second call with the same arguments
    loads them. Bad input raises :class:`GmflocError` before any run."""
    scenarios = list(scenarios)
    if not scenarios:
        raise GmflocError("scenario: expected at least one scenario")
    loaded = {s: load_scenario(s) for s in scenarios}
    policies = check_policy_names(list(policies))
    check_positive_int("runs", n_runs)
    cfg = _settings(settings)
    for sc in loaded.values():
        _team(sc, n_robots)
    models = {s: search_model(model_params, loaded[s].floorplan) for s in scenarios}
    model = models[scenarios[0]]
    resolved = validate_setup([filter_name], n_particles, options, model)
    config = {
        "benchmark": "search", "scenarios": scenarios, "policies": policies,
        "filter": filter_name, "particles": int(n_particles), "runs": int(n_runs),
        "seed": int(seed), "options": {k: dict(v) for k, v in resolved.items()},
        "model_params": dict(model_params or {}), "settings": cfg, "robots": n_robots,
        "fuse": bool(fuse), "gmfloc_version": gmfloc.__version__,
    }
    if checkpoint_dir is not None:
        with locked(checkpoint_dir):
            claim_manifest(Path(checkpoint_dir) / SEARCH_MANIFEST,
                           {"format": _FORMAT, "config": config, "meta": checkpoint_meta},
                           ("format", "config"))
    report: dict[str, Any] = {"scenarios": {}, "failed_runs": []}
    captures: dict[str, Any] = {}
    t_start = time.perf_counter()
    backend = None
    for j, s in enumerate(scenarios):
        run_fn = functools.partial(
            search_run, scenario=s, policies=tuple(policies), n_particles=int(n_particles),
            filter_name=filter_name, options=resolved[filter_name],
            model_params=dict(model_params or {}), settings=cfg, n_robots=n_robots,
            fuse=bool(fuse))
        study = run_study(
            run_fn, n_runs, seed, workers=workers if workers is not None else default_workers(),
            scheduler=scheduler, progress=progress, desc=f"search {s} runs",
            checkpoint_dir=(None if checkpoint_dir is None
                            else scenario_checkpoint_dir(checkpoint_dir, scenarios, j)),
            fingerprint={**config, "scenario": s, "scenario_spec": loaded[s].to_dict(),
                         "model": models[s].to_dict()},
        )
        backend = study.backend
        report["failed_runs"] += [{"scenario": s, **f} for f in study.failures]
        ok = [r for _, r in study.ok]
        if not ok:
            raise GmflocError(f"scenario {s}: all {len(study.failures)} runs failed; first: "
                              f"{study.failures[0]['error'] if study.failures else '?'}")
        report["scenarios"][s] = {
            "name": loaded[s].name, "n_runs_ok": len(ok),
            "policies": {p: summarize_policy([r["policies"][p] for r in ok], loaded[s], cfg)
                         for p in policies},
        }
        for r in ok:
            if any("capture" in v for v in r["policies"].values()):
                captures[s] = {p: v["capture"] for p, v in r["policies"].items()
                               if "capture" in v}
    report["config"] = {
        **config, "workers": workers, "backend": backend, "scheduler": scheduler,
        "model": model.to_dict(), "study_wall_s": time.perf_counter() - t_start,
        "python_version": platform.python_version(), "numpy_version": np.__version__,
        "platform": platform.platform(), "command": None,
    }
    report = {"config": report.pop("config"), **report}
    return report, captures


def format_table(report: Mapping[str, Any]) -> str:
    """One markdown table per scenario: the policies' metrics."""
    def f(v: Any, fmt: str) -> str:
        return "–" if v is None else format(v, fmt)

    out = []
    for s, sc in report["scenarios"].items():
        rows = [["policy", "success", "median find (s)", "p90 find (s)", "error at stop (m)",
                 "path (m)", "decision (ms)"]]
        for p, m in sc["policies"].items():
            rows.append([p, f"{100 * m['success_rate']:.0f} %",
                         f(m["median_time_to_find_s"], ".0f"), f(m["p90_time_to_find_s"], ".0f"),
                         f(m["final_error_m"], ".2f"), f(m["path_length_m"], ".0f"),
                         f(m["decision_time_ms"], ".1f")])
        out += [f"scenario {s}: {sc['n_runs_ok']} runs", markdown_table(rows), ""]
    return "\n".join(out).rstrip()
