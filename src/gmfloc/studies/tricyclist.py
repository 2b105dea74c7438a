"""The blind-tricyclist Monte Carlo study (Psiaki 2013) on :mod:`gmfloc.studies.montecarlo`.

One run (:func:`tricyclist_run`): simulate the truth from ``x0`` with process
and bearing noise, draw the filters' initial mean ``x̂0 = x0 + chol(P0)·randn``,
and run every filter from ``N(x̂0, P0)`` over ``k = 1 … 282`` on the same data.
Per step ``k = 0 … 282`` (``k = 0``: the filter's belief right after
``initialize``) it records

- the position error ``e_k = ‖(X̂, Ŷ)_k − (X, Y)_k‖`` (m),
- the NEES ``(x_k − x̂_k)ᵀ P̂_k⁻¹ (x_k − x̂_k)`` on the full 7-D state, with the
  filter's estimate covariance ``P̂_k`` (an eigen-decomposition solve; ``NaN``
  when ``P̂_k`` is not finite or is singular, ``λ_min ≤ 1e-12 λ_max``). The
  angle components of the error (``θ, φ1, φ2``, :data:`ANGLE_STATES`) are
  wrapped to ``(−π, π]``: a bearing sees an angle only modulo ``2π``, and the
  filters do lock onto ``φ + 2πj`` (unwrapped, the EKF's NEES on one run grew
  to ~10⁵ from a ``4π`` offset in ``φ2`` alone). So ``NEES_0`` is not exactly
  ``χ²(7)`` (the prior's angle spread, ``5π/6``, exceeds ``π``),
- the number of mixture components ``filter.n_components``,

and the wall-clock time of the filter loop (the sum over ``k = 1 … 282`` of
``time.perf_counter`` around each step's ``predict``/``update``/``estimate``,
:func:`gmfloc.filters.run_filter`; ``initialize`` and the metrics are outside it).

Randomness: the run's :class:`~numpy.random.SeedSequence` (``entropy``,
``spawn_key``) gives the data generator ``spawn_key + (0,)`` and filter
``name`` the generator ``spawn_key + (1, crc32(name))``, so a filter's draws do
not depend on which other filters run, and any run can be re-run alone.

Metrics over the successful runs (:func:`summarize`): ``RMSE_k =
sqrt(mean_runs e_k²)``, ARMSE = mean over ``k = 0 … 282`` of ``RMSE_k``,
terminal RMSE = ``RMSE_282``, the median time per run (and its interquartile range over
runs: run times are skewed by the first, compiling run and by stragglers), time per step =
median time per run / 282, mean number of mixtures (over runs and steps), and the fraction of
``(run, step)`` pairs whose NEES exceeds ``χ²⁻¹(0.9999, 7)`` (a ``NaN`` NEES,
i.e. a singular covariance, counts as exceeding); ``log_evidence``, the mean over runs of
the run's log marginal likelihood ``Σ_k log p(z_k | z_{1:k−1})`` (each run's in its
``filters[name]["log_evidence"]``), for model comparison.

Per-filter defaults (:data:`DEFAULT_OPTIONS`): PF ``ess_threshold = 5/7`` (the
reference resampled below 5000 of 7000 effective particles); PGM-DS/DU
``eps = 5, min_pts = 8``; PGM-DU UT ``α = 0.01, β = 2, κ = 0`` (the paper's);
GMF, EKF, UKF their own defaults. Python use::

    from gmfloc.studies.tricyclist import run_tricyclist_study, format_table

    report = run_tricyclist_study(["gmf", "pf"], n_particles=1000, n_runs=4, seed=1)
    print(format_table(report))

Crash-safe: ``run_tricyclist_study(..., checkpoint_dir="ck")`` writes each run to
``ck/`` as it finishes and, called again with the same arguments, loads those
runs instead of re-running them (:mod:`gmfloc.studies.montecarlo`); the study's
fingerprint (:func:`study_fingerprint`: filters, particles, resolved options,
gmfloc version) and ``runs``/``seed`` must match the checkpoint's.
"""

from __future__ import annotations

import functools
import os
import platform
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

import gmfloc
from gmfloc.errors import GmflocError, check_positive_int
from gmfloc.files import finite_or_none, floats
from gmfloc.filters.registry import check_setup, make_filter
from gmfloc.filters.registry import resolve_options as filters_resolve_options
from gmfloc.filters.run import run_filter
from gmfloc.metrics.pcrb import DEFAULT_TRAJECTORIES, pcrb
from gmfloc.models.protocol import wrap_angle
from gmfloc.models.tricyclist import DT, N_STEPS, P0, X0, Tricyclist
from gmfloc.numerics import kernels
from gmfloc.studies.common import (
    add_bound_ratios,
    bound_cell,
    bound_seed,
    data_seed,
    filter_seed,
    markdown_table,
)
from gmfloc.studies.montecarlo import StudyResult, default_workers, run_study

