"""The paper's radio study: simulated runs, every filter on the same data (Tables V/VI).

:func:`run_radio_bench`: one run simulates a scenario (:func:`gmfloc.radio.sim.simulate`,
fresh shadowing, fading, routes and pose noise from the run's seed) and localises
source ``r`` with robot ``r``'s track (:func:`gmfloc.radio.localize.localize_track`),
every filter on the same data. Per scenario and filter:

- ``mean_error_m`` / ``std_error_m``: mean / standard deviation over all
  (run, robot) pairs of the time-averaged position error;
- ``final_error_m``: mean over pairs of the error at the last step;
- ``iteration_time_s`` / ``iteration_time_iqr_s``: median / interquartile range
  (75th − 25th percentile) of the wall time of the iterations that had a reading
  (predict + update) — the median, since the times are skewed (the first iterations and
  the occasional resampling or clustering step are slow); ``iteration_time_mean_s`` /
  ``iteration_time_std_s``: their mean / standard deviation;
- ``mean_mixtures``: mean number of components over pairs and steps;
- ``ring_circular_variance`` / ``ring_radial_cv``: how ring-shaped the belief is
  at ``t = RING_STEP`` s (:func:`ring_statistics`), mean over pairs;
- ``log_evidence``: the marginal likelihood of each track's readings under the filter,
  ``Σ_k log p(z_k | z_{1:k−1})`` (nats), mean over pairs (for model comparison: higher
  is better on the same data; ``None`` for runs checkpointed without it);
- ``coverage95`` / ``mean_nees``: how honest the covariance is — per pair the fraction
  of steps whose truth lies inside the 95 % ellipse and the time-averaged NEES
  (:func:`gmfloc.studies.common.nees_coverage`; 0.95 and 2 for a consistent filter),
  mean over pairs (``None``: runs without them, or an infinite NEES).

Per scenario besides the filters: ``source_mean_error_m`` ``{filter: {source id: m}}``
(``mean_error_m`` of each source's pairs) and ``late_readings`` ``{filter: count}``
(readings applied after their step: the fusion modes; 0 otherwise).

``fusion`` (``gmfloc radio bench --fusion``): ``"independent"`` (the paper, above),
``"joint"`` or ``"decentralised"`` with the link's ``link_drop`` and ``link_delay``
(:mod:`gmfloc.studies.radio_fusion`; the pairs are then sources, or robot/source).

Per-filter options: the radio presets :data:`gmfloc.radio.localize.DEFAULT_OPTIONS`
with the paper's PGM rule for DBSCAN's noise points
(:data:`~gmfloc.radio.localize.PAPER_PGM`: this is the paper's experiment), updated by the
caller's; the prior is the scenario's allowed exploration area
(centre, half-extents as 1σ).

Seeds as in every benchmark (:mod:`gmfloc.studies.common`). Python use::

    from gmfloc.studies.radio import run_radio_bench, format_table

    report = run_radio_bench(["nlos"], ["gmf", "pf"], n_particles=1000, n_runs=2, seed=1)
    print(format_table(report))

Crash-safe: ``run_radio_bench(..., checkpoint_dir="ck")`` writes the study's
configuration to ``ck/bench.json`` (:data:`BENCH_MANIFEST`, :func:`bench_config`)
and each scenario's runs to ``ck/<scenario>/`` (:func:`scenario_checkpoint_dir`)
as they finish; called again with the same arguments it loads those runs
instead of re-running them (:mod:`gmfloc.studies.montecarlo`). The bench manifest is
claimed under the lock of ``ck/`` (:func:`gmfloc.studies.checkpoints.locked`; the
``gmfloc`` commands hold it for the whole study), each scenario's runs under the lock of
its own directory; run files of an older gmfloc (pickles) are refused before any run.
"""

from __future__ import annotations

import functools
import os
import platform
import re
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import gmfloc
from gmfloc.errors import GmflocError, check_positive_int
from gmfloc.files import finite_or_none, floats
from gmfloc.filters import Mixture
from gmfloc.numerics.gaussian import cholesky, sample_gaussian
from gmfloc.radio.localize import (
    PAPER_PGM,
    filter_iterations,
    iteration_times,
    localize_track,
    log_evidence_total,
    validate_setup,
)
from gmfloc.studies.checkpoints import claim_manifest, has_pickled_runs, locked
from gmfloc.studies.common import (
    bound_cell,
    data_seed,
    filter_seed,
    markdown_table,
    nees_coverage,
    study_model,
)
from gmfloc.studies.montecarlo import default_workers, run_seed, run_study
from gmfloc.studies.radio_fusion import check_fusion, fusion_run

