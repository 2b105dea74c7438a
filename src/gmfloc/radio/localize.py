"""Localising one radio source from one robot's track: priors, presets, the filter loop.

**The loop** (:func:`localize_track`). A robot's rows ``(t_k, p_k, z_k)`` (SLAM
position, SNR or NaN) are steps ``k = 1 … K`` of the :class:`~gmfloc.models.RadioSNR`
model: ``predict(k)`` (the source's random walk, ``Q`` per row), then
``update(k, z_k, context=p_k)`` when there is a reading (none: predict only), then
``estimate()`` — :func:`gmfloc.filters.run_filter`, whose loop body
:func:`gmfloc.filters.filter_step` the online :class:`~gmfloc.radio.tracking.Tracker`
also runs. It records per step the estimate and its
covariance, the error ``‖ŝ_k − s‖`` when the truth ``s`` is known, the number of
mixture components, and the wall time of the iteration (predict + update +
estimate; ``time.perf_counter``).

**Priors.** :func:`position_prior` is the one rule for a robot that knows nothing
of the source: ``N(p_1, prior_std² I)`` around the robot's first position, with
``prior_std = 30 m`` (:data:`PRIOR_STD_M`) — the paper's robots start "without
utilizing any prior information". :func:`prior_for` takes a log's side-file
``prior`` (``{"mean", "cov"}``: the simulator writes the allowed exploration
area's centre and half-extents as 1σ) when there is one, else that rule.

**Sensible ranges.** A prior is refused (:class:`GmflocError` naming the problem,
before any filter runs) unless it is physically sensible: ``prior_std`` in
``[0.001, 1e7]`` m (:data:`PRIOR_STD_RANGE_M`), every ``|mean|`` entry of the
position at most ``1e7`` m (:data:`MAX_ABS_POSITION_M`), the covariance finite,
symmetric and positive definite with every eigenvalue of the position block in
``[1e-6, 1e14]`` m² (the std range squared) — :func:`check_prior`. A track is refused
by :func:`localize_track` when a position is beyond ``1e7`` m or a reading beyond
``1000`` dB (:data:`MAX_ABS_SNR_DB`): values no robot or radio produces, that the
filters cannot compute with.

**Seeds.** :func:`track_rng` is the generator of one named thing (a robot, a
robot's filter …) under a user's integer seed: the same whatever else is run.

**The search area** (:func:`check_area`, :func:`default_area`, :func:`area_for`). A box
``(xmin, ymin, xmax, ymax)`` m the source is known to be in: the filter's state is
bounded by it (``filt.set_bounds``: the prior is drawn inside it, components or
particles that leave it are projected back, and the estimate never leaves it). When
none is given: the log's side-file ``area``, else the simulator's exploration area
(its ``prior``: centre ± the 1σ half-extents), else :func:`default_area` — the walked
path's bounding box grown on every side by ``max(20 m, 50 % of its diagonal)``
(:data:`AREA_MARGIN_M`, :data:`AREA_MARGIN_FRACTION`), so that a radio 10 m beyond
the path's end is still inside.

**Recovery** (:class:`Recovery`, on by default). A filter that has become certain of
a wrong place (a collapsed covariance, a source that moved) predicts the new readings
badly. Each reading's predictive score ``q_k = Φ⁻¹(F_k(z_k))``
(:func:`gmfloc.radio.guard.predictive_score`: ``F_k`` the predictive distribution
function under the belief before the update) is ``N(0, 1)`` for an honest filter,
however sharp its belief; a CUSUM of the log-likelihood ratio that the scores have
variance ``ratio`` rather than 1 fires at ``threshold`` nats (after ``warmup`` readings,
at most once every ``cooldown``) — a *suspicion*: a stretch of path whose shadowing the
model gets wrong does the same — and the lowest-weight ``max_fraction`` of the
components are re-drawn from the area prior (:func:`area_prior`: centre, half-extents
as 1σ) by ``filt.rejuvenate`` with ``weight`` (5 %) of the weight between them, doubled
for each firing that follows the last within ``2 · cooldown`` readings. A *change* — the
tempering's change test (:meth:`gmfloc.radio.tempering.Tempering.changed`: the readings
at revisited places differ from those taken there before) — re-draws them from the last
``window`` readings' own posterior (:func:`gmfloc.radio.guard.window_posterior`; the
tempering has forgotten its cells, so the readings count afresh) with their posterior
probability as weight: the Bayes factor ``B`` of the window's readings under that
alternative (the source anywhere in the area) against the belief
(:func:`gmfloc.radio.guard.belief_log_evidence`) turns the escalating weight ``π`` into
``π B / (π B + 1 − π)``, kept within ``[π, max_weight]`` (``max_weight`` = 0.9:
:meth:`gmfloc.radio.guard.Recovery.change_weight`). Each is reported (``recovered``
per step, ``recoveries`` in the summary).

**Tempering** (on by default): each reading's ``R`` is multiplied by its
:func:`gmfloc.radio.tempering.reading_scales` ``r_scale``, so that the result does not
depend on the logging rate (:mod:`gmfloc.radio.tempering`).

**Presets** (:data:`DEFAULT_OPTIONS`, used by ``gmfloc radio localize | track |
bench``): PGM-DS/DU at the paper's DBSCAN and UT settings; GMF with
``resample="ess"``, ``mean_noise=False``, ``weight_cov="S"`` — a documented
departure from the paper's GMF (:data:`PAPER_GMF`), justified by the ablations in
``docs/results/radio_ablations.md``.
"""