__all__ = [
    "ANGLE_STATES",
    "BOUND_TRAJECTORIES",
    "DEFAULT_FILTERS",
    "DEFAULT_OPTIONS",
    "FILTER_METRICS",
    "NEES_BOUND",
    "AllRunsFailed",
    "add_bound",
    "build_report",
    "describe_runs",
    "filter_seed",
    "format_table",
    "nees",
    "resolve_options",
    "run_tricyclist_study",
    "study_fingerprint",
    "summarize",
    "tricyclist_bound",
    "tricyclist_run",
    "validate_setup",
]

#: the filters of the paper's comparison (the CLI default)
DEFAULT_FILTERS = ("gmf", "pf", "pgm-ds", "pgm-du")

#: benchmark defaults per filter (override with ``options`` / ``--option``); PGM-DS runs
#: the reference code's update (``innovation="reference"``, ``R`` counted twice), the
#: filter the paper compares with
DEFAULT_OPTIONS: dict[str, dict[str, Any]] = {
    "pf": {"ess_threshold": 5.0 / 7.0},
    "pgm-ds": {"eps": 5.0, "min_pts": 8, "innovation": "reference"},
    "pgm-du": {"eps": 5.0, "min_pts": 8, "alpha": 0.01, "beta": 2.0, "kappa": 0.0},
}

#: indices of the angles θ, φ1, φ2 in the state: their errors are wrapped for the NEES
ANGLE_STATES = (2, 3, 4)

#: χ²⁻¹(0.9999, 7): the NEES consistency bound (``scipy.special.chdtri(7, 1e-4)``, written
#: out so that the command line starts without SciPy; a test checks the two agree)
NEES_BOUND = 29.877503909224902

#: the keys of each entry of ``report["filters"]``
FILTER_METRICS = (
    "terminal_rmse_m",
    "armse_m",
    "time_per_run_s",
    "time_per_run_iqr_s",
    "time_per_step_s",
    "mean_mixtures",
    "nees_exceed_frac",
    "log_evidence",
)


# --- set-up and validation -------------------------------------------------------
def resolve_options(
    filters: Sequence[str], overrides: Mapping[str, Mapping[str, Any]] | None = None
) -> dict[str, dict[str, Any]]:
    """The options each filter runs with: :data:`DEFAULT_OPTIONS` updated by ``overrides``
    (see :func:`gmfloc.filters.resolve_options`)."""
    return filters_resolve_options(filters, overrides, DEFAULT_OPTIONS)


def validate_setup(
    filters: Sequence[str],
    n_particles: int,
    options: Mapping[str, Mapping[str, Any]] | None = None,
) -> dict[str, dict[str, Any]]:
    """Check everything a run needs without running it; return the resolved options."""
    return check_setup(filters, n_particles, options, DEFAULT_OPTIONS, Tricyclist())


def nees(err: NDArray, covs: NDArray, rel_floor: float = 1e-12) -> NDArray:
    """``eᵀ P⁻¹ e`` per row: ``err`` ``(K, n)``, ``covs`` ``(K, n, n)`` → ``(K,)``.

    Solved through the eigen-decomposition of the symmetrised ``P``; ``NaN``
    where ``P`` or ``e`` is not finite or ``λ_min ≤ rel_floor · λ_max``.
    """
    err = np.asarray(err, dtype=float)
    covs = np.asarray(covs, dtype=float)
    out = np.full(err.shape[0], np.nan)
    fin = np.all(np.isfinite(covs), axis=(1, 2)) & np.all(np.isfinite(err), axis=1)
    if not fin.any():
        return out
    P = covs[fin]
    P = 0.5 * (P + np.swapaxes(P, 1, 2))
    lam, V = np.linalg.eigh(P)
    ok = (lam[:, 0] > rel_floor * lam[:, -1]) & (lam[:, -1] > 0)
    y = np.einsum("kij,ki->kj", V, err[fin])
    with np.errstate(divide="ignore", invalid="ignore"):
        val = np.sum(y * y / lam, axis=1)
    out[np.flatnonzero(fin)] = np.where(ok, val, np.nan)
    return out