__all__ = [
    "BENCH_MANIFEST",
    "DEFAULT_FILTERS",
    "FILTER_METRICS",
    "bench_config",
    "format_table",
    "radio_run",
    "ring_statistics",
    "run_radio_bench",
    "scenario_checkpoint_dir",
    "scenario_file_names",
]

#: the paper's four filters (the CLI default)
DEFAULT_FILTERS = ("gmf", "pgm-ds", "pgm-du", "pf")

#: the keys of each ``report["scenarios"][s]["filters"][f]``
FILTER_METRICS = (
    "mean_error_m",
    "std_error_m",
    "final_error_m",
    "iteration_time_s",
    "iteration_time_iqr_s",
    "iteration_time_mean_s",
    "iteration_time_std_s",
    "mean_mixtures",
    "log_evidence",
    "ring_circular_variance",
    "ring_radial_cv",
    "coverage95",
    "mean_nees",
)

#: step (s after the start) at which every run measures how ring-shaped each belief is
RING_STEP = 10


def ring_statistics(
    belief: Mixture, robot_xy: NDArray, rng: np.random.Generator, n_samples: int = 4000
) -> dict[str, float]:
    """How ring-shaped a 2-D belief is around the robot, from ``n_samples`` draws of it.

    With bearings ``φ_j`` and distances ``r_j`` of the draws from the robot:
    ``circular_variance = 1 − |mean(exp(iφ_j))|`` (0: one direction, 1: all directions
    equally) and ``radial_cv = std(r_j) / mean(r_j)`` (small: a thin ring). A ring has a
    large circular variance and a small radial CV; one Gaussian blob away from the robot
    has a small circular variance.
    """
    w = belief.weights
    a = rng.choice(len(belief), size=n_samples, p=w / w.sum())
    x = belief.means[a, :2]
    if belief.covs is not None:
        x = sample_gaussian(rng, x, cholesky(belief.covs[a, :2, :2]))
    v = x - np.asarray(robot_xy, dtype=float)[:2]
    phi = np.arctan2(v[:, 1], v[:, 0])
    r = np.hypot(v[:, 0], v[:, 1])
    return {
        "circular_variance": float(1.0 - np.abs(np.mean(np.exp(1j * phi)))),
        "radial_cv": float(np.std(r) / max(np.mean(r), 1e-12)),
    }


# --- the study -----------------------------------------------------------------
def _snapshot_steps(K: int) -> list[int]:
    """Steps of the belief snapshots: early (ring), middle, late."""
    return sorted({min(K, s) for s in (3, RING_STEP, 40, K)})


def _frame_steps(K: int, n_frames: int = 60) -> list[int]:
    return sorted({round(s) for s in np.linspace(1, K, min(n_frames, K))})


