"""The radio study with several robots per source: joint and decentralised fusion.

``gmfloc radio bench --fusion MODE`` (:func:`gmfloc.studies.radio.run_radio_bench`) runs
one of :data:`FUSION_MODES` on simulated runs in which every robot reads every source
(:func:`gmfloc.radio.sim.simulate` with ``every_source=True``; the assigned pairs' rows
are the same as in the paper's runs, so the modes compare on the same data):

- ``independent`` — the paper: robot ``r`` localises its assigned source alone
  (:func:`gmfloc.studies.radio.radio_run`); one (run, robot) pair per robot;
- ``joint`` — one filter per source fed by every robot's readings of it
  (:func:`gmfloc.radio.fusion.localize_joint`); one (run, source) pair per source;
- ``decentralised`` — every robot runs the joint filter of every source on what it
  has received (:func:`gmfloc.radio.fusion.fuse_arrivals`): its own rows at once, the
  others' over a :class:`gmfloc.radio.sim.link.Link` (``link_drop`` loss probability,
  delays ``U(0, link_delay)`` s), with a latency window of ``link_delay`` s (so that no
  delivered reading is late); its error is read at its own rows' times. One
  (run, robot/source) pair per robot and source.

The joint filter of source ``s`` and every robot's filter of ``s`` draw from the same
seed (``joint/<s>/<filter>``), so with a perfect link they hold the joint belief. Each
pair's result has the keys of :func:`gmfloc.studies.radio.radio_run`'s robots (error
per step, iteration times, mixtures, ring statistics) plus ``source_id``, ``late`` and
``readings`` (readings applied per step).

:func:`step_cost` measures one step's wall time against the number of readings in it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from gmfloc.errors import GmflocError
from gmfloc.filters import make_filter
from gmfloc.models.radio import RadioSNR
from gmfloc.radio.fusion import JointFilter, Reading, fuse_arrivals, localize_joint
from gmfloc.radio.guard import Guard
from gmfloc.studies.common import data_seed, filter_seed, nees_coverage, study_model

__all__ = ["FUSION_MODES", "check_fusion", "fusion_run", "step_cost"]

#: the values of ``--fusion``
FUSION_MODES = ("independent", "joint", "decentralised")


def check_fusion(fusion: str, link_drop: float, link_delay: float) -> None:
    """A :class:`GmflocError` for an unknown mode or a link that is not one."""
    from gmfloc.radio.sim.link import Link

    if fusion not in FUSION_MODES:
        raise GmflocError(f"fusion: expected one of {', '.join(FUSION_MODES)}, got {fusion!r}")
    Link(link_drop, link_delay)


def fusion_run(
    run_index: int,
    seed_seq: np.random.SeedSequence,
    scenario: str,
    filters: Sequence[str],
    n_particles: int,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    model_params: Mapping[str, Any] | None = None,
    fusion: str = "joint",
    link_drop: float = 0.0,
    link_delay: float = 0.0,
    ring: Callable[..., dict[str, float]] | None = None,
    ring_step: int = 10,
) -> dict[str, Any]:
    """One run of the ``joint`` or ``decentralised`` study (module docstring): ``{"run",
    "robots": {pair: {"source", "source_id", "los_frac", "missing_frac", "steps",
    "filters": {f: {"ring", "error", "iter_s", "n_components", "final", "late",
    "readings"}}}}}`` — ``pair`` a source id (joint) or ``robot/source``; ``ring(belief,
    robot_xy, rng)`` the ring statistics of the belief at step ``ring_step``
    (:func:`gmfloc.studies.radio.ring_statistics`; ``None``: NaN)."""
    from gmfloc.radio.sim import load_scenario, simulate
    from gmfloc.radio.sim.link import Link
    check_fusion(fusion, link_drop, link_delay)
    if fusion == "independent":
        raise GmflocError("fusion_run: the independent mode is radio_run")
    link = Link(link_drop, link_delay)
    sc = load_scenario(scenario)
    sim = simulate(sc, np.random.default_rng(data_seed(seed_seq)), every_source=True)
    log = sim.log
    prior = (sc.prior_mean(), sc.prior_cov())
    model = study_model(model_params, sc.floorplan)
    options = options or {}
    pairs: dict[str, Any] = {}
    for sid in log.source_ids():
        tracks = log.tracks_of(sid)
        sel = log.source == sid
        common = {"source": log.source_xy(sid).tolist(), "source_id": sid,
                  "los_frac": float(np.mean(sim.los[sel])),
                  "missing_frac": float(np.mean(~np.isfinite(log.snr[sel])))}
        receivers = [None] if fusion == "joint" else [tr.robot for tr in tracks]
        for me in receivers:
            per: dict[str, Any] = {}
            for name in filters:
                rng = np.random.default_rng(filter_seed(seed_seq, f"joint/{sid}/{name}"))
                if me is None:
                    res = localize_joint(tracks, name, n_particles, rng, prior, model,
                                         options.get(name, {}), capture_steps=[ring_step])
                    steps, error = res, res["error"]
                    belief = res["beliefs"].get(ring_step)
                else:
                    arrivals = [
                        tr.t if tr.robot == me else link.arrivals(tr.t, np.random.default_rng(
                            filter_seed(seed_seq, f"link/{me}/{tr.robot}/{sid}")))
                        for tr in tracks]
                    own = next(tr for tr in tracks if tr.robot == me)
                    res = fuse_arrivals(tracks, arrivals, own.t, name, n_particles, rng, prior,
                                        model, options.get(name, {}), latency_s=link_delay,
                                        capture=[ring_step])
                    steps, error = res["steps"], res["error"]
                    belief = res["beliefs"].get(ring_step)
                stats = ({"circular_variance": float("nan"), "radial_cv": float("nan")}
                         if belief is None or ring is None else
                         ring(belief, tracks[0].xy[min(len(tracks[0]), ring_step) - 1],
                              np.random.default_rng(filter_seed(
                                  seed_seq, f"joint/{sid}/{name}/{me}/ring"))))
                per[name] = {
                    "ring": stats,
                    "error": error,
                    "iter_s": steps["iter_s"][steps["measured"]],
                    "n_components": steps["n_components"],
                    "final": res["mean"][-1].tolist(),
                    "late": int(res["late"]),
                    "readings": steps["readings"],
                }
                truth = tracks[0].source_xy
                if truth is not None:  # the covariance against the error
                    per[name]["mean_nees"], per[name]["coverage95"] = nees_coverage(
                        res["mean"], res["cov"], truth)
            pairs[sid if me is None else f"{me}/{sid}"] = {
                **common, "steps": len(error), "filters": per}
    return {"run": int(run_index), "robots": pairs}


def step_cost(
    filter_name: str,
    n_particles: int,
    readings: Sequence[int] = (1, 2, 4, 8),
    n_steps: int = 30,
    seed: int = 1,
    options: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Time (s) of one joint step (one prediction, ``m`` sequential updates) for each
    ``m`` in ``readings``: the median over ``n_steps`` steps of readings from ``m``
    robots on a circle of 10 m around a source at the origin (tempering and recovery off,
    so every reading is applied). The time is the process's CPU time
    (``time.process_time``), which a machine shared with other work does not inflate as
    it does the wall time. Returns ``{"readings": [m…], "step_s": [s…],
    "per_reading_s", "fixed_s"}`` — the least-squares line ``step_s ≈ fixed_s +
    per_reading_s · m``."""
    from gmfloc.radio.localize import DEFAULT_OPTIONS

    model = RadioSNR()
    opts = {**DEFAULT_OPTIONS.get(filter_name, {}), **dict(options or {})}
    out = []
    for m in readings:
        filt = make_filter(filter_name, model, n_particles=int(n_particles),
                           rng=np.random.default_rng(seed), **opts)
        joint = JointFilter(Guard(filt, np.array([-60.0, -60.0, 60.0, 60.0])))
        joint.start((np.zeros(2), 400.0 * np.eye(2)), np.zeros(2))
        angles = 2 * np.pi * np.arange(m) / m
        pos = 10.0 * np.column_stack([np.cos(angles), np.sin(angles)])
        secs = []
        for k in range(n_steps):
            for i in range(m):
                joint.push(Reading(float(k), f"r{i}", pos[i], 40.0))
            t0 = time.process_time()
            joint.advance(float(k))
            secs.append(time.process_time() - t0)
        out.append(float(np.median(secs[1:])))
    A = np.column_stack([np.ones(len(readings)), np.asarray(readings, float)])
    (fixed, slope), *_ = np.linalg.lstsq(A, np.asarray(out), rcond=None)
    return {"filter": filter_name, "particles": int(n_particles),
            "readings": [int(m) for m in readings], "step_s": out,
            "per_reading_s": float(slope), "fixed_s": float(fixed)}