from __future__ import annotations

import math
import numbers
import zlib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import GmflocError
from gmfloc.files import finite_or_none, floats
from gmfloc.filters import check_setup, make_filter
from gmfloc.models.offset import WithOffset
from gmfloc.models.radio import RadioSNR
from gmfloc.numerics import kernels
from gmfloc.radio.guard import (
    AREA_MARGIN_FRACTION,
    AREA_MARGIN_M,
    Guard,
    Recovery,
    area_prior,
    default_area,
)
from gmfloc.radio.logs import RadioLog, Track
from gmfloc.radio.tempering import Tempering

__all__ = [
    "AREA_MARGIN_FRACTION",
    "AREA_MARGIN_M",
    "DEFAULT_OPTIONS",
    "MAX_ABS_POSITION_M",
    "MAX_ABS_SNR_DB",
    "PAPER_GMF",
    "PAPER_PGM",
    "PRIOR_STD_M",
    "PRIOR_STD_RANGE_M",
    "Guard",
    "Recovery",
    "area_for",
    "area_prior",
    "check_area",
    "check_prior",
    "check_prior_std",
    "check_track",
    "default_area",
    "filter_iterations",
    "iteration_times",
    "localize_track",
    "log_evidence_total",
    "position_prior",
    "prior_for",
    "summarize_localization",
    "track_rng",
    "validate_setup",
]

#: PGM: the paper's settings (Section V), DBSCAN minPts = 4, eps = 1.0 m, UT α = 0.001, β = 2, κ =
#: 0, except that DBSCAN's noise points form one more component (``noise="component"``): on a log's
#: kilometre-wide cloud eps = 1 m clusters a few dense spots, and the paper's rule (drop the rest)
#: made the belief sure of them — on the real data sets coverage95 0.41 → 0.94 (Daniş, PGM-DS),
#: docs/results/real.md. The simulated study keeps the paper's rule (:data:`PAPER_PGM`). GMF:
#: resampling when N_eff < N/2 instead of after every reading, the classic Gaussian-sum mean
#: propagation and the S-weights — not the paper's defaults: in this simulator the paper-literal
#: GMF is second to the PF in ``nlos`` (10.75 vs 9.19 m), this one is the best filter in both
#: scenarios (docs/results/radio.md and radio_ablations.md; ``--option gmf.resample=always --option
#: gmf.mean_noise=true --option gmf.weight_cov=R`` gives the paper's GMF back).
PAPER_GMF: dict[str, Any] = {"resample": "always", "mean_noise": True, "weight_cov": "R"}
DEFAULT_OPTIONS: dict[str, dict[str, Any]] = {
    "gmf": {"resample": "ess", "mean_noise": False, "weight_cov": "S"},
    "pgm-ds": {"eps": 1.0, "min_pts": 4, "noise": "component"},
    "pgm-du": {"eps": 1.0, "min_pts": 4, "alpha": 0.001, "beta": 2.0, "kappa": 0.0,
               "noise": "component"},
}
#: GMF on the map-aware model (:class:`~gmfloc.models.walls.WithWalls`): narrow components
#: (bandwidth 0.05 instead of N^(−1/5)) — the EKF step moves a wide component along the range
#: to explain a wall's loss (nlos, N = 1000: 3.41 → 2.83 m; los 2.11 → 2.24 m;
#: scripts/walls_bandwidth.py, docs/radio.md)
WALLS_GMF: dict[str, Any] = {"bandwidth": 0.05}
#: The paper's PGM rule for DBSCAN's noise points (they take no part), which the simulated
#: los/nlos study (:func:`gmfloc.studies.radio.run_radio_bench`) keeps: the paper's
#: experiment, in a building where eps = 1 m fits the cloud
PAPER_PGM: dict[str, dict[str, Any]] = {"pgm-ds": {"noise": "drop"}, "pgm-du": {"noise": "drop"}}