# --- one run -----------------------------------------------------------------------
def tricyclist_run(
    run_index: int,
    seed_seq: np.random.SeedSequence,
    filters: Sequence[str],
    n_particles: int,
    options: Mapping[str, Mapping[str, Any]] | None = None,
) -> dict[str, Any]:
    """One Monte Carlo run of the tricyclist study (see the module docstring).

    Returns ``{"run": run_index, "filters": {name: {"pos_err": (283,),
    "nees": (283,), "n_components": (283,), "time_s": float}}}``. Any filter
    raising fails the whole run (every filter is compared on the same runs).
    """
    model = Tricyclist()
    data_rng = np.random.default_rng(data_seed(seed_seq))
    truth, zs = model.simulate(data_rng, noise=True)
    x0_hat = model.initial_mean(data_rng)
    options = options or {}
    K = N_STEPS
    out: dict[str, Any] = {}
    steps = [(zs[k], None) for k in range(1, K + 1)]
    for name in filters:
        filt = make_filter(
            name,
            model,
            n_particles=int(n_particles),
            rng=np.random.default_rng(filter_seed(seed_seq, name)),
            **dict(options.get(name, {})),
        )
        filt.initialize(x0_hat, P0)
        kernels.warm_up()  # not part of the timed loop
        m0, c0 = filt.estimate()  # k = 0: the belief right after initialize
        n0 = filt.n_components
        run = run_filter(filt, steps, warm_up=False)
        means = np.concatenate([m0[None], run.mean])
        covs = np.concatenate([c0[None], run.cov])
        ncomp = np.concatenate([np.array([n0], dtype=np.int64), run.n_components])
        elapsed = float(run.seconds.sum())
        err = truth - means
        err[:, ANGLE_STATES] = wrap_angle(err[:, ANGLE_STATES])
        out[name] = {
            "pos_err": np.hypot(err[:, 0], err[:, 1]),
            "nees": nees(err, covs),
            "n_components": ncomp,
            "time_s": float(elapsed),
            # Σ_k log p(z_k | z_{1:k−1}): the run's log marginal likelihood (model comparison)
            "log_evidence": float(np.nansum(run.log_evidence)),
        }
    return {"run": int(run_index), "filters": out}


# --- metrics -----------------------------------------------------------------------
def summarize(
    results: Sequence[Mapping[str, Any]],
    failures: Sequence[Mapping[str, Any]] = (),
) -> dict[str, Any]:
    """Metrics over the successful runs' results (each a :func:`tricyclist_run` dict).

    Returns ``{"filters": {name: {metric: value}}, "rmse_m": {name: [283]},
    "per_filter": {name: {"nees_exceed_frac_k", "nees_median_k", "mixtures_k",
    "time_s_runs"}}, "n_runs_ok", "failed_runs"}``. Non-finite numbers become
    ``None`` (JSON ``null``).
    """
    results = list(results)
    if not results:
        raise GmflocError("summarize: no successful run to summarise")
    names = list(results[0]["filters"])
    filters: dict[str, dict[str, float | None]] = {}
    rmse: dict[str, list[float | None]] = {}
    per: dict[str, dict[str, Any]] = {}
    for name in names:
        e = np.stack([r["filters"][name]["pos_err"] for r in results])  # (M, K+1)
        v = np.stack([r["filters"][name]["nees"] for r in results])
        c = np.stack([r["filters"][name]["n_components"] for r in results]).astype(float)
        t = np.array([r["filters"][name]["time_s"] for r in results])
        rmse_k = np.sqrt(np.mean(e * e, axis=0))
        exceed = ~(v <= NEES_BOUND)  # NaN (singular P̂) counts as exceeding
        q25, t_run, q75 = (float(q) for q in np.percentile(t, [25, 50, 75]))
        filters[name] = {
            "terminal_rmse_m": finite_or_none(float(rmse_k[-1])),
            "armse_m": finite_or_none(float(np.mean(rmse_k))),
            "time_per_run_s": t_run,
            "time_per_run_iqr_s": q75 - q25,
            "time_per_step_s": t_run / N_STEPS,
            "mean_mixtures": finite_or_none(float(np.mean(c))),
            "nees_exceed_frac": float(np.mean(exceed)),
            "log_evidence": finite_or_none(float(np.mean(
                [r["filters"][name].get("log_evidence", np.nan) for r in results]))),
        }
        rmse[name] = floats(rmse_k)
        # a NaN NEES (singular P̂) ranks as +inf: the median is inf (JSON null) when
        # more than half of the runs have a singular covariance at that step
        med = np.median(np.where(np.isnan(v), np.inf, v), axis=0)
        per[name] = {
            "nees_exceed_frac_k": floats(np.mean(exceed, axis=0)),
            "nees_median_k": floats(med),
            "nees_nan_frac": float(np.mean(np.isnan(v))),
            "mixtures_k": floats(np.mean(c, axis=0)),
            "time_s_runs": floats(t),
        }
    return {
        "filters": filters,
        "rmse_m": rmse,
        "per_filter": per,
        "n_runs_ok": len(results),
        "failed_runs": [dict(f) for f in failures],
    }