def radio_run(
    run_index: int,
    seed_seq: np.random.SeedSequence,
    scenario: str,
    filters: Sequence[str],
    n_particles: int,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    model_params: Mapping[str, Any] | None = None,
    capture: bool | None = None,
) -> dict[str, Any]:
    """One run of the radio study: simulate ``scenario``, localise each robot's source.

    Returns ``{"run", "robots": {r: {"source", "los_frac", "missing_frac",
    "filters": {f: {"error" (K,), "iter_s" (measured steps,), "n_components"
    (K,), "final" [x, y]}}}}}``; run 0 (or ``capture=True``) also returns the
    tracks, final estimates and belief snapshots for the figures under ``"capture"``.
    """
    from gmfloc.radio.sim import load_scenario, simulate

    sc = load_scenario(scenario)
    sim = simulate(sc, np.random.default_rng(data_seed(seed_seq)))
    log = sim.log
    prior = (sc.prior_mean(), sc.prior_cov())
    model = study_model(model_params, sc.floorplan)
    capture = run_index == 0 if capture is None else capture
    options = options or {}
    robots: dict[str, Any] = {}
    cap: dict[str, Any] = {"tracks": {}, "sources": {}, "estimates": {}, "beliefs": {},
                           "frames": {}}
    for robot in log.robots():
        track = log.track(robot)
        sel = log.robot == robot
        K = len(track)
        snaps = _snapshot_steps(K) if capture else []
        frames = _frame_steps(K) if capture else []
        per: dict[str, Any] = {}
        for name in filters:
            steps = set(snaps) | {min(K, RING_STEP)} | (set(frames) if name == "gmf" else set())
            res = localize_track(
                track,
                name,
                n_particles,
                np.random.default_rng(filter_seed(seed_seq, f"{robot}/{name}")),
                prior,
                model,
                options.get(name, {}),
                capture_steps=sorted(steps),
            )
            ring = ring_statistics(
                res["beliefs"][min(K, RING_STEP)],
                track.xy[min(K, RING_STEP) - 1],
                np.random.default_rng(filter_seed(seed_seq, f"{robot}/{name}/ring")),
            )
            per[name] = {
                "ring": ring,
                "error": res["error"],
                "iter_s": filter_iterations(res),
                "n_components": res["n_components"],
                "final": res["mean"][-1].tolist(),
                "log_evidence": log_evidence_total(res),
            }
            if track.source_xy is not None:  # the covariance against the error
                per[name]["mean_nees"], per[name]["coverage95"] = nees_coverage(
                    res["mean"], res["cov"], track.source_xy)
            if capture:
                for s in snaps:
                    cap["beliefs"].setdefault(robot, {}).setdefault(s, {})[name] = res["beliefs"][s]
                if name == "gmf":
                    cap["frames"][robot] = {s: res["beliefs"][s] for s in frames}
        robots[robot] = {
            "source": track.source_xy.tolist() if track.source_xy is not None else None,
            "source_id": log.assigned_source(robot),
            "los_frac": float(np.mean(sim.los[sel])),
            "missing_frac": float(np.mean(~np.isfinite(track.snr))),
            "steps": K,
            "filters": per,
        }
        if capture:
            cap["tracks"][robot] = track.xy
            cap["sources"][robot] = track.source_xy
            cap["estimates"][robot] = {name: v["final"] for name, v in per.items()}
    out: dict[str, Any] = {"run": int(run_index), "robots": robots}
    if capture:
        out["capture"] = cap
    return out


