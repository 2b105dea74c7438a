"""Localising the sources of real public data sets, honestly (nothing fitted on the test source).

For every source ``s`` of a data set (:mod:`gmfloc.radio.datasets`) and every test
run in which it is heard (all runs, except where the data set names its own
test run: :data:`TEST_RUNS` — Kolakowski's ``test_robot``; its ``calibration``
run, the robot parked at survey points for 2.7 h, is calibration data), each
filter localises ``s`` from the moving platform's track alone, as
:func:`gmfloc.radio.localize.localize_track` does on simulated logs. What the
filters may know about ``s``'s radio is set by the
*protocol*:

- ``"loo"`` (leave-one-out, default): the radio model is calibrated
  (:func:`gmfloc.radio.calibrate.calibrate_log`: path-loss lines per branch by EM,
  ``d_th``, the adaptive noise levels) on the readings of the **other**
  sources of the data set, every run, and tested on ``s``. Nothing measured
  of ``s`` itself is used.
- ``"generic"``: no calibration at all. The model is
  :data:`gmfloc.radio.calibrate.GENERIC_MODEL` (one log-distance line of slope
  ``−25 dB/decade``, a textbook path-loss exponent of 2.5, constant noise
  ``R = 36 dB²``) and the unknown reference power and slope are estimated online
  (:func:`gmfloc.radio.calibrate.unknown_radio`, state ``(x, y, a, b)``): requires
  ``estimate_offset=True``.

``estimate_offset=True`` augments every filter's state with the SNR offset
``b`` (:class:`gmfloc.models.offset.WithOffset`), a slowly varying shift of
``p2``: ``b ~ N(0, σ_b²)`` under ``loo`` — the model then calibrated on the other
sources' readings each shifted by its own intercept
(``calibrate_log(per_source_offset=True)``), ``σ_b`` the spread of those
intercepts (≥ 3 dB); under
``generic``, ``b`` starts at the first readings' intercept (their median) for a source at
the prior's 1σ distance, ``σ_b = 10 dB``
(:func:`gmfloc.radio.calibrate.unknown_radio_prior`), the slope change ``a ~ N(0, 0.3²)``.

Every run's model has the paper's random walk per second, ``q_var = 0.5 m²/s ·
Δt`` with ``Δt`` the run's median time step (logs are not all at 1 Hz).

Prior (no truth used): ``N(c, σ² I)`` with ``c`` the centre of the run's
track bounding box and ``σ`` half its diagonal (≥ 2 m): the source is
somewhere around the area the platform covers.

References reported beside the filters, on the same steps
(:mod:`gmfloc.radio.baselines`):

- ``baseline-strongest``: at each step the platform position of the strongest
  reading so far (the prior mean before the first reading);
- ``batch-ls``: an oracle-ish reference, **not** an online estimator — one
  nonlinear least-squares fit of the source position and its own path-loss
  line ``z = p1 log10 ‖s − p‖ + p2`` to *all* readings of ``s`` in *all* runs
  (a grid search, then Gauss–Newton refinement). It sees every reading at once
  and calibrates itself on the test source; its error is a constant per
  source.

Bad input is refused before anything runs (:class:`GmflocError` naming it): a robot
the truth's ``assignment`` does not name, an assigned source without a position
(finite, ``|x|, |y| <= 1e7`` m), a track with a position or reading out of range
(:func:`gmfloc.radio.localize.check_track`), a log or a selection of sources with
no reading at all, and under ``loo`` a source whose other sources have no reading to
calibrate on.

Per source and method: ``mean_error_m`` (the time average of ``‖ŝ_k − s‖``
over the run, averaged over the runs), ``final_error_m`` (the last step's
error, averaged over the runs), and for the filters how honest their uncertainty is
(:func:`nees_coverage`): ``mean_nees``, the time average of the normalised estimation
error squared ``ε_k = e_kᵀ P_k⁻¹ e_k`` (``e_k = ŝ_k − s``, ``P_k`` the filter's position
covariance; 2 on average for a consistent filter), and ``coverage95``, the fraction of
steps whose truth lies inside the 95 % ellipse, ``ε_k ≤ χ²₂(0.95) = 5.991`` (0.95 for a
consistent filter). The references have no covariance: both are ``None``. ``summary``
averages all of those over sources.

``transform(track, truth, rng, params) → Track`` (optional) changes every test track
before it is localised — the stress suite's perturbations (:mod:`gmfloc.studies.stress`);
``area=(xmin, ymin, xmax, ymax)`` bounds the estimates
(:func:`~gmfloc.radio.localize.localize_track`'s ``area``).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gmfloc.errors import GmflocError
from gmfloc.files import finite_or_none
from gmfloc.models.offset import WithOffset
from gmfloc.models.radio import RadioSNR
from gmfloc.radio.baselines import baseline_strongest, batch_ls
from gmfloc.radio.calibrate import (
    GENERIC_MODEL,
    calibrate_log,
    first_readings,
    unknown_radio,
    unknown_radio_prior,
)
from gmfloc.radio.fusion import localize_joint
from gmfloc.radio.localize import (
    MAX_ABS_POSITION_M,
    check_track,
    filter_iterations,
    iteration_times,
    localize_track,
    log_evidence_total,
    track_rng,
    validate_setup,
)
from gmfloc.radio.logs import RadioLog, Track
from gmfloc.radio.tempering import Tempering
from gmfloc.studies.common import CHI2_2_95, nees_coverage
from gmfloc.studies.montecarlo import run_study

__all__ = [
    "CHI2_2_95",
    "FILTER_METHODS",
    "GENERIC_MODEL",
    "METHODS",
    "PROTOCOLS",
    "REFERENCE_METHODS",
    "evaluate_dataset",
    "evaluate_fusion",
    "format_table",
    "nees_coverage",
    "track_prior",
]

FILTER_METHODS = ("gmf", "pf", "pgm-ds", "pgm-du")
REFERENCE_METHODS = ("baseline-strongest", "batch-ls")
METHODS = FILTER_METHODS + REFERENCE_METHODS
PROTOCOLS = ("loo", "generic")

MIN_OFFSET_STD = 3.0
#: the source's random walk per second of the log (m²/s): the paper's Q = 0.5 at 1 Hz
Q_PER_S = 0.5
#: runs that are tested (default: all): a data set's own split into calibration / test
TEST_RUNS: dict[str, tuple[str, ...]] = {"kolakowski-ble-flat": ("test_robot",)}
#: prior std floor (m)
MIN_PRIOR_STD = 2.0
#: the per-step figures averaged over runs and sources
STEP_KEYS = ("mean_error_m", "final_error_m", "coverage95", "mean_nees")


# --- priors ----------------------------------------------------------------------
def track_prior(track: Track) -> tuple[NDArray, NDArray]:
    """``N(c, σ² I)``: ``c`` the centre of the track's bounding box, ``σ`` half its
    diagonal (≥ :data:`MIN_PRIOR_STD` m). Uses the platform positions only."""
    lo, hi = track.xy.min(axis=0), track.xy.max(axis=0)
    sigma = max(0.5 * float(np.hypot(*(hi - lo))), MIN_PRIOR_STD)
    return 0.5 * (lo + hi), sigma**2 * np.eye(2)


# --- the protocols -----------------------------------------------------------------
def _source_log(log: RadioLog, robots: Sequence[str]) -> RadioLog:
    """The rows of ``robots`` (one data set's tracks of some sources), truth, receiver
    heights and source column kept."""
    sel = np.isin(log.robot, list(robots))
    return RadioLog(log.t[sel], log.robot[sel], log.xy[sel], log.snr[sel], log.meta,
                    z=None if log.z is None else log.z[sel],
                    source=None if log.source is None else log.source[sel])


def _model_for(
    log: RadioLog, robots_by_source: Mapping[str, list[str]], source: str, protocol: str,
    estimate_offset: bool, source_height: float = 0.0,
) -> tuple[dict[str, float], dict[str, Any]]:
    """The model the filters get for ``source`` and what it was made of (JSON-able); a
    log with receiver heights is modelled (and calibrated) with the sources at
    ``source_height`` (m)."""
    if protocol == "generic":
        params = {**GENERIC_MODEL, "source_height": float(source_height)}
        info: dict[str, Any] = {"protocol": "generic", "model": params}
    else:
        others = {s: r for s, r in robots_by_source.items() if s != source}
        if not others:
            raise GmflocError(f"protocol 'loo': source {source!r} has no other source to "
                              "calibrate on")
        train = [r for rs in others.values() for r in rs]
        if not any(log.track(r).n_readings for r in train):
            raise GmflocError(f"protocol 'loo': the other sources of {source!r} "
                              f"({', '.join(sorted(others))}) have no readings to calibrate on")
        cal = calibrate_log(_source_log(log, train), per_source_offset=estimate_offset,
                            source_height=source_height)
        params = {**cal["model"], "source_height": float(source_height)}
        info = {"protocol": "loo", "calibrated_on": sorted(others), **cal, "model": params}
        if estimate_offset:
            info["offset_std_db"] = max(cal["calibration"]["offset_std_db"], MIN_OFFSET_STD)
    return params, info


def _track_model(
    params: Mapping[str, float], track: Track, estimate_offset: bool, slope: bool = False
) -> RadioSNR | WithOffset:
    """The model of one run: ``params`` with the random walk scaled to the run's median
    time step, ``q_var = Q_PER_S · Δt`` (the paper's ``Q = 0.5`` m² at 1 Hz); the offset
    in the state with ``estimate_offset``, the slope as well with ``slope`` (the generic
    protocol)."""
    dt = np.diff(track.t)
    step = float(np.median(dt[dt > 0])) if np.any(dt > 0) else 1.0
    base = RadioSNR(**{**params, "q_var": Q_PER_S * step})
    if not estimate_offset:
        return base
    return unknown_radio(base) if slope else WithOffset(base)


def _prior(track: Track, model: RadioSNR | WithOffset, info: Mapping[str, Any]):
    mean, cov = track_prior(track)
    if not isinstance(model, WithOffset):
        return mean, cov
    if info["protocol"] == "generic":  # b from the first readings at the prior's 1σ distance
        return unknown_radio_prior(model, mean, cov, first_readings(track.snr))
    return model.prior(mean, cov, 0.0, info["offset_std_db"])


def _sources_of_robots(log: RadioLog) -> dict[str, list[str]]:
    """``{source: [robot, …]}`` from the truth's ``assignment``, checked: every robot
    assigned, every assigned source with a sensible position, every track in range."""
    assignment = log.meta.get("assignment")
    sources = log.meta.get("sources")
    if not isinstance(assignment, Mapping) or not isinstance(sources, Mapping):
        raise GmflocError("evaluating needs the truth: 'sources' {id: [x, y]} and "
                          "'assignment' {robot: id}")
    by_source: dict[str, list[str]] = {}
    for robot in log.robots():
        if robot not in assignment:
            raise GmflocError(f"truth: robot {robot!r} is not in the assignment "
                              f"(assigned: {sorted(map(str, assignment))})")
        sid = assignment[robot]
        if not isinstance(sid, str) or sid not in sources:
            raise GmflocError(f"truth: robot {robot!r} is assigned to {sid!r}, which is not "
                              f"among the sources {sorted(map(str, sources))}")
        try:
            xy = np.asarray(sources[sid], dtype=float).reshape(-1)
        except (TypeError, ValueError):
            xy = np.array([])
        if not (2 <= xy.size <= 3 and np.all(np.isfinite(xy))
                and np.all(np.abs(xy) <= MAX_ABS_POSITION_M)):
            raise GmflocError(f"truth: source {sid!r}: expected [x, y] with finite |x|, |y| "
                              f"<= {MAX_ABS_POSITION_M:g} m, got {sources[sid]!r}")
        track = log.track(robot)
        if track.n_readings:
            check_track(track)
        by_source.setdefault(sid, []).append(robot)
    if not by_source or not any(log.track(r).n_readings for r in log.robots()):
        raise GmflocError("no readings at all (every snr is empty): nothing to evaluate")
    return by_source


def _errors(est: NDArray, truth: NDArray, cov: NDArray | None = None
            ) -> dict[str, float | None]:
    err = np.linalg.norm(est - truth[None, :2], axis=1)
    out = {"mean_error_m": finite_or_none(float(err.mean())),
           "final_error_m": finite_or_none(float(err[-1])),
           "coverage95": None, "mean_nees": None}
    if cov is not None:
        nees, cover = nees_coverage(est, cov, truth)
        out["coverage95"], out["mean_nees"] = finite_or_none(cover), finite_or_none(nees)
    return out


def _mean(values: Sequence[float | None]) -> float | None:
    v = [x for x in values if x is not None]
    return finite_or_none(float(np.mean(v))) if v else None


def _sum(values: Sequence[float | None]) -> float | None:
    """The total, or ``None`` when a term is missing (a partial total would mislead)."""
    return None if any(x is None for x in values) else finite_or_none(float(np.sum(values)))


@dataclass(frozen=True)
class _EvalSetup:
    """What every source of one :func:`evaluate_dataset` shares (sent to the workers)."""

    log: RadioLog
    by_source: dict[str, list[str]]
    run_of: dict[str, str]
    test_runs: list[str]
    filters: list[str]
    n_particles: int
    seed: int
    protocol: str
    estimate_offset: bool
    opts: dict[str, Any]
    keep_tracks: bool
    area: Sequence[float] | None
    transform: Callable[..., Track] | None
    tempering: dict[str, float]
    source_height: float = 0.0


def _evaluate_source(setup: _EvalSetup, wanted: Sequence[str], index: int,
                     _seed: object = None) -> dict[str, Any]:
    """One source of :func:`evaluate_dataset` (a run of the Monte Carlo harness: its own
    generators come from ``track_rng(seed, robot, filter)``, not from the harness seed, so
    the numbers do not depend on ``workers``)."""
    sid = wanted[index]
    log, filters, seed = setup.log, setup.filters, setup.seed
    params, info = _model_for(log, setup.by_source, sid, setup.protocol, setup.estimate_offset,
                              setup.source_height)
    out_part: dict[str, Any] = {"model": info, "runs": None}
    truth = np.asarray(log.meta["sources"][sid], dtype=float)[:2]
    trks = [log.track(r) for r in setup.by_source[sid] if setup.run_of[r] in setup.test_runs]
    trks = [t for t in trks if t.n_readings > 0]
    if not trks:
        return out_part
    every = [log.track(r) for r in setup.by_source[sid]]  # the batch fit sees all runs
    ok = [np.isfinite(t.snr) for t in every]
    radio = RadioSNR(**params)
    heights = None if any(t.z is None for t in every) else np.concatenate(
        [t.z[o] - radio.source_height for t, o in zip(every, ok, strict=True)])
    bls = batch_ls(np.concatenate([t.xy[o] for t, o in zip(every, ok, strict=True)]),
                   np.concatenate([t.snr[o] for t, o in zip(every, ok, strict=True)]),
                   d_min=radio.d_min, dz=heights)
    batch = {"position": [float(v) for v in bls["position"]], "p1": bls["p1"],
             "p2": bls["p2"], "rms_db": bls["rms_db"],
             "error_m": float(np.linalg.norm(bls["position"] - truth))}
    runs: dict[str, Any] = {}
    iter_times: dict[str, list[float]] = {f: [] for f in filters}
    tracks: dict[str, Any] = {}
    for trk in trks:
        if setup.transform is not None:
            trk = setup.transform(trk, truth, track_rng(seed, trk.robot, "transform"), params)
        model = _track_model(params, trk, setup.estimate_offset,
                             slope=info["protocol"] == "generic")
        prior = _prior(trk, model, info)
        res: dict[str, Any] = {}
        est: dict[str, NDArray] = {}
        for name in filters:
            extra = {} if setup.area is None else {"area": setup.area}  # only when asked
            out = localize_track(trk, name, setup.n_particles, track_rng(seed, trk.robot, name),
                                 prior, model=model, options=setup.opts[name],
                                 tempering=Tempering(**setup.tempering), **extra)
            est[name] = out["mean"]
            res[name] = _errors(out["mean"], truth, out["cov"])
            res[name]["log_evidence"] = finite_or_none(log_evidence_total(out))
            it = filter_iterations(out)  # merged rows take no filter time
            iter_times[name].extend(np.asarray(it, dtype=float).tolist())
            if out["offset"] is not None:
                res[name]["final_offset_db"] = float(out["offset"][-1])
        est["baseline-strongest"] = baseline_strongest(trk, prior[0][:2])
        est["batch-ls"] = np.repeat(bls["position"][None], len(trk), axis=0)
        for name in REFERENCE_METHODS:
            res[name] = _errors(est[name], truth)
        runs[trk.robot] = res
        if setup.keep_tracks:
            tracks[trk.robot] = {"track": trk, "estimates": est, "source": sid}
    out_part.update(
        batch=batch, runs=runs, iter_times=iter_times, tracks=tracks,
        source={m: {k: _mean([r[m][k] for r in runs.values()]) for k in STEP_KEYS}
                for m in [*filters, *REFERENCE_METHODS]})
    for m in filters:  # the source's readings in all its test runs: a sum, not a mean
        out_part["source"][m]["log_evidence"] = _sum([r[m]["log_evidence"]
                                                      for r in runs.values()])
    return out_part


def evaluate_dataset(
    dataset: Any,
    filters: Sequence[str] = FILTER_METHODS,
    n_particles: int = 3000,
    seed: int = 1,
    protocol: str = "loo",
    estimate_offset: bool = False,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    sources: Sequence[str] | None = None,
    runs: Sequence[str] | None = None,
    keep_tracks: bool = False,
    progress: bool | Callable[[str], None] | None = None,
    *,
    area: Sequence[float] | None = None,
    transform: Callable[..., Track] | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    tempering: Mapping[str, float] | None = None,
    source_height: float = 0.0,
) -> dict[str, Any]:
    """Evaluate ``filters`` and the two references on every source of ``dataset`` (a
    :class:`gmfloc.radio.datasets.Dataset`) under ``protocol`` (module docstring).
    ``source_height``: the sources' height (m) for a log with receiver heights (``z``:
    3-D distances in the calibration, the filters and the batch fit).
    ``tempering``: keyword arguments of :class:`gmfloc.radio.tempering.Tempering` for
    every track (e.g. ``{"cell_m": 30.0}``, the shadowing's decorrelation distance;
    ``None``: its defaults), recorded in the report's ``"tempering"``.

    Returns the JSON-able report ``{"dataset", "protocol", "estimate_offset",
    "particles", "seed", "sources": {id: {method: {"mean_error_m", "final_error_m",
    "coverage95", "mean_nees"}}}, "summary": {method: {… the same, "iteration_time_s"
    (median over every iteration with a reading), "iteration_time_iqr_s", "vs_batch_ls"}},
    "runs": {id: {run:
    {method: {...}}}}, "models": {id: {...}}, "batch_ls": {id: {...}}, "elapsed_s",
    ...}``; each filter's entries also hold ``"log_evidence"``, the marginal likelihood
    ``Σ_k log p(z_k | z_{1:k−1})`` (nats) of the readings they cover: a run's, a
    source's test runs' (summed), the whole data set's (summed over sources), ``None``
    where a term is not finite; with ``keep_tracks`` also ``"tracks"`` (estimates per
    step, for figures; not JSON-able).

    The sources are the runs of the Monte Carlo harness
    (:func:`gmfloc.studies.montecarlo.run_study`): ``workers`` local processes (default
    1: this process) or a Dask ``scheduler``; ``progress=True`` a tqdm bar (sources done /
    total, on stderr). The numbers are the same whatever ``workers`` (each filter's
    generator is :func:`~gmfloc.radio.localize.track_rng` of the seed, robot and filter);
    only ``elapsed_s`` and the iteration times differ.
    """
    if protocol not in PROTOCOLS:
        raise GmflocError(f"protocol: expected one of {list(PROTOCOLS)}, got {protocol!r}")
    if isinstance(source_height, bool) or not isinstance(source_height, int | float) or not (
            np.isfinite(source_height) and abs(source_height) <= 1e7):
        raise GmflocError(f"source_height: expected a finite number of metres within ±1e7, "
                          f"got {source_height!r}")
    if protocol == "generic" and not estimate_offset:
        raise GmflocError("protocol 'generic' needs estimate_offset=True (--estimate-offset): "
                          "without calibration the source's power is unknown")
    filters = list(filters)
    opts = validate_setup(filters, n_particles, options, RadioSNR())
    log: RadioLog = dataset.log
    by_source = _sources_of_robots(log)
    wanted = list(by_source) if sources is None else list(sources)
    unknown = sorted(set(wanted) - set(by_source))
    if unknown:
        raise GmflocError(f"sources: unknown {unknown}; the data set has {sorted(by_source)}")
    run_of = log.meta.get("run") or {r: r.partition("/")[0] for r in log.robots()}
    all_runs = list(dict.fromkeys(run_of[r] for r in log.robots()))
    test_runs = list(runs if runs is not None else TEST_RUNS.get(dataset.name, all_runs))
    bad = sorted(set(test_runs) - set(all_runs))
    if bad or not test_runs:
        raise GmflocError(f"runs: unknown {bad or test_runs}; the data set has {all_runs}")
    if not any(log.track(r).n_readings for sid in wanted for r in by_source[sid]
               if run_of[r] in test_runs):
        raise GmflocError(f"no readings at all from the sources {wanted} in the runs "
                          f"{test_runs}: nothing to evaluate")
    temp_kw = dict(tempering or {})
    try:
        Tempering(**temp_kw)  # checked once, before any filter runs
    except TypeError as exc:
        raise GmflocError(f"tempering: {exc}") from None
    t0 = time.perf_counter()
    setup = _EvalSetup(log=log, by_source=by_source, run_of=run_of, test_runs=test_runs,
                       filters=filters, n_particles=int(n_particles), seed=int(seed),
                       protocol=protocol, estimate_offset=bool(estimate_offset), opts=opts,
                       keep_tracks=bool(keep_tracks), area=area, transform=transform,
                       tempering=temp_kw, source_height=float(source_height))
    if callable(progress):  # the former per-source callback: announce each source first
        for sid in wanted:
            progress(sid)
    study = run_study(functools.partial(_evaluate_source, setup, wanted), len(wanted),
                      int(seed), workers=1 if workers is None else workers,
                      scheduler=scheduler, progress=progress is True,
                      desc=f"{getattr(dataset, 'name', 'data set')} sources")
    if study.failures:
        first = study.failures[0]
        raise GmflocError(f"source {wanted[first['run']]!r}: {first['error']}")
    per_source: dict[str, Any] = {}
    per_run: dict[str, Any] = {}
    models: dict[str, Any] = {}
    batch: dict[str, Any] = {}
    iter_times: dict[str, list[float]] = {f: [] for f in filters}
    tracks: dict[str, Any] = {}
    for i, part in study.ok:
        sid = wanted[i]
        models[sid] = part["model"]
        if part["runs"] is None:  # no test track with a reading
            continue
        batch[sid] = part["batch"]
        per_run[sid] = part["runs"]
        per_source[sid] = part["source"]
        for name in filters:
            iter_times[name].extend(part["iter_times"][name])
        tracks.update(part["tracks"])
    summary = {}
    for m in [*filters, *REFERENCE_METHODS]:
        summary[m] = {k: _mean([s[m][k] for s in per_source.values()]) for k in STEP_KEYS}
        if m in filters:  # every test reading of the data set
            summary[m]["log_evidence"] = _sum([s[m]["log_evidence"]
                                               for s in per_source.values()])
        if iter_times.get(m):  # median and IQR: the times are skewed
            summary[m].update(iteration_times(iter_times[m]))
    ref = summary["batch-ls"]["mean_error_m"]
    for m in summary:
        e = summary[m]["mean_error_m"]
        summary[m]["vs_batch_ls"] = None if (e is None or not ref) else finite_or_none(e / ref)
    report: dict[str, Any] = {
        "dataset": dataset.name,
        "protocol": protocol,
        "estimate_offset": bool(estimate_offset),
        "particles": int(n_particles),
        "seed": int(seed),
        "test_runs": test_runs,
        "filters": filters,
        "options": opts,
        "tempering": temp_kw,
        "sources": per_source,
        "summary": summary,
        "runs": per_run,
        "models": models,
        "batch_ls": batch,
        "dropped": dict(getattr(dataset, "dropped", {}) or {}),
        "citation": getattr(dataset, "citation", ""),
        "licence": getattr(dataset, "licence", ""),
        "elapsed_s": time.perf_counter() - t0,
    }
    if keep_tracks:
        report["tracks"] = tracks
    return report


def format_table(report: Mapping[str, Any]) -> str:
    """The per-source and summary table of one report (markdown)."""
    from gmfloc.studies.common import markdown_table

    methods = list(report["summary"])

    def cell(v: float | None) -> str:
        return "–" if v is None else f"{v:.2f}"

    rows = [["source", *methods]]
    for sid, res in report["sources"].items():
        rows.append([sid, *(cell(res[m]["mean_error_m"]) for m in methods)])
    rows.append(["**mean**", *(f"**{cell(report['summary'][m]['mean_error_m'])}**"
                               for m in methods)])
    return markdown_table(rows)


def _from_start(track: Track) -> Track:
    """``track`` with its times counted from its first row (tracks then run side by side)."""
    return Track(track.robot, track.t - track.t[0], track.xy, track.snr, track.source_xy,
                 track.z, track.source)


def evaluate_fusion(
    dataset: Any,
    filters: Sequence[str] = ("gmf", "pf"),
    n_particles: int = 3000,
    seed: int = 1,
    protocol: str = "loo",
    options: Mapping[str, Mapping[str, Any]] | None = None,
    sources: Sequence[str] | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Joint fusion on a real data set: for every source heard along several tracks
    (runs, walkers or tags: the loader's "robots" of the source, every run), each filter
    localises it from each track alone (as :func:`evaluate_dataset`: the model of
    ``protocol`` calibrated without the source, the track's own prior) and from all the
    tracks at once (:func:`gmfloc.radio.fusion.localize_joint`), the tracks laid side by
    side — each one's time counted from its first row, as if the platforms had set off
    together — with the prior of the union of their paths (:func:`track_prior`) and the
    random walk of the first track's time step.

    Returns ``{"dataset", "protocol", "particles", "seed", "sources": {id: {"tracks",
    f: {"single_m": {robot: m}, "best_single_m", "joint_m", "joint_wins"}}}, "summary":
    {f: {"sources", "joint_wins", "mean_joint_m", "mean_best_single_m"}}, "elapsed_s"}``
    — errors are time averages of ``‖ŝ_k − s‖`` over each run's steps (the joint's over
    its steps)."""
    filters = list(filters)
    opts = validate_setup(filters, n_particles, options, RadioSNR())
    log: RadioLog = dataset.log
    by_source = _sources_of_robots(log)
    wanted = [s for s in (sources or by_source) if len(by_source.get(s, ())) > 1]
    if not wanted:
        raise GmflocError("no source of the selection is heard along several tracks")
    t0 = time.perf_counter()
    out: dict[str, Any] = {}
    for sid in wanted:
        if progress:
            progress(sid)
        params, info = _model_for(log, by_source, sid, protocol, False)
        truth = np.asarray(log.meta["sources"][sid], dtype=float)[:2]
        trks = [_from_start(t) for t in (log.track(r) for r in by_source[sid]) if t.n_readings]
        if len(trks) < 2:
            continue
        everyone = Track("all", np.zeros(0), np.concatenate([t.xy for t in trks]), np.zeros(0))
        joint_model = _track_model(params, trks[0], False)
        res: dict[str, Any] = {"tracks": len(trks)}
        for name in filters:
            single = {}
            for trk in trks:
                model = _track_model(params, trk, False)
                r = localize_track(trk, name, n_particles, track_rng(seed, trk.robot, name),
                                   _prior(trk, model, info), model=model, options=opts[name])
                single[trk.robot] = float(np.mean(r["error"]))
            j = localize_joint(trks, name, n_particles, track_rng(seed, "source", sid, name),
                               track_prior(everyone), joint_model, opts[name])
            joint = float(np.mean(np.linalg.norm(j["mean"] - truth[None], axis=1)))
            res[name] = {"single_m": single, "best_single_m": min(single.values()),
                         "joint_m": joint, "joint_wins": joint < min(single.values())}
        out[sid] = res
    summary = {
        name: {"sources": len(out),
               "joint_wins": sum(bool(v[name]["joint_wins"]) for v in out.values()),
               "mean_joint_m": _mean([v[name]["joint_m"] for v in out.values()]),
               "mean_best_single_m": _mean([v[name]["best_single_m"] for v in out.values()])}
        for name in filters}
    return {"dataset": dataset.name, "protocol": protocol, "particles": int(n_particles),
            "seed": int(seed), "sources": out, "summary": summary,
            "elapsed_s": time.perf_counter() - t0}