#: the true trajectories the bound's expectations are taken over (``tricyclist_bound``'s
#: default)
BOUND_TRAJECTORIES = DEFAULT_TRAJECTORIES


def tricyclist_bound(seed: int, n_trajectories: int | None = None) -> dict[str, Any]:
    """The posterior Cramér–Rao bound on the position (:func:`gmfloc.metrics.pcrb`) over
    the study's scenario: true trajectories from ``N(x0, P0)`` and the process noise, the
    bearings of every measured step. Returns ``{"rmse_m": [283], "terminal_m",
    "time_avg_m", "trajectories", "seed"}`` (``time_avg_m``: the mean over ``k = 0 … 282``,
    as ARMSE). Generator: :func:`~gmfloc.studies.common.bound_seed` of ``SeedSequence(seed)``,
    i.e. ``SeedSequence(seed, spawn_key=(2³¹ − 1,))``."""
    n_trajectories = BOUND_TRAJECTORIES if n_trajectories is None else int(n_trajectories)
    rng = np.random.default_rng(bound_seed(np.random.SeedSequence(int(seed))))
    r = pcrb(Tricyclist(), X0, P0, N_STEPS, rng, n_trajectories=n_trajectories).rmse([0, 1])
    return {"rmse_m": floats(r), "terminal_m": float(r[-1]), "time_avg_m": float(np.mean(r)),
            "trajectories": int(n_trajectories), "seed": int(seed)}


def add_bound(report: dict[str, Any], bound: Mapping[str, Any]) -> dict[str, Any]:
    """``report`` with ``bound`` (:func:`tricyclist_bound`) and each filter's
    ``terminal_x_bound`` / ``armse_x_bound`` (its RMSE over the bound's)."""
    report["bound"] = dict(bound)
    for m in report["filters"].values():
        add_bound_ratios(m, bound["terminal_m"], bound["time_avg_m"])
    return report


def build_report(
    study: StudyResult,
    filters: Sequence[str],
    n_particles: int,
    options: Mapping[str, Mapping[str, Any]],
    workers: int | None,
) -> dict[str, Any]:
    """The study's JSON report: ``{"config", "filters", "rmse_m", "per_filter",
    "n_runs_ok", "failed_runs"}`` (see :func:`summarize`)."""
    summary = summarize([r for _, r in study.ok], study.failures)
    config = {
        "benchmark": "tricyclist",
        "filters": list(filters),
        "particles": int(n_particles),
        "runs": study.n_runs,
        "seed": study.master_seed,
        "workers": workers,
        "workers_used": study.workers,
        "backend": study.backend,
        "scheduler": study.scheduler,
        "options": {k: dict(v) for k, v in options.items()},
        "n_steps": N_STEPS,
        "dt_s": DT,
        "nees_bound": NEES_BOUND,
        "study_wall_s": study.wall_s,
        "gmfloc_version": gmfloc.__version__,
        "python_version": platform.python_version(),
        "numpy_version": np.__version__,
        "platform": platform.platform(),
        "machine_cpu_count": os.cpu_count(),
        "command": None,
    }
    return {"config": config, **summary}


def study_fingerprint(
    filters: Sequence[str], n_particles: int, options: Mapping[str, Mapping[str, Any]]
) -> dict[str, Any]:
    """What a tricyclist study's results depend on besides runs and seed (JSON-able):
    the checkpoint fingerprint (``options``: the resolved ones, :func:`validate_setup`)."""
    return {
        "benchmark": "tricyclist",
        "filters": list(filters),
        "particles": int(n_particles),
        "options": {k: dict(v) for k, v in options.items()},
        "gmfloc_version": gmfloc.__version__,
    }