#: prior standard deviation (m) around the first robot position when a log has no prior
PRIOR_STD_M = 30.0
#: the allowed prior standard deviations (m): a millimetre to ten thousand kilometres
PRIOR_STD_RANGE_M = (1e-3, 1e7)
#: largest accepted ``|x|``, ``|y|`` (m) of a position or a prior mean and ``|snr|`` (dB) of
#: a reading: beyond any robot's world and any radio, and small enough that a value the
#: filters cannot represent never reaches them
MAX_ABS_POSITION_M = 1e7
MAX_ABS_SNR_DB = 1e3


# --- set-up ------------------------------------------------------------------------
def validate_setup(
    filters: Sequence[str],
    n_particles: int,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    model: Any = None,
) -> dict[str, dict[str, Any]]:
    """Check filters, particle count and options on the radio model (default
    ``RadioSNR()``); return the options each filter runs with: :data:`DEFAULT_OPTIONS`
    (with :data:`WALLS_GMF` on a map-aware model, wrapped or not) updated by ``options``
    (:func:`gmfloc.filters.check_setup`)."""
    defaults = DEFAULT_OPTIONS
    inner = model
    while getattr(inner, "base", None) is not None:  # under the offset / loss wrappers
        inner = inner.base
    if getattr(inner, "walls", None) is not None:
        defaults = {**DEFAULT_OPTIONS, "gmf": {**DEFAULT_OPTIONS["gmf"], **WALLS_GMF}}
    return check_setup(filters, n_particles, options, defaults, model or RadioSNR())


def check_prior_std(prior_std: object) -> float:
    """``prior_std`` as a float if it is a real number (not a boolean) in
    :data:`PRIOR_STD_RANGE_M`, else a :class:`GmflocError`."""
    lo, hi = PRIOR_STD_RANGE_M
    if isinstance(prior_std, bool) or not isinstance(prior_std, numbers.Real) or not (
        math.isfinite(prior_std) and lo <= prior_std <= hi
    ):
        raise GmflocError(f"prior_std: expected a number of metres in [{lo:g}, {hi:g}], "
                          f"got {prior_std!r}")
    return float(prior_std)


def _check_mean(name: str, mean: NDArray) -> None:
    if not np.all(np.isfinite(mean)) or np.max(np.abs(mean), initial=0.0) > MAX_ABS_POSITION_M:
        raise GmflocError(f"{name}: expected finite coordinates with |x|, |y| <= "
                          f"{MAX_ABS_POSITION_M:g} m, got {floats(mean)}")