def _summarize_scenario(results: Sequence[Mapping[str, Any]], filters: Sequence[str]) -> dict:
    per_filter: dict[str, Any] = {}
    per_source: dict[str, Any] = {}
    late: dict[str, int] = {}
    detail: dict[str, Any] = {}
    pairs = [(r["run"], rob, v) for r in results for rob, v in r["robots"].items()]
    for name in filters:
        mean_err = np.array([float(np.mean(v["filters"][name]["error"])) for _, _, v in pairs])
        final_err = np.array([float(v["filters"][name]["error"][-1]) for _, _, v in pairs])
        iters = [np.asarray(v["filters"][name]["iter_s"]) for _, _, v in pairs]
        it_all = np.concatenate(iters)
        pair_it = np.array([float(np.mean(i)) for i in iters])
        mix = np.concatenate([v["filters"][name]["n_components"] for _, _, v in pairs])
        by_source: dict[str, list[float]] = {}
        for (_, _, v), e in zip(pairs, mean_err, strict=True):
            by_source.setdefault(str(v.get("source_id")), []).append(float(e))
        honest = [(v["filters"][name].get("mean_nees"), v["filters"][name].get("coverage95"))
                  for _, _, v in pairs]
        honest = [h for h in honest if h[1] is not None]  # runs of older code have none
        ring = [v["filters"][name]["ring"] for _, _, v in pairs]
        evidence = [v["filters"][name].get("log_evidence", np.nan) for _, _, v in pairs]
        ring_cv = [r["circular_variance"] for r in ring if np.isfinite(r["circular_variance"])]
        ring_rc = [r["radial_cv"] for r in ring if np.isfinite(r["radial_cv"])]
        per_filter[name] = {
            "mean_error_m": float(np.mean(mean_err)),
            "std_error_m": float(np.std(mean_err, ddof=1)) if len(mean_err) > 1 else 0.0,
            "final_error_m": float(np.mean(final_err)),
            **iteration_times(it_all),
            "iteration_time_mean_s": float(np.mean(it_all)),
            "iteration_time_std_s": float(np.std(it_all)),
            "mean_mixtures": float(np.mean(mix)),
            "ring_circular_variance": float(np.mean(ring_cv)) if ring_cv else 0.0,
            "ring_radial_cv": float(np.mean(ring_rc)) if ring_rc else 0.0,
            "log_evidence": finite_or_none(float(np.mean(evidence))),
            "coverage95": float(np.mean([c for _, c in honest])) if honest else None,
            "mean_nees": finite_or_none(float(np.mean([n for n, _ in honest])))
            if honest else None,
        }
        per_source[name] = {s: float(np.mean(v)) for s, v in by_source.items()}
        late[name] = int(sum(v["filters"][name].get("late", 0) for _, _, v in pairs))
        K = max(len(v["filters"][name]["error"]) for _, _, v in pairs)
        traces = np.full((len(pairs), K), np.nan)
        for j, (_, _, v) in enumerate(pairs):
            e = v["filters"][name]["error"]
            traces[j, : len(e)] = e
        detail[name] = {
            "pair_mean_error_m": floats(mean_err),
            "pair_iteration_time_s": floats(pair_it),
            "error_mean_k": floats(np.nanmean(traces, axis=0)),
            # one error trace per (run, robot) track: the figures' 25–75 % band
            "error_tracks_k": [floats(row) for row in traces],
            "iteration_time_sample_s": floats(it_all[:: max(1, it_all.size // 2000)]),
        }
    return {
        "filters": per_filter,
        "source_mean_error_m": per_source,
        "late_readings": late,
        "pairs": [{"run": int(run), "robot": rob} for run, rob, _ in pairs],
        "los_frac": float(np.mean([v["los_frac"] for _, _, v in pairs])),
        "missing_frac": float(np.mean([v["missing_frac"] for _, _, v in pairs])),
        "detail": detail,
    }


#: the bench's manifest in a checkpoint directory: ``{"format", "config", "meta"}``
BENCH_MANIFEST = "bench.json"
_BENCH_FORMAT = "gmfloc-radio-bench/1"


def bench_config(
    scenarios: Sequence[str],
    filters: Sequence[str],
    n_particles: int,
    n_runs: int,
    seed: int,
    options: Mapping[str, Mapping[str, Any]],
    model_params: Mapping[str, Any] | None = None,
    fusion: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The study a checkpoint holds (JSON-able; ``options``: the resolved ones;
    ``fusion`` the mode and link, absent for the independent study)."""
    extra = {} if not fusion else {"fusion": dict(fusion)}
    return {
        **extra,
        "benchmark": "radio",
        "scenarios": list(scenarios),
        "filters": list(filters),
        "particles": int(n_particles),
        "runs": int(n_runs),
        "seed": int(seed),
        "options": {k: dict(v) for k, v in options.items()},
        "model_params": dict(model_params or {}),
        "gmfloc_version": gmfloc.__version__,
    }


def scenario_checkpoint_dir(
    checkpoint_dir: str | os.PathLike, scenarios: Sequence[str], index: int
) -> Path:
    """Scenario ``scenarios[index]``'s run files: ``checkpoint_dir/nlos/`` (a scenario
    file's name made safe; a name taken twice gets its index appended)."""

    def safe(s: str) -> str:
        return re.sub(r"[^A-Za-z0-9_.-]+", "_", Path(s).name).lstrip(".") or "scenario"

    names = [safe(s) for s in scenarios]
    name = names[index]
    if names.count(name) > 1:
        name = f"{name}-{index}"
    return Path(checkpoint_dir) / name


def scenario_file_names(scenarios: Sequence[str]) -> list[str]:
    """The name each scenario's output files start with (``S_error.png``…): a built-in
    name as is (``los``), a scenario file's stem made safe (``/data/scen/los.json`` →
    ``los``: letters, digits, ``_ . -``, other runs of characters ``_``, no leading
    dot), a name taken twice with ``-INDEX`` appended. Never a path: the files stay in
    the output folder whatever the scenario's path."""

    def safe(s: str) -> str:
        p = Path(str(s))
        stem = p.stem if p.suffix.lower() in (".json", ".yaml", ".yml") else p.name
        return re.sub(r"[^A-Za-z0-9_.-]+", "_", stem).lstrip(".") or "scenario"

    names = [safe(s) for s in scenarios]
    return [f"{n}-{i}" if names.count(n) > 1 else n for i, n in enumerate(names)]


def run_radio_bench(
    scenarios: Sequence[str],
    filters: Sequence[str] = DEFAULT_FILTERS,
    n_particles: int = 3000,
    n_runs: int = 20,
    seed: int = 1,
    workers: int | None = None,
    scheduler: str | None = None,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    model_params: Mapping[str, Any] | None = None,
    progress: bool = True,
    on_failure=None,
    checkpoint_dir: str | os.PathLike | None = None,
    checkpoint_meta: Any = None,
    fusion: str = "independent",
    link_drop: float = 0.0,
    link_delay: float = 0.0,
    bound: bool = False,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Run the study for each scenario on the Monte Carlo harness.

    Returns ``(report, captures)``: the JSON report ``{"config", "scenarios":
    {s: {"filters": {f: {metric: value}}, ...}}, "failed_runs"}`` and, per
    scenario, run 0's capture (tracks, sources, beliefs) for the figures.
    ``checkpoint_dir``: write each finished run there and resume from the runs
    already there (``checkpoint_meta``: free JSON data kept in its manifest).
    ``fusion``, ``link_drop``, ``link_delay``: the module docstring. ``bound``: add each
    scenario's posterior Cramér–Rao bound (:mod:`gmfloc.studies.radio_bound`; independent
    fusion only). Raises
    :class:`GmflocError` for bad input or a checkpoint of another study, before any run.
    """
    from gmfloc.radio.sim import load_scenario

    scenarios = list(scenarios)
    if not scenarios:
        raise GmflocError("scenario: expected at least one scenario")
    loaded = {s: load_scenario(s) for s in scenarios}  # unknown names fail here
    filters = list(filters)
    check_positive_int("runs", n_runs)
    if workers is not None:
        check_positive_int("workers", workers)
    model = study_model(model_params, loaded[scenarios[0]].floorplan)
    if bound and getattr(model, "walls", None) is not None:
        raise GmflocError("bound: the bound is computed for the paper's model (not --walls)")
    given = dict(options or {})
    options = {f: {**(PAPER_PGM.get(f, {}) if f in filters else {}), **dict(given.get(f, {}))}
               for f in dict.fromkeys([*filters, *given])}
    resolved = validate_setup(filters, n_particles, options, model)
    check_fusion(fusion, link_drop, link_delay)
    if bound and fusion != "independent":
        raise GmflocError("bound: the bound is computed for the independent study only "
                          f"(not --fusion {fusion})")
    fusion_cfg = None if fusion == "independent" else {
        "mode": fusion, "link_drop": float(link_drop), "link_delay": float(link_delay)}
    if checkpoint_dir is not None:
        config = bench_config(scenarios, filters, n_particles, n_runs, seed, resolved,
                              model_params, fusion_cfg)
        with locked(checkpoint_dir):  # each scenario's run_study then locks its own
            for j in range(len(scenarios)):
                sub = scenario_checkpoint_dir(checkpoint_dir, scenarios, j)
                if has_pickled_runs(sub):
                    raise GmflocError(
                        f"checkpoint {checkpoint_dir} holds run files of an older gmfloc "
                        f"(pickle); they are not read — delete {checkpoint_dir} and start "
                        f"again")
            claim_manifest(
                Path(checkpoint_dir) / BENCH_MANIFEST,
                {"format": _BENCH_FORMAT, "config": config, "meta": checkpoint_meta},
                ("format", "config"),
            )
    report: dict[str, Any] = {"scenarios": {}, "failed_runs": []}
    captures: dict[str, Any] = {}
    t_start = time.perf_counter()
    backend = None
    for j, s in enumerate(scenarios):
        run_fn = functools.partial(
            radio_run if fusion_cfg is None else fusion_run,
            scenario=s,
            filters=tuple(filters),
            n_particles=int(n_particles),
            options=resolved,
            model_params=dict(model_params or {}),
            **({} if fusion_cfg is None else {"fusion": fusion, "link_drop": float(link_drop),
                                               "link_delay": float(link_delay),
                                               "ring": ring_statistics, "ring_step": RING_STEP}),
        )
        study = run_study(
            run_fn,
            n_runs,
            seed,
            workers=workers if workers is not None else default_workers(),
            scheduler=scheduler,
            progress=progress,
            desc=f"radio {s} runs",
            on_failure=on_failure,
            checkpoint_dir=(
                None if checkpoint_dir is None
                else scenario_checkpoint_dir(checkpoint_dir, scenarios, j)
            ),
            fingerprint={
                "benchmark": "radio",
                "scenario": s,
                "scenario_spec": loaded[s].to_dict(),
                "filters": list(filters),
                "particles": int(n_particles),
                "options": {k: dict(v) for k, v in resolved.items()},
                "model": model.to_dict(),
                "gmfloc_version": gmfloc.__version__,
                **({} if fusion_cfg is None else {"fusion": fusion_cfg}),
            },
        )
        backend = study.backend
        report["failed_runs"] += [{"scenario": s, **f} for f in study.failures]
        ok = [r for _, r in study.ok]
        if not ok:
            raise GmflocError(
                f"scenario {s}: all {len(study.failures)} runs failed; first: "
                f"{study.failures[0]['error'] if study.failures else '?'}"
            )
        summary = _summarize_scenario(ok, filters)
        if bound:
            from gmfloc.studies.radio_bound import add_scenario_bound

            add_scenario_bound(summary, s, [(r["run"], run_seed(seed, r["run"])) for r in ok],
                               model_params)
        summary["n_runs_ok"] = len(ok)
        summary["name"] = loaded[s].name
        report["scenarios"][s] = summary
        for r in ok:
            if "capture" in r:
                captures[s] = r["capture"]
    report["config"] = {
        "benchmark": "radio",
        "scenarios": scenarios,
        "filters": filters,
        "particles": int(n_particles),
        "runs": int(n_runs),
        "seed": int(seed),
        "workers": workers,
        "backend": backend,
        "scheduler": scheduler,
        "options": {k: dict(v) for k, v in resolved.items()},
        "model": model.to_dict(),
        "fusion": fusion_cfg or {"mode": "independent"},
        "study_wall_s": time.perf_counter() - t_start,
        "gmfloc_version": gmfloc.__version__,
        "python_version": platform.python_version(),
        "numpy_version": np.__version__,
        "platform": platform.platform(),
        "machine_cpu_count": os.cpu_count(),
        "command": None,
    }
    report = {"config": report.pop("config"), **report}
    return report, captures


# --- presentation ------------------------------------------------------------------
#: the footnote of the "× bound" column (a report with the bound)
BOUND_FOOTNOTE = (
    "¹ the filter's terminal RMSE / time-averaged RMSE over the posterior Cramér–Rao "
    "bound's (row PCRB: the bound on the position RMSE of a static source under the "
    "filters' model, gmfloc.studies.radio_bound); the error columns are mean errors, the "
    "ratios RMSE."
)


def format_table(report: Mapping[str, Any]) -> str:
    """Tables V/VI: one markdown table per scenario (errors in m, times in ms)."""
    out = []
    for s, sc in report["scenarios"].items():
        rows = [["filter", "avg error (m)", "final error (m)", "iteration (ms): median (IQR)",
                 "mixtures", "coverage95 / mean NEES"]
                + (["× bound¹"] if "bound" in sc else [])]
        for name, m in sc["filters"].items():
            cov, nees = m.get("coverage95"), m.get("mean_nees")
            rows.append([
                name,
                f"{m['mean_error_m']:.2f} ± {m['std_error_m']:.2f}",
                f"{m['final_error_m']:.2f}",
                f"{1e3 * m['iteration_time_s']:.3f} ({1e3 * m['iteration_time_iqr_s']:.3f})",
                f"{m['mean_mixtures']:.1f}",
                "–" if cov is None else f"{cov:.2f} / " + ("∞" if nees is None else f"{nees:.1f}"),
            ] + ([bound_cell(m)] if "bound" in sc else []))
        robots = len(sc["pairs"]) // max(sc["n_runs_ok"], 1)
        mode = report.get("config", {}).get("fusion", {}).get("mode", "independent")
        unit = {"joint": "sources (joint fusion)",
                "decentralised": "robot/source pairs (decentralised fusion)"}.get(mode, "robots")
        out.append(
            f"scenario {s}: {sc['n_runs_ok']} runs × {robots} {unit}, "
            f"LOS {100 * sc['los_frac']:.0f} %, no reading {100 * sc['missing_frac']:.0f} %"
        )
        if "bound" in sc:
            b = sc["bound"]
            rows.append(["PCRB", f"{b['time_avg_m']:.2f}", f"{b['terminal_m']:.2f}", "", "", "",
                         "1 / 1"])
        out.append(markdown_table(rows))
        out.append("")
    if any("bound" in sc for sc in report["scenarios"].values()):
        out.append(BOUND_FOOTNOTE)
    return "\n".join(out).rstrip()