def run_tricyclist_study(
    filters: Sequence[str] = DEFAULT_FILTERS,
    n_particles: int = 7000,
    n_runs: int = 100,
    seed: int = 42,
    workers: int | None = None,
    scheduler: str | None = None,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    progress: bool = True,
    on_failure=None,
    checkpoint_dir: str | os.PathLike | None = None,
    checkpoint_meta: Any = None,
    bound: bool = False,
) -> dict[str, Any]:
    """Validate, run the study on the harness and return :func:`build_report`'s dict.

    ``bound``: add the posterior Cramér–Rao bound (:func:`tricyclist_bound`, seeded by
    ``seed``; :func:`add_bound`).

    ``checkpoint_dir``: write each finished run there and resume from the runs
    already there (``checkpoint_meta``: free JSON data kept in its manifest).
    Raises :class:`GmflocError` for bad input or a checkpoint of another study
    (before any run) or when no run succeeded (``failed_runs`` in the message).
    """
    filters = list(filters)
    check_positive_int("runs", n_runs)
    if workers is not None:
        check_positive_int("workers", workers)
    resolved = validate_setup(filters, n_particles, options)
    run_fn = functools.partial(
        tricyclist_run, filters=tuple(filters), n_particles=int(n_particles), options=resolved
    )
    study = run_study(
        run_fn,
        n_runs,
        seed,
        workers=workers if workers is not None else default_workers(),
        scheduler=scheduler,
        progress=progress,
        desc="tricyclist runs",
        on_failure=on_failure,
        checkpoint_dir=checkpoint_dir,
        fingerprint=study_fingerprint(filters, n_particles, resolved),
        checkpoint_meta=checkpoint_meta,
    )
    if study.n_ok == 0:
        raise AllRunsFailed(study)
    report = build_report(study, filters, n_particles, resolved, workers)
    return add_bound(report, tricyclist_bound(seed)) if bound else report


class AllRunsFailed(GmflocError):
    """No run succeeded; ``study`` holds the failures."""

    def __init__(self, study: StudyResult) -> None:
        self.study = study
        super().__init__(f"all {len(study.failures)} runs failed")


# --- presentation ------------------------------------------------------------------
_COLUMNS = (
    ("filter", None),
    ("terminal RMSE (m)", "terminal_rmse_m"),
    ("ARMSE (m)", "armse_m"),
    ("time/run (s): median (IQR)", "time_per_run_s"),
    ("time/step (ms)", "time_per_step_s"),
    ("mixtures", "mean_mixtures"),
    ("NEES>99.99%¹", "nees_exceed_frac"),
)

#: the footnote under :func:`format_table`
TABLE_FOOTNOTE = (
    "¹ the share of (run, step) pairs whose NEES exceeds χ²⁻¹(0.9999, 7) = 29.88, the bound "
    "a consistent filter exceeds with probability 10⁻⁴ (a singular covariance counts as "
    "exceeding). Times: the median over runs, its interquartile range in brackets; "
    "time/step = median time/run ÷ 282."
)


def _fmt(key: str, value: float | None) -> str:
    if value is None:
        return "nan"
    if key == "time_per_step_s":
        return f"{1e3 * value:.3f}"
    if key == "time_per_run_s":
        return f"{value:.3f}"
    if key == "mean_mixtures":
        return f"{value:.1f}"
    if key == "nees_exceed_frac":
        return f"{100 * value:.2f}%"
    return f"{value:.4f}"


#: the footnote of the "× bound" column (a report with the bound)
BOUND_FOOTNOTE = (
    "² the filter's terminal RMSE / ARMSE over the posterior Cramér–Rao bound's (row PCRB: "
    "the bound on the position RMSE, gmfloc.metrics.pcrb, {trajectories} true trajectories)."
)


def format_table(report: Mapping[str, Any]) -> str:
    """The report's per-filter metrics as an aligned markdown table; with the bound
    (:func:`add_bound`) a "× bound" column and a PCRB row."""
    bound = report.get("bound")
    rows = [[title for title, _ in _COLUMNS] + (["× bound²"] if bound else [])]
    for name, m in report["filters"].items():
        cells = [_fmt(key, m[key]) for _, key in _COLUMNS[1:]]
        if m.get("time_per_run_iqr_s") is not None:
            cells[2] += f" ({m['time_per_run_iqr_s']:.3f})"
        if bound:
            cells.append(bound_cell(m))
        rows.append([name, *cells])
    if bound:
        rows.append(["PCRB", f"{bound['terminal_m']:.4f}", f"{bound['time_avg_m']:.4f}"]
                    + [""] * (len(_COLUMNS) - 3) + ["1 / 1"])
    notes = TABLE_FOOTNOTE + ("\n" + BOUND_FOOTNOTE.format(**bound) if bound else "")
    return markdown_table(rows) + "\n\n" + notes


def describe_runs(report: Mapping[str, Any]) -> str:
    """One line: runs, particles, seed, failures."""
    c = report["config"]
    failed = len(report.get("failed_runs", []))
    extra = f", {failed} failed" if failed else ""
    return (
        f"tricyclist: {report['n_runs_ok']}/{c['runs']} runs ok{extra}, N = {c['particles']}, "
        f"seed {c['seed']}, {c['backend']} backend, study wall time {c['study_wall_s']:.1f} s"
    )