def check_prior(mean: ArrayLike, cov: ArrayLike, n: int = 2) -> tuple[NDArray, NDArray]:
    """``(mean (n,), cov (n, n))`` as float arrays if they are a sensible prior (module
    docstring: the first two entries are the position), else a :class:`GmflocError`
    naming the problem."""
    try:
        m = np.array(mean, dtype=float)
        P = np.array(cov, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise GmflocError(f"prior: expected numbers, got mean {mean!r}, cov {cov!r}") from None
    if m.shape != (n,) or P.shape != (n, n):
        raise GmflocError(f"prior: expected a mean ({n},) and a covariance ({n}, {n}), got "
                          f"shapes {m.shape} and {P.shape}")
    _check_mean("prior mean", m[:2])
    if not np.all(np.isfinite(P)):
        raise GmflocError("prior covariance: contains NaN or inf")
    scale = max(1.0, float(np.max(np.abs(P))))
    if not np.allclose(P, P.T, rtol=1e-9, atol=1e-12 * scale):
        raise GmflocError(f"prior covariance: expected a symmetric matrix, got {P.tolist()}")
    P = 0.5 * (P + P.T)
    lam = np.linalg.eigvalsh(P)
    lo, hi = (v**2 for v in PRIOR_STD_RANGE_M)
    if lam[0] <= 0:
        raise GmflocError(f"prior covariance: expected a positive definite matrix, got "
                          f"{P.tolist()} (smallest eigenvalue {lam[0]:.3g})")
    pos = np.linalg.eigvalsh(P[:2, :2])
    if pos[0] < lo or pos[-1] > hi:
        raise GmflocError(f"prior covariance: the position's variances must lie in "
                          f"[{lo:g}, {hi:g}] m² (eigenvalues {pos[0]:.3g}, {pos[-1]:.3g})")
    return m, P


def check_track(track: Track) -> None:
    """A :class:`GmflocError` if ``track`` has no rows, no reading, or a position or
    reading beyond :data:`MAX_ABS_POSITION_M` / :data:`MAX_ABS_SNR_DB`."""
    if len(track) == 0:
        raise GmflocError(f"robot {track.robot!r}: the track has no rows")
    if track.n_readings == 0:
        raise GmflocError(f"robot {track.robot!r}: no readings at all (every snr is empty)")
    far = ~(np.abs(track.xy) <= MAX_ABS_POSITION_M).all(axis=1)
    if far.any():
        i = int(np.argmax(far))
        raise GmflocError(f"robot {track.robot!r}: position {floats(track.xy[i])} at t = "
                          f"{track.t[i]:g} s is out of range (|x|, |y| <= "
                          f"{MAX_ABS_POSITION_M:g} m)")
    loud = np.abs(np.where(np.isfinite(track.snr), track.snr, 0.0)) > MAX_ABS_SNR_DB
    if loud.any():
        i = int(np.argmax(loud))
        raise GmflocError(f"robot {track.robot!r}: reading {track.snr[i]:g} dB at t = "
                          f"{track.t[i]:g} s is out of range (|snr| <= {MAX_ABS_SNR_DB:g} dB)")


def position_prior(
    first_xy: ArrayLike, prior_std: float = PRIOR_STD_M
) -> tuple[NDArray, NDArray]:
    """``N(p_1, prior_std² I)``: mean ``(2,)`` the robot's first position ``first_xy``,
    covariance ``(2, 2)``; :class:`GmflocError` for a bad ``prior_std`` or a position
    beyond :data:`MAX_ABS_POSITION_M`."""
    std = check_prior_std(prior_std)
    try:
        mean = np.array(first_xy, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise GmflocError(f"first_xy: expected (x, y), got {first_xy!r}") from None
    if mean.shape != (2,):
        raise GmflocError(f"first_xy: expected (x, y), got shape {mean.shape}")
    _check_mean("prior mean", mean)
    return mean, std**2 * np.eye(2)


def prior_for(
    log: RadioLog, track: Track, prior_std: float = PRIOR_STD_M
) -> tuple[NDArray, NDArray]:
    """The filters' prior ``(mean (2,), cov (2, 2))`` for ``track``: ``log``'s side-file
    prior of the track's source (``priors``) or ``prior`` when it has one, else
    :func:`position_prior` of the track's first row."""
    check_prior_std(prior_std)  # refused even where the side file's prior is used
    prior = (log.meta.get("priors") or {}).get(track.source) or log.meta.get("prior")
    if isinstance(prior, Mapping) and "mean" in prior and "cov" in prior:
        try:
            return check_prior(prior["mean"], prior["cov"])
        except GmflocError as exc:
            raise GmflocError(f"the log's side-file prior: {exc}") from None
    if len(track) == 0:
        raise GmflocError(f"robot {track.robot!r}: the track has no rows")
    return position_prior(track.xy[0], prior_std)


def track_rng(seed: int, *names: str) -> np.random.Generator:
    """The generator of one named thing under the integer ``seed``:
    ``SeedSequence([seed, crc32(names[0]), crc32(names[1]), …])``. It depends on
    ``seed`` and ``names`` only — not on which other robots or filters are run."""
    key = [zlib.crc32(name.encode()) for name in names]
    return np.random.default_rng(np.random.SeedSequence([int(seed), *key]))


# --- the search area -----------------------------------------------------------------
def check_area(area: object) -> NDArray:
    """``area`` ``(xmin, ymin, xmax, ymax)`` m as a float array ``(4,)`` if it is a
    finite box with ``xmin < xmax``, ``ymin < ymax`` within :data:`MAX_ABS_POSITION_M`,
    else a :class:`GmflocError`."""
    try:
        a = np.array(area, dtype=float).reshape(-1)
    except (TypeError, ValueError, OverflowError):
        raise GmflocError(f"area: expected xmin, ymin, xmax, ymax, got {area!r}") from None
    if a.shape != (4,) or not np.all(np.isfinite(a)):
        raise GmflocError(f"area: expected four finite numbers xmin, ymin, xmax, ymax, got "
                          f"{area!r}")
    if np.max(np.abs(a)) > MAX_ABS_POSITION_M:
        raise GmflocError(f"area: expected |x|, |y| <= {MAX_ABS_POSITION_M:g} m, got "
                          f"{floats(a)}")
    if not (a[0] < a[2] and a[1] < a[3]):
        raise GmflocError(f"area: expected xmin < xmax and ymin < ymax, got {floats(a)}")
    return a


def area_for(log: RadioLog | None, track: Track, area: object = None) -> NDArray:
    """The search area of ``track``: ``area`` when given, else the log's side-file
    ``area``, else its simulator ``prior`` (centre ± 1σ), else :func:`default_area`."""
    if area is not None:
        return check_area(area)
    meta = {} if log is None else log.meta
    if meta.get("area") is not None:
        try:
            return check_area(meta["area"])
        except GmflocError as exc:
            raise GmflocError(f"the log's side-file area: {exc}") from None
    prior = meta.get("prior")
    if isinstance(prior, Mapping) and "mean" in prior and "cov" in prior:
        m, P = check_prior(prior["mean"], prior["cov"])
        half = np.sqrt(np.diag(P))
        return check_area(np.concatenate([m - half, m + half]))
    return default_area(track.xy)


# --- one track ---------------------------------------------------------------------
def localize_track(
    track: Track,
    filter_name: str,
    n_particles: int,
    rng: np.random.Generator | None,
    prior: tuple[NDArray, NDArray],
    model: RadioSNR | WithOffset | None = None,
    options: Mapping[str, Any] | None = None,
    capture_steps: Sequence[int] = (),
    *,
    area: ArrayLike | None = None,
    recovery: bool | Recovery = True,
    tempering: bool | Tempering = True,
    z: ArrayLike | None = None,
) -> dict[str, Any]:
    """Run one filter over one robot's track (see the module docstring).

    ``model`` may be a :class:`~gmfloc.models.offset.WithOffset` radio model (the
    prior then has 3 entries: position and SNR offset). The track and the prior are
    checked first (:func:`check_track`, :func:`check_prior`): bad ones raise
    :class:`GmflocError` before the filter runs. ``area`` the search area
    ``(xmin, ymin, xmax, ymax)`` m (``None``: :func:`default_area` of the track);
    ``recovery`` and ``tempering`` ``True`` (the defaults), ``False`` (off) or the
    object to use; ``z`` (K,) the robot's heights (m), default the track's own
    (``track.z``, a log's ``z`` column; ``None`` there: 2-D distances).

    Returns ``{"mean" (K, 2), "cov" (K, 2, 2), "error" (K,) or None,
    "n_components" (K,), "iter_s" (K,), "measured" (K,) bool, "beliefs"
    {step: Mixture}, "offset" (K,) dB or None, "recovered" (K,) bool, "r_scale" (K,),
    "log_evidence" (K,) (``log p(z_k | z_{1:k−1})`` of each reading, NaN without one),
    "area" (4,)}`` — ``beliefs`` for the 1-based steps in ``capture_steps``,
    ``offset`` the offset estimate with ``WithOffset``.
    """
    model = model or RadioSNR()
    filt = make_filter(filter_name, model, n_particles=int(n_particles), rng=rng,
                       **dict(options or {}))
    check_track(track)
    try:
        prior = check_prior(*prior, n=model.n)
    except (TypeError, ValueError) as exc:
        raise GmflocError(f"robot {track.robot!r}: {exc}") from None
    box = check_area(area) if area is not None else default_area(track.xy)
    rec = (Recovery() if recovery is True else recovery) or None
    temp = (Tempering() if tempering is True else tempering) or None
    guard = Guard(filt, box, rec, temp)
    # the receiver heights: ``z`` when given, else the track's own (a log's ``z`` column)
    pos = track.positions if z is None else np.column_stack([track.xy, np.asarray(z, float)])
    measured = np.isfinite(track.snr)
    K, n = len(track), model.n
    means, covs = np.empty((K, n)), np.empty((K, n, n))
    seconds, ncomp = np.empty(K), np.empty(K, np.int64)
    recovered, scales = np.zeros(K, bool), np.ones(K)
    evidence = np.full(K, np.nan)  # log p(z_k | z_{1:k−1}) of each reading (tempered)
    wanted = {int(s) for s in capture_steps}
    beliefs = {}
    guard.start(prior, pos[0])
    kernels.warm_up()
    for i in range(K):
        zi = float(track.snr[i]) if measured[i] else None
        means[i], covs[i], seconds[i], recovered[i], scales[i] = guard.step(
            i + 1, float(track.t[i]), zi, pos[i])
        ncomp[i] = filt.n_components
        evidence[i] = filt.log_evidence if measured[i] else np.nan
        if i + 1 in wanted:
            beliefs[i + 1] = filt.belief.copy()
    mean = means[:, :2].copy()  # the position (the state may add an offset)
    cov = covs[:, :2, :2].copy()
    offset = means[:, model.offset_index].copy() if isinstance(model, WithOffset) else None
    error = None
    if track.source_xy is not None:
        error = np.linalg.norm(mean - track.source_xy[None, :2], axis=1)
    return {
        "mean": mean,
        "cov": cov,
        "error": error,
        "n_components": ncomp,
        "iter_s": seconds,
        "measured": measured,
        "beliefs": beliefs,
        "offset": offset,
        "recovered": recovered,
        "r_scale": scales,
        "log_evidence": evidence,
        "area": box,
    }


def filter_iterations(res: Mapping[str, Any]) -> NDArray:
    """The wall times (s) of the steps of a :func:`localize_track` result where the
    filter ran on a reading: rows with a reading that tempering did not merge (a merged
    row, ``r_scale = inf``, only repeats the last estimate and takes no filter time)."""
    stepped = res["measured"] & np.isfinite(res.get("r_scale", np.ones(len(res["measured"]))))
    return res["iter_s"][stepped]


def log_evidence_total(res: Mapping[str, Any]) -> float:
    """The log marginal likelihood ``Σ_k log p(z_k | z_{1:k−1})`` (nats) of the readings of
    a :func:`localize_track` result (steps without a reading contribute nothing)."""
    return float(np.nansum(res["log_evidence"]))


def iteration_times(seconds: ArrayLike) -> dict[str, float | None]:
    """``{"iteration_time_s", "iteration_time_iqr_s"}``: the median and interquartile range
    of step times (s), as every table reports them (a slow first step — a compilation, a
    cold cache — skews a mean); ``None`` for no steps."""
    it = np.asarray(seconds, dtype=float).reshape(-1)
    if not it.size:
        return {"iteration_time_s": None, "iteration_time_iqr_s": None}
    q25, q50, q75 = np.percentile(it, [25, 50, 75])
    return {"iteration_time_s": finite_or_none(float(q50)),
            "iteration_time_iqr_s": finite_or_none(float(q75 - q25))}


def summarize_localization(res: Mapping[str, Any]) -> dict[str, Any]:
    """The scalar figures of one :func:`localize_track` result (JSON-able;
    ``iteration_time_s`` / ``iteration_time_iqr_s`` the median / interquartile range of
    :func:`filter_iterations`)."""
    err = res["error"]
    measured = res["measured"]
    it = filter_iterations(res)
    return {
        "steps": int(res["mean"].shape[0]),
        "readings": int(measured.sum()),
        "mean_error_m": None if err is None else finite_or_none(float(np.mean(err))),
        "final_error_m": None if err is None else finite_or_none(float(err[-1])),
        **iteration_times(it),
        "mean_mixtures": float(np.mean(res["n_components"])),
        **({"log_evidence": finite_or_none(log_evidence_total(res))}
           if "log_evidence" in res else {}),
        "final_estimate": floats(res["mean"][-1]),
        "recoveries": int(np.sum(res.get("recovered", 0))),
        **({"area": floats(res["area"])} if res.get("area") is not None else {}),
    }
