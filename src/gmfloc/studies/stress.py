"""The stress suite: every filter on data built to break it, simulated and real.

Eight *variants*, each a way real logs depart from the filters' model
(:data:`VARIANTS`); the data is the simulator's (:func:`gmfloc.radio.sim.simulate`, the
``los`` / ``nlos`` scenarios, robot ``r1`` and its source, seeded) and, for the variants
that are transformations of any log (1, 2, 3, 6, 8), also the three shared real data
sets (:mod:`gmfloc.radio.datasets`, one source per data set, its first test run,
evaluated as :func:`gmfloc.studies.real.evaluate_dataset` does: leave-one-out calibration;
the source is the one with the most readings in that run, the run cut to its first
:data:`REAL_MAX_ROWS` rows before the variant is applied, to keep the suite minutes long).

1. ``10hz-pauses`` — resampled to 10 Hz: with ``Δt`` the log's median time step, each row
   becomes ``m = max(1, round(10 Hz · Δt))`` rows (10 on the 1 Hz simulator) at
   ``t_k + j Δt_k / m``, positions linearly interpolated towards the next row, the
   reading held (a radio reporting the same value at 10 Hz: the extreme of correlated
   readings); plus two pauses of :data:`PAUSE_S` = 60 s (at a third and two thirds of the
   run) where the platform stands and the last reading repeats at the new rate. Rows:
   ``m K + 2 · 60 m / Δt``; the model's random walk scales with the time step.
2. ``early-fade-30db`` — the reading at the 5th step with a reading is 30 dB lower.
3. ``junk-5pct`` — ``round(0.05 n)`` of the ``n`` readings (chosen at random) replaced by
   draws uniform in :data:`JUNK_RANGE` (``gmfloc.models.radio.SNR_RANGE``, the valid
   range every reader accepts).
4. ``source-beyond-path`` — the source 10 m beyond the end of the walked path, along the
   last heading (simulator only: the readings are simulated for that source).
5. ``source-moves-5m`` — the source moves 5 m in ``+x`` at the middle step (simulator
   only); ``recovery_s`` is the time from the move until the error to the new position
   is back within the error before it (the mean over the 30 steps before the move, at
   least 2.5 m, half the move) and stays there to the end of the run (``None``: never);
   ``back_s`` the time until it first gets back there for 20 steps (a belief that finds
   the new place and then wobbles beyond the tolerance has a ``back_s`` but no
   ``recovery_s``).
6. ``power+15db`` — every reading 15 dB higher: transmit power the model does not know.
7. ``receiver-40m-above`` — a drone flies the path 40 m above a ground source (simulator
   only): the simulator's path loss with the 3-D distance
   ``d₃ = √(d² + 40²)``, ``SNR₃ = SNR − 10 n log10(d₃ / d)`` (walls as on the ground), written
   as a log with a ``z`` column (:func:`write_z_log`). When :func:`gmfloc.radio.logs.read_log`
   reads it, the filters get the receiver heights and ``RadioSNR(source_height=0)``;
   while it refuses the column the variant is marked ``"needs the z column"`` and the
   filters run on the 2-D projection (heights ignored).
8. ``slope+30pct`` — the path-loss slope 30 % steeper than the model's:
   ``z' = z + 0.3 p₁ log10 max(d, d_min)`` with ``p₁`` the model's LOS slope and ``d`` the
   true distance (m).

Per variant, data and method (GMF, PF, PGM-DS, PGM-DU, EKF, the GMF estimating the
transmit power's offset — ``gmf+offset``, :class:`gmfloc.models.offset.WithOffset`, the
offset prior ``N(0, DEFAULT_OFFSET_STD²)`` — and the path-loss slope — ``gmf+slope``,
:class:`gmfloc.models.slope.WithSlope` (simulator only) —, the generic model of a radio
nothing was calibrated on — ``gmf+generic``, :func:`gmfloc.radio.calibrate.unknown_radio`,
its offset's prior centred on the first readings —, the map-aware model
(``gmf+walls``, :class:`gmfloc.models.walls.WithWalls` on the scenario's floor plan with
the map-aware GMF preset; simulator only: the real data sets have no map) and the
strongest-reading baseline; any ``NAME+offset`` / ``NAME+slope`` / ``NAME+generic`` /
``NAME+walls`` of a registered filter may be asked for): ``final_error_m``,
``mean_error_m``, ``coverage95`` and ``mean_nees`` (:func:`gmfloc.studies.real.
nees_coverage`; ``None`` for the baseline), ``recovery_s`` and ``back_s`` for variant 5,
averaged over the seeds (``recovery_s`` / ``back_s`` over those that got back,
``recovered_seeds`` / ``back_seeds`` of them); a method that raises is reported as
``{"status": "not available: …"}``. Each (variant, data, seed) is one job of the Monte
Carlo harness (:func:`gmfloc.studies.montecarlo.run_study`); a simulated data set is
drawn afresh from each seed, a real log's transformation (variant 3's junk) from one fixed
seed (:data:`REAL_DATA_SEED`), so that on a log the seeds differ in the filters' draws
only (the seed-stability table). ``checks`` records, per
data set, what the variant's data is (row ratio, fraction of changed readings, distance moved
…; on the simulator ``los_fraction``, the share of the readings taken in line of sight of
the source: a source beyond the path's end is often behind a wall), numbers averaged over
the seeds, so that it can be verified. The log transformations live in
:mod:`gmfloc.studies.stress_variants`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gmfloc.errors import GmflocError
from gmfloc.files import finite_or_none
from gmfloc.models.offset import WithOffset
from gmfloc.models.radio import RadioSNR
from gmfloc.models.slope import WithSlope
from gmfloc.models.walls import WithWalls
from gmfloc.radio import calibrate
from gmfloc.radio.baselines import baseline_strongest
from gmfloc.radio.localize import localize_track, validate_setup
from gmfloc.radio.logs import RadioLog, Track, write_log
from gmfloc.studies.real import evaluate_dataset, nees_coverage
from gmfloc.studies.stress_report import RETURN_TIMES
from gmfloc.studies.stress_variants import (
    JUNK_RANGE,
    PAUSE_S,
    apply_variant,
    early_fade,
    junk_readings,
    power_offset,
    resample_with_pauses,
    steeper_slope,
    variant_checks,
)

__all__ = [
    "DEFAULT_DATASETS",
    "DEFAULT_FILTERS",
    "JUNK_RANGE",
    "LOG_VARIANTS",
    "SIM_DATASETS",
    "VARIANTS",
    "early_fade",
    "junk_readings",
    "power_offset",
    "resample_with_pauses",
    "run_stress",
    "sim_variant",
    "split_method",
    "steeper_slope",
    "write_z_log",
]

#: id → (name, description)
VARIANTS: dict[int, tuple[str, str]] = {
    0: ("none", "the data as it is (the reference)"),
    1: ("10hz-pauses", "resampled to 10 Hz, two 60 s pauses"),
    2: ("early-fade-30db", "one reading 30 dB low at the 5th reading"),
    3: ("junk-5pct", "5 % of the readings uniform junk in SNR_RANGE"),
    4: ("source-beyond-path", "the source 10 m beyond the end of the walked path"),
    5: ("source-moves-5m", "the source moves 5 m at mid-run"),
    6: ("power+15db", "transmit power +15 dB unknown to the model"),
    7: ("receiver-40m-above", "the receiver 40 m above the source (z column)"),
    8: ("slope+30pct", "path-loss slope 30 % steeper than the model's"),
}
#: the variants that are transformations of any log (run on the real data sets too)
LOG_VARIANTS = (0, 1, 2, 3, 6, 8)
SIM_DATASETS = ("los", "nlos")
REAL_DATASETS = ("kolakowski-ble-flat", "danis-ble-tracks", "powder-frs-walking")
DEFAULT_DATASETS = SIM_DATASETS + REAL_DATASETS
DEFAULT_FILTERS = ("gmf", "pf", "pgm-ds", "pgm-du", "ekf", "gmf+offset", "gmf+slope",
                   "gmf+generic", "gmf+walls")
#: the model wrappers a method name may ask for (``NAME+offset``, ``NAME+slope`` …)
WRAPPERS = ("offset", "slope", "generic", "walls")
BASELINE = "baseline-strongest"
#: the real runs' rows used (the first ones)
REAL_MAX_ROWS = 300
#: the seed of a log's transformation (variant 3's junk): one log for every filter seed,
#: so that the seed-stability table compares the filters' seeds on the same data
REAL_DATA_SEED = 20261225
BEYOND_M = 10.0
MOVE_M = 5.0
HEIGHT_M = 40.0
#: steps before the move whose mean error is the recovery's tolerance (variant 5)
RECOVERY_WINDOW = 30
#: ``back_s`` (variant 5): the first return within the tolerance that lasts this many steps
BACK_HOLD = 20
#: ``quick``: the simulated runs' duration and the pauses of variant 1 (s)
QUICK_S = 30.0
QUICK_PAUSE_S = 6.0


# --- simulated data ----------------------------------------------------------------
def _sim_track(log: Any, robot: str, snr: NDArray, source: NDArray) -> Track:
    sel = log.robot == robot
    return Track(robot, log.t[sel], log.xy[sel], snr, np.asarray(source, dtype=float)[:2])


def sim_variant(variant: int, scenario: str, rng: np.random.Generator,
                duration_s: float | None = None, pause_s: float = PAUSE_S) -> dict[str, Any]:
    """The data of ``variant`` (0: none) on the simulator, robot ``r1`` of ``scenario``
    (``duration_s``: a shorter run): ``{"track", "truth" (K, 2) per step, "checks", "z"
    (K,) or None, "prior", "floorplan", "move_step" (variant 5 only)}``."""
    from gmfloc.radio.sim import load_scenario, simulate
    from gmfloc.radio.sim.propagation import snr_db
    from gmfloc.radio.sim.scenario import Scenario

    sc = load_scenario(scenario)
    if duration_s is not None:
        sc = Scenario.from_dict({**sc.to_dict(), "duration_s": float(duration_s)})
    sim = simulate(sc, rng)
    robot = "r1"
    sel = sim.log.robot == robot
    src = np.array(sc.sources[sc.assignment[robot]], dtype=float)
    true = sim.true_xy[sel]
    base = _sim_track(sim.log, robot, sim.log.snr[sel], src)
    trav = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(true, axis=0).T))])
    fp, prop = sc.floorplan, sc.propagation
    out: dict[str, Any] = {"truth": np.repeat(src[None], len(base), axis=0), "z": None,
                           "prior": (sc.prior_mean(), sc.prior_cov()), "floorplan": fp}
    # how much of the walk sees its source: a scenario's walls decide it, not its name
    los_fraction = float(np.mean(sim.los[sel]))
    if variant in LOG_VARIANTS:
        trk = apply_variant(variant, base, src, rng, RadioSNR().p1_los, pause_s)
        out.update(track=trk, truth=np.repeat(src[None], len(trk), axis=0),
                   checks={**variant_checks(variant, base, trk), "los_fraction": los_fraction})
        return out
    if variant == 4:
        k = max(0, len(true) - 6)
        head = true[-1] - true[k]
        head = head / max(float(np.linalg.norm(head)), 1e-9)
        src4 = true[-1] + BEYOND_M * head
        snr, _, los4 = snr_db(fp, src4, true, trav, rng, prop)
        trk = _sim_track(sim.log, robot, snr, src4)
        out.update(track=trk, truth=np.repeat(src4[None], len(trk), axis=0),
                   checks={"beyond_end_m": float(np.linalg.norm(src4 - true[-1])),
                           "los_fraction": float(np.mean(los4))})
        return out
    if variant == 5:
        src5 = src + np.array([MOVE_M, 0.0])
        mid = len(true) // 2
        snr2, _, los5 = snr_db(fp, src5, true, trav, rng, prop)
        snr = np.concatenate([base.snr[:mid], snr2[mid:]])
        truth = np.repeat(src[None], len(true), axis=0)
        truth[mid:] = src5
        trk = _sim_track(sim.log, robot, snr, src)
        out.update(track=trk, truth=truth, move_step=mid,
                   checks={"moved_m": float(np.linalg.norm(truth[-1] - truth[0])),
                           "move_step": mid, "los_fraction": float(np.mean(
                               np.concatenate([sim.los[sel][:mid], los5[mid:]])))})
        return out
    if variant == 7:
        _, clean, _ = snr_db(fp, src, true, trav, rng, prop)
        d2 = np.maximum(np.hypot(*(true - src).T), prop.d_min_m)
        clean3 = clean - 10.0 * prop.exponent * np.log10(np.hypot(d2, HEIGHT_M) / d2)
        reading = np.rint(clean3)
        snr = np.where(reading < prop.noise_floor_db, np.nan, reading)
        trk = _sim_track(sim.log, robot, snr, src)
        out.update(track=trk, z=np.full(len(trk), HEIGHT_M),
                   checks={"height_m": HEIGHT_M, "mean_change_db":
                           float(np.nanmean(snr - base.snr)), "los_fraction": los_fraction})
        return out
    raise GmflocError(f"variant: expected one of {sorted(VARIANTS)}, got {variant!r}")


def write_z_log(path: str | Path, track: Track, z: NDArray) -> Path:
    """Write ``track`` with the receiver heights ``z`` (K,) m as a CSV log with the
    columns ``t,robot,x,y,z,snr`` and its JSON side file (the true source, assigned;
    :func:`gmfloc.radio.logs.write_log`)."""
    src = [float(v) for v in track.source_xy] if track.source_xy is not None else None
    meta = {"sources": {"s1": src}, "assignment": {track.robot: "s1"}}
    log = RadioLog(track.t, np.full(len(track), track.robot), track.xy, track.snr, meta,
                   z=np.asarray(z, dtype=float))
    return write_log(path, log)[0]


def _z_track(track: Track, z: NDArray, where: Path) -> tuple[Track | None, str | None]:
    """The track read back from a ``z`` log, or ``(None, why)`` when the reader refuses."""
    from gmfloc.radio.logs import read_log

    path = write_z_log(where, track, z)
    try:
        log = read_log(path)
    except Exception as exc:  # the reader refusing is the answer
        return None, f"needs the z column (read_log: {type(exc).__name__})"
    got = log.track(track.robot)
    has_z = getattr(got, "z", None) is not None or np.asarray(got.xy).shape[1] == 3
    return (got, None) if has_z else (None, "needs the z column (read without heights)")


# --- running the methods ------------------------------------------------------------
def split_method(method: str) -> tuple[str, str | None]:
    """``"gmf+offset"`` → ``("gmf", "offset")``, ``"pf"`` → ``("pf", None)``; a
    :class:`GmflocError` for a suffix other than :data:`WRAPPERS`."""
    name, plus, wrap = method.partition("+")
    if plus and wrap not in WRAPPERS:
        raise GmflocError(f"method {method!r}: expected NAME or NAME+{'|'.join(WRAPPERS)}")
    return name, (wrap or None)


def _wrapped(model: RadioSNR, wrap: str | None, prior: tuple[NDArray, NDArray],
             track: Track, floorplan: Any = None) -> tuple[Any, tuple[NDArray, NDArray]]:
    """The model and prior of one method: the base ones, or augmented by ``wrap``
    (``"generic"``: the generic line with the base's random walk and geometry;
    ``"walls"``: the map-aware model on the scenario's ``floorplan``)."""
    if wrap is None:
        return model, prior
    if wrap == "walls":
        return WithWalls(floorplan, **model.params), prior
    if wrap == "generic":
        keep = {k: model.params[k] for k in ("q_var", "source_height", "d_min")}
        aug = calibrate.unknown_radio(RadioSNR(**{**calibrate.GENERIC_MODEL, **keep}))
        return aug, calibrate.unknown_radio_prior(aug, *prior,
                                                  calibrate.first_readings(track.snr))
    aug = WithOffset(model) if wrap == "offset" else WithSlope(model)
    return aug, aug.prior(*prior)


def _recovery_s(t: NDArray, err: NDArray, move_step: int, hold: int | None = None
                ) -> float | None:
    """Seconds from the move until the error to the new position is back within
    ``max(MOVE_M / 2, mean error over the RECOVERY_WINDOW steps before the move)`` and
    stays there — to the end of the run (``hold=None``), or for ``hold`` steps (the first
    such return); 0 if it never left, ``None`` if it never gets back."""
    tol = max(0.5 * MOVE_M, float(np.mean(err[max(0, move_step - RECOVERY_WINDOW):move_step])))
    bad = err[move_step:] > tol
    if not bad.any():
        return 0.0
    if hold is None:
        k = move_step + int(np.flatnonzero(bad)[-1]) + 1
        return None if k >= len(err) else float(t[k] - t[move_step])
    run = np.convolve(~bad, np.ones(hold, dtype=int), mode="valid")  # good steps per window
    ok = np.flatnonzero(run == hold)
    return None if ok.size == 0 else float(t[move_step + int(ok[0])] - t[move_step])


def _figures(est: NDArray, cov: NDArray | None, truth: NDArray, t: NDArray,
             move_step: int | None) -> dict[str, Any]:
    err = np.linalg.norm(est - truth, axis=1)
    out: dict[str, Any] = {"final_error_m": finite_or_none(float(err[-1])),
                           "mean_error_m": finite_or_none(float(err.mean())),
                           "coverage95": None, "mean_nees": None}
    if cov is not None:
        nees, cover = nees_coverage(est, cov, truth)
        out["coverage95"], out["mean_nees"] = finite_or_none(cover), finite_or_none(nees)
    if move_step is not None:
        out["recovery_s"] = _recovery_s(t, err, move_step)
        out["back_s"] = _recovery_s(t, err, move_step, BACK_HOLD)
    return out


def _na(exc: BaseException) -> dict[str, str]:
    return {"status": f"not available: {type(exc).__name__}: {exc}"}


def _run_sim(job: Mapping[str, Any], rng_data: np.random.Generator, seed: int,
             tmp: Path) -> dict[str, Any]:
    data = sim_variant(job["variant"], job["dataset"], rng_data, job["duration_s"],
                       job["pause_s"])
    trk, truth = data["track"], data["truth"]
    dt = np.diff(trk.t)
    step = float(np.median(dt[dt > 0])) if np.any(dt > 0) else 1.0
    params: dict[str, Any] = {"q_var": RadioSNR().q_var * step}
    status = "ok"
    if data["z"] is not None:
        got, why = _z_track(trk, data["z"], tmp / f"z-{job['dataset']}-{seed}.csv")
        if got is None:
            status = why or "needs the z column"
        else:
            trk, params = got, {**params, "source_height": 0.0}
    methods: dict[str, Any] = {}
    opts = validate_setup(_bases(job["filters"]), job["particles"], job.get("options"))
    for method in job["filters"]:
        name, wrap = split_method(method)
        try:
            model, prior = _wrapped(RadioSNR(**params), wrap, data["prior"], trk,
                                    data["floorplan"])
            o = opts[name] if wrap != "walls" else validate_setup(  # the map-aware preset
                [name], job["particles"], job.get("options"), model)[name]
            out = localize_track(trk, name, job["particles"],
                                 np.random.default_rng([seed, zlib_key(method)]),
                                 prior, model=model, options=o)
            methods[method] = _figures(out["mean"], out["cov"], truth, trk.t,
                                       data.get("move_step"))
        except Exception as exc:  # reported as "not available"
            methods[method] = _na(exc)
    est = baseline_strongest(trk, data["prior"][0])
    methods[BASELINE] = _figures(est, None, truth, trk.t, data.get("move_step"))
    return {"status": status, "checks": data["checks"], "methods": methods}


def _bases(methods: Sequence[str]) -> list[str]:
    """The registered filters behind ``methods`` (each once, in order)."""
    return list(dict.fromkeys(split_method(m)[0] for m in methods))


def zlib_key(name: str) -> int:
    """A stable integer of ``name`` (CRC-32), for seeding one method's generator."""
    import zlib

    return zlib.crc32(name.encode())


def _run_real(job: Mapping[str, Any], seed: int) -> dict[str, Any]:
    from gmfloc.radio.datasets import load_dataset

    ds = load_dataset(job["dataset"])
    variant = job["variant"]
    checks: dict[str, Any] = {}

    def transform(track: Track, truth: NDArray, _rng: np.random.Generator,
                  params: Mapping[str, float]) -> Track:
        # the localisation's generator is the filter seed's: the log's own is fixed
        rng = np.random.default_rng([REAL_DATA_SEED, variant, zlib_key(track.robot)])
        n = min(len(track), REAL_MAX_ROWS)
        track = replace(track, t=track.t[:n], xy=track.xy[:n], snr=track.snr[:n])
        out = apply_variant(variant, track, truth, rng, float(params["p1_los"]),
                         job["pause_s"])
        checks.update(variant_checks(variant, track, out))
        return out

    sid, run = _real_pick(ds)
    methods: dict[str, Any] = {}
    keys = ("final_error_m", "mean_error_m", "coverage95", "mean_nees")
    groups: dict[str | None, list[str]] = {}
    for method in job["filters"]:
        name, wrap = split_method(method)
        if wrap in ("slope", "walls"):
            methods[method] = {"status": "not available: " + (
                "the slope state is simulator-only in this suite" if wrap == "slope" else
                "this data set has no floor plan")}
        else:
            groups.setdefault(wrap, []).append(name)

    def evaluate(names: list[str], wrap: str | None) -> dict[str, Any]:
        given = job.get("options") or {}
        return evaluate_dataset(ds, names, job["particles"], seed, sources=[sid], runs=[run],
                                transform=transform, estimate_offset=wrap is not None,
                                protocol="generic" if wrap == "generic" else "loo",
                                options={n: given[n] for n in names if n in given})

    for wrap, names in groups.items():
        label = {n: n if wrap is None else f"{n}+{wrap}" for n in names}
        try:  # all at once (one calibration); one by one when one of them raises
            reps = [(names, evaluate(names, wrap))]
        except Exception:  # isolated below
            reps = []
            for name in names:
                try:
                    reps.append(([name], evaluate([name], wrap)))
                except Exception as exc:  # reported as "not available"
                    methods[label[name]] = _na(exc)
        for done, rep in reps:
            for name in done:
                methods[label[name]] = {k: rep["sources"][sid][name][k] for k in keys}
            if wrap is None or BASELINE not in methods:
                methods[BASELINE] = {k: rep["sources"][sid][BASELINE][k] for k in keys}
    methods = {m: methods[m] for m in [*job["filters"], BASELINE] if m in methods}
    return {"status": "ok", "checks": {**checks, "source": sid, "run": run},
            "methods": methods}


def _real_pick(ds: Any) -> tuple[str, str]:
    """The source with the most readings in the data set's first test run (the first
    such on ties), and that run."""
    from gmfloc.studies.real import TEST_RUNS

    log = ds.log
    run_of = log.meta.get("run") or {r: r.partition("/")[0] for r in log.robots()}
    runs = list(TEST_RUNS.get(ds.name, list(dict.fromkeys(run_of.values()))))
    heard = [(log.track(r).n_readings, r) for r in log.robots() if run_of[r] == runs[0]]
    n, robot = max(heard, key=lambda x: x[0], default=(0, ""))
    if n == 0:
        raise GmflocError(f"{ds.name}: no source heard in the run {runs[0]!r}")
    return str(log.meta["assignment"][robot]), runs[0]


def stress_job(index: int, seed_seq: np.random.SeedSequence, jobs: Sequence[Mapping[str, Any]],
               tmp: str) -> dict[str, Any]:
    """One (variant, data set, seed) job of the Monte Carlo harness."""
    job = jobs[index]
    seed = int(job["seed"])
    if job["dataset"] in SIM_DATASETS:
        res = _run_sim(job, np.random.default_rng([seed, 7]), seed, Path(tmp))
    else:
        res = _run_real(job, seed)
    return {"variant": job["variant"], "dataset": job["dataset"], "seed": seed, **res}


def _average(results: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    methods: dict[str, Any] = {}
    for name in results[0]["methods"]:
        per = [r["methods"].get(name, {}) for r in results]
        if any("status" in p for p in per):
            methods[name] = next(p for p in per if "status" in p)
            continue
        methods[name] = {}
        for k in per[0]:
            v = [p[k] for p in per if p.get(k) is not None]
            methods[name][k] = finite_or_none(float(np.mean(v))) if v else None
        if len(per) > 1 and "final_error_m" in per[0]:  # the seed-stability figures
            methods[name]["final_error_m_by_seed"] = [finite_or_none(p.get("final_error_m"))
                                                      for p in per]
        for k, n in RETURN_TIMES:
            if k in per[0]:  # the mean is over the seeds that got back: say how many
                methods[name][n] = sum(p.get(k) is not None for p in per)
    return {"status": results[0]["status"], "checks": _mean_checks(results),
            "seeds": [r["seed"] for r in results], "methods": methods}


def _mean_checks(results: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The jobs' checks, numbers averaged over the seeds (a simulated data set is drawn
    afresh from each; on a log they agree), the rest the first seed's."""
    out = dict(results[0]["checks"])
    for k, v in out.items():
        vals = [r["checks"].get(k) for r in results]
        if isinstance(v, float) and all(isinstance(x, int | float) for x in vals):
            out[k] = float(np.mean(vals))
    return out


def run_stress(
    variants: Sequence[int] = tuple(VARIANTS),
    datasets: Sequence[str] = DEFAULT_DATASETS,
    filters: Sequence[str] = DEFAULT_FILTERS,
    n_particles: int = 1000,
    n_seeds: int = 1,
    workers: int = 1,
    quick: bool = False,
    tmp_dir: str | Path = ".",
    progress: Callable[[str], None] | None = None,
    options: Mapping[str, Mapping[str, Any]] | None = None,
) -> dict[str, Any]:
    """The suite (module docstring). ``quick``: the simulated runs last
    :data:`QUICK_S` s and variant 1 pauses :data:`QUICK_PAUSE_S` s (a smoke size).
    ``options`` ``{filter: {key: value}}`` update the radio presets of the filters (a
    ``NAME+offset`` / ``NAME+slope`` method takes ``NAME``'s), e.g. to stress a preset
    change before making it.
    Returns ``{"particles", "seeds", "filters", "options", "quick", "variants": {id: {"name",
    "description", "data": {dataset: {"status", "checks", "seeds", "methods": {method:
    {"final_error_m", "mean_error_m", "coverage95", "mean_nees"[, "recovery_s",
    "recovered_seeds", "back_s", "back_seeds"][, "final_error_m_by_seed"]} or {"status"}},
    "seed_changes_data"}}}}, "failures"}``
    (``final_error_m_by_seed``: each seed's, with more than one seed;
    ``seed_changes_data``: the data set is simulated afresh from each seed); a variant
    that does not apply to a data set (4, 5, 7 on real data) is left out of its
    ``data``."""
    from gmfloc.studies.montecarlo import run_study

    bad = sorted(set(variants) - set(VARIANTS))
    if bad or not variants:
        raise GmflocError(f"variants: expected some of {sorted(VARIANTS)}, got {list(variants)}")
    unknown = sorted(set(datasets) - set(DEFAULT_DATASETS))
    if unknown or not datasets:
        raise GmflocError(f"datasets: unknown {unknown or list(datasets)}; expected some of "
                          f"{list(DEFAULT_DATASETS)}")
    given = {f: dict(o) for f, o in (options or {}).items()}
    validate_setup(_bases(filters), n_particles, given)
    jobs = [{"variant": int(v), "dataset": d, "seed": s + 1, "filters": list(filters),
             "options": given,
             "particles": int(n_particles), "duration_s": QUICK_S if quick else None,
             "pause_s": QUICK_PAUSE_S if quick else PAUSE_S}
            for v in variants for d in datasets
            if d in SIM_DATASETS or v in LOG_VARIANTS for s in range(int(n_seeds))]
    fn = functools.partial(stress_job, jobs=jobs, tmp=str(tmp_dir))
    study = run_study(fn, len(jobs), 1, workers=int(workers), progress=False, desc="stress")
    report: dict[str, Any] = {"particles": int(n_particles), "seeds": int(n_seeds),
                              "filters": list(filters), "options": given,
                              "quick": bool(quick),
                              "junk_range": list(JUNK_RANGE), "variants": {},
                              "failures": [dict(f) for f in study.failures],
                              "wall_s": study.wall_s}
    for v in variants:
        name, desc = VARIANTS[v]
        data: dict[str, Any] = {}
        for d in datasets:
            got = [r for r in study.results if r and r["variant"] == v and r["dataset"] == d]
            if got:
                # a simulated data set is simulated afresh from each seed; a log is the same
                data[d] = {**_average(got), "seed_changes_data": d in SIM_DATASETS}
        report["variants"][str(v)] = {"name": name, "description": desc, "data": data}
    return report
