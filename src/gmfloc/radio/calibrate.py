"""Fitting the bimodal log-linear SNR model to readings with a known source.

Data: distances ``d_j = max(‖s − p_j‖, d_min)`` (m) between the source and the
robot at each reading (3-D for a log with the receivers' heights ``z``: ``‖s −
p_j‖² = ‖s − p_xy,j‖² + (z_j − source_height)²``, the radio model's geometry), the
readings ``z_j`` (dB) and, when known (a simulator), whether each reading was in line of
sight.

- :func:`fit_log_distance` — least squares of ``z = p1 · log10 d + p2``:
  ``[p1, p2] = argmin Σ (z_j − p1 log10 d_j − p2)²``, with the residual
  standard deviation.
- :func:`fit_threshold` — ``d_th`` maximising the bimodal likelihood
  ``Σ_j log(π_LOS(d_j) N(z_j; ẑ_LOS, σ²) + π_NLOS(d_j) N(z_j; ẑ_NLOS, σ²))``
  over a grid of candidate distances, the branch lines held fixed.
- :func:`fit_radio_model` — both: per-branch least squares when LOS labels are
  given, else EM on the two-branch mixture regression (E-step: responsibilities
  ``γ_j ∝ π_b N(z_j; ẑ_b, σ_b²)``; M-step: weighted least squares per branch),
  then ``d_th``. Returns the :class:`~gmfloc.models.RadioSNR` parameters.
- :func:`fit_noise_levels` — ``R_min``/``R_max`` of the adaptive noise from the
  residual spread of the strong / weak readings.
- :func:`calibrate_log` — all of it on a log with known sources (the readings'
  distances by :func:`source_distances`): the model file of
  ``gmfloc radio calibrate``.
- :func:`scale_warning` — readings that no distance in the area explains under a model.
- :data:`GENERIC_MODEL`, :func:`unknown_radio`, :func:`unknown_radio_prior` — a log
  with nothing to calibrate on: a textbook line whose intercept (the offset ``b``) and
  slope change ``a`` are both states, ``WithOffset(WithSlope(RadioSNR(**GENERIC_MODEL)))``,
  the offset's prior centred on what the first readings say (their median) at the prior's
  1σ distance.

Memory is linear in the number of readings ``J`` with a small constant (about
150 bytes a reading at the peak, whatever the number of ``d_th`` candidates):
the least squares use the weighted sums of the normal equations (``x`` centred)
rather than a ``(J, 2)`` design matrix, and the threshold scan sorts the
readings by distance once and takes every candidate's likelihood from one
cumulative sum, never a ``(candidates, J)`` array.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import GmflocError
from gmfloc.models.offset import WithOffset
from gmfloc.models.radio import DEFAULTS, RadioSNR
from gmfloc.models.slope import WithSlope
from gmfloc.radio.logs import RadioLog

__all__ = [
    "GENERIC_FIRST_READINGS",
    "GENERIC_MODEL",
    "GENERIC_OFFSET_STD",
    "calibrate_log",
    "first_readings",
    "fit_log_distance",
    "fit_noise_levels",
    "fit_radio_model",
    "fit_threshold",
    "scale_warning",
    "source_distances",
    "source_offsets",
    "unknown_radio",
    "unknown_radio_prior",
]


def _data(d: ArrayLike, z: ArrayLike, d_min: float) -> tuple[NDArray, NDArray]:
    d = np.asarray(d, dtype=float).reshape(-1)
    z = np.asarray(z, dtype=float).reshape(-1)
    if d.shape != z.shape:
        raise GmflocError(f"d and z: expected the same length, got {d.shape} and {z.shape}")
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(z))):
        raise GmflocError("d and z: expected finite numbers (drop the missing readings first)")
    return np.log10(np.maximum(d, d_min)), z


def fit_log_distance(
    d: ArrayLike, z: ArrayLike, weights: ArrayLike | None = None, d_min: float = 0.5
) -> tuple[float, float, float]:
    """Weighted least squares ``z ≈ p1 log10 d + p2``; returns ``(p1, p2, σ)`` (dB/decade,
    dB, dB), ``σ`` the weighted residual standard deviation."""
    x, z = _data(d, z, d_min)
    return _wls(x, z, None if weights is None else np.asarray(weights, dtype=float).reshape(-1))


def _wls(x: NDArray, z: NDArray, w: NDArray | None) -> tuple[float, float, float]:
    """:func:`fit_log_distance` on ``x = log10 d``: the normal equations of the centred
    line, a few length-``J`` temporaries at a time."""
    if w is None:
        w = np.ones_like(z)
    if w.shape != z.shape or not w.sum() > 0:
        raise GmflocError("weights: expected non-negative weights, one per reading, not all 0")
    pos = w > 0
    if np.count_nonzero(pos) < 3 or np.ptp(x[pos]) <= 0:
        raise GmflocError("fit_log_distance: need ≥ 3 readings at different distances")
    del pos
    sw = float(np.sum(w))
    mx, mz = float(np.dot(w, x)) / sw, float(np.dot(w, z)) / sw
    xc = x - mx
    wxc = w * xc
    sxx = float(np.dot(wxc, xc))
    p1 = float(np.dot(wxc, z - mz)) / sxx
    del xc, wxc
    p2 = mz - p1 * mx
    r = z - (p1 * x + p2)
    r *= r
    sigma = math.sqrt(float(np.dot(w, r)) / sw)
    return p1, p2, sigma


def _branch_loglik(x: NDArray, z: NDArray, p: tuple[float, float], sigma: float) -> NDArray:
    r = z - (p[0] * x + p[1])
    return -0.5 * (r * r / sigma**2 + math.log(2 * math.pi * sigma**2))


def fit_threshold(
    d: ArrayLike,
    z: ArrayLike,
    los_line: tuple[float, float],
    nlos_line: tuple[float, float],
    sigma: float,
    pi_near: float = DEFAULTS["pi_los_near"],
    pi_far: float = DEFAULTS["pi_los_far"],
    candidates: ArrayLike | None = None,
    d_min: float = 0.5,
) -> float:
    """``d_th`` (m) maximising the bimodal log-likelihood (module docstring) over ``candidates``
    (default: 1 … 60 m in 0.5 m steps)."""
    x, z = _data(d, z, d_min)
    cand = np.arange(1.0, 60.01, 0.5) if candidates is None else np.asarray(candidates, float)
    return _threshold(x, z, los_line, nlos_line, sigma, pi_near, pi_far, cand.reshape(-1))


def _threshold(x, z, los_line, nlos_line, sigma, pi_near, pi_far, cand) -> float:
    """:func:`fit_threshold` on ``x = log10 d``: ``ll(c) = Σ_j far_j + Σ_{d_j <= c}
    (near_j − far_j)``, the second sum a cumulative sum over the readings sorted by
    distance — ``O(J)`` memory for any number of candidates."""
    l_los = _branch_loglik(x, z, los_line, sigma)
    l_nlos = _branch_loglik(x, z, nlos_line, sigma)
    near = np.logaddexp(math.log(pi_near) + l_los, math.log1p(-pi_near) + l_nlos)
    far = np.logaddexp(math.log(pi_far) + l_los, math.log1p(-pi_far) + l_nlos)
    del l_los, l_nlos
    order = np.argsort(x, kind="stable")
    gain = np.concatenate([[0.0], np.cumsum((near - far)[order])])  # gain[k]: k nearest
    dd_sorted = 10.0 ** x[order]
    del order, near
    ll = float(np.sum(far)) + gain[np.searchsorted(dd_sorted, cand, side="right")]
    return float(cand[int(np.argmax(ll))])


def fit_radio_model(
    d: ArrayLike,
    z: ArrayLike,
    los: ArrayLike | None = None,
    d_min: float = 0.5,
    em_iterations: int = 100,
    d_th_candidates: ArrayLike | None = None,
) -> dict[str, Any]:
    """Fit ``p1_los, p2_los, p1_nlos, p2_nlos, d_th`` (see the module docstring).

    ``d_th_candidates`` (m) as in :func:`fit_threshold`. Returns
    ``{"params": {...RadioSNR keyword arguments...}, "sigma_los",
    "sigma_nlos", "n_los", "n_nlos", "method"}``.
    """
    x, zz = _data(d, z, d_min)
    if los is not None:
        lab = np.asarray(los, dtype=bool).reshape(-1)
        if lab.shape != zz.shape:
            raise GmflocError(f"los: expected one label per reading, got {lab.shape}")
        g = lab.astype(float)
        method = "least squares per branch (known LOS labels)"
    else:  # EM on the two-line mixture regression, started from a split at the median
        g = (x <= np.median(x)).astype(float)
        method = "EM on the two-branch mixture regression"
    fits = [_wls(x, zz, g + 1e-12), _wls(x, zz, 1 - g + 1e-12)]
    if los is None:
        for _ in range(em_iterations):
            pi = np.clip(g.mean(), 1e-3, 1 - 1e-3)
            la = np.log(pi) + _branch_loglik(x, zz, fits[0][:2], max(fits[0][2], 0.5))
            lb = np.log1p(-pi) + _branch_loglik(x, zz, fits[1][:2], max(fits[1][2], 0.5))
            lb = np.logaddexp(la, lb)
            la -= lb
            del lb
            g_new = np.exp(la, out=la)
            fits = [_wls(x, zz, g_new + 1e-12), _wls(x, zz, 1 - g_new + 1e-12)]
            if np.max(np.abs(g_new - g)) < 1e-6:
                g = g_new
                break
            g = g_new
        if fits[0][1] < fits[1][1]:  # LOS is the stronger branch (higher intercept)
            fits, g = fits[::-1], 1 - g
    (p1l, p2l, sl), (p1n, p2n, sn) = fits
    sigma = math.sqrt((sl**2 * g.sum() + sn**2 * (1 - g).sum()) / len(g))
    cand = (np.arange(1.0, 60.01, 0.5) if d_th_candidates is None
            else np.asarray(d_th_candidates, float).reshape(-1))
    d_th = _threshold(x, zz, (p1l, p2l), (p1n, p2n), sigma, DEFAULTS["pi_los_near"],
                      DEFAULTS["pi_los_far"], cand)
    return {
        "params": {"p1_los": p1l, "p2_los": p2l, "p1_nlos": p1n, "p2_nlos": p2n, "d_th": d_th},
        "sigma_los": sl,
        "sigma_nlos": sn,
        "n_los": float(g.sum()),
        "n_nlos": float((1 - g).sum()),
        "method": method,
    }


def source_distances(
    log: RadioLog, robots: Sequence[str] | None = None, source_height: float = 0.0
) -> tuple[NDArray, NDArray, NDArray]:
    """Distances ``d_j`` (m) from each reading's robot position to its source, the
    readings ``z_j`` (dB) and the source ids, over the rows of ``robots`` (default:
    all) that have a reading and a known source. For a log with heights (``log.z``)
    the distances are 3-D, the sources at ``source_height`` (m). Raises when no robot
    has a known source."""
    _check_height(source_height)
    ds, zs, ids = [], [], []
    assignment = log.meta.get("assignment") or {}
    has_reading = np.isfinite(log.snr)
    for robot in log.robots() if robots is None else robots:
        src = log.source_of(robot)
        sel = log.robot == robot
        if not sel.any():
            log.track(robot)  # raises: no rows for this robot
        if src is None:
            continue
        idx = np.flatnonzero(sel & has_reading)  # the robot's rows with a reading
        del sel
        d = np.hypot(log.xy[idx, 0] - src[0], log.xy[idx, 1] - src[1])
        if log.z is not None:
            d = np.hypot(d, log.z[idx] - float(source_height))
        ds.append(d)
        zs.append(log.snr[idx])
        ids.append(np.full(idx.size, str(assignment.get(robot, robot))))
    if not ds:
        raise GmflocError(
            "calibration needs the true source positions: give a truth file "
            "({\"sources\": {id: [x, y]}, \"assignment\": {robot: id}})"
        )
    return np.concatenate(ds), np.concatenate(zs), np.concatenate(ids)


def _check_height(h: object) -> None:
    if isinstance(h, bool) or not (isinstance(h, int | float) and math.isfinite(h)
                                   and abs(h) <= 1e7):
        raise GmflocError(f"source_height: expected a finite number of metres within ±1e7, "
                          f"got {h!r}")


def source_offsets(
    d: ArrayLike, z: ArrayLike, source: ArrayLike, d_min: float = 0.5
) -> dict[str, float]:
    """Each source's own intercept shift (dB) about a common line: the fixed-effects fit
    ``z_j = p1 log10 d_j + c_{s(j)}`` (``p1`` from the within-source deviations), returned
    as ``c_s − mean_s(c_s)``. What differs between radios' reference powers."""
    x, zz = _data(d, z, d_min)
    src = np.asarray(source).reshape(-1)
    ids, inv = np.unique(src, return_inverse=True)
    cnt = np.bincount(inv).astype(float)
    xm = np.bincount(inv, x)[inv] / cnt[inv]
    zm = np.bincount(inv, zz)[inv] / cnt[inv]
    sxx = float(np.sum((x - xm) ** 2))
    if sxx <= 0:
        raise GmflocError("source_offsets: each source needs readings at different distances")
    p1 = float(np.sum((x - xm) * (zz - zm)) / sxx)
    c = np.bincount(inv, zz - p1 * x) / cnt
    return {str(i): float(v) for i, v in zip(ids, c - c.mean(), strict=True)}


#: reading quantiles (%) that set ``z_lo`` / ``z_hi`` of the adaptive noise
#: ``R_k`` of :class:`~gmfloc.models.RadioSNR` (linear in ``z`` between them)
NOISE_QUANTILES = (10.0, 90.0)


def fit_noise_levels(
    d: ArrayLike, z: ArrayLike, params: Mapping[str, float], d_min: float = 0.5
) -> dict[str, float]:
    """``R_min, R_max, z_lo, z_hi`` of the adaptive noise from the residual spread.

    ``z_lo`` / ``z_hi`` are the readings' 10th / 90th percentiles; ``R_min`` is the
    mean squared residual of the readings above ``z_hi`` and ``R_max`` of those
    below ``z_lo`` (dB²), each residual taken against its branch line weighted by
    the branch responsibility ``γ_jβ ∝ π_β(d_j) N(z_j; ẑ_β, σ²)``. Floors: 1 dB²,
    and ``R_min ≤ R_max``.
    """
    x, zz = _data(d, z, d_min)
    if zz.size < 10:
        raise GmflocError(f"fit_noise_levels: need ≥ 10 readings, got {zz.size}")
    p = {**DEFAULTS, **params}
    lines = ((p["p1_los"], p["p2_los"]), (p["p1_nlos"], p["p2_nlos"]))
    r2 = np.stack([(zz - (a * x + b)) ** 2 for a, b in lines])  # (2, J)
    sigma2 = max(float(np.mean(np.min(r2, axis=0))), 1.0)
    pi = np.where(10.0**x <= p["d_th"], p["pi_los_near"], p["pi_los_far"])
    log_g = np.log(np.stack([pi, 1.0 - pi])) - 0.5 * r2 / sigma2
    g = np.exp(log_g - np.logaddexp(log_g[0], log_g[1])[None])
    res2 = np.sum(g * r2, axis=0)  # (J,) responsibility-weighted squared residual
    z_lo, z_hi = (float(q) for q in np.percentile(zz, NOISE_QUANTILES))
    if not z_lo < z_hi:
        raise GmflocError("fit_noise_levels: the readings do not spread (all equal)")
    strong, weak = res2[zz >= z_hi], res2[zz <= z_lo]
    R_min = max(float(strong.mean()), 1.0)
    R_max = max(float(weak.mean()), R_min)
    return {"R_min": R_min, "R_max": R_max, "z_lo": z_lo, "z_hi": z_hi}


def calibrate_log(
    log: RadioLog,
    robots: Sequence[str] | None = None,
    d_min: float = DEFAULTS["d_min"],
    per_source_offset: bool = False,
    source_height: float = 0.0,
) -> dict[str, Any]:
    """Calibrate the radio model on the readings of ``robots`` of a log with known sources.

    ``p1, p2`` per branch and ``d_th`` by :func:`fit_radio_model` (EM: real logs carry no
    LOS labels; ``d_th`` searched over the readings' distance percentiles 1…99),
    ``R_min, R_max, z_lo, z_hi`` by :func:`fit_noise_levels`. With
    ``per_source_offset`` each source's readings are first shifted by its own
    intercept (:func:`source_offsets`), so the model describes a radio of *average*
    power and the spread of the shifts (``offset_std_db``) is the prior of an unknown
    one (``--estimate-offset``). Returns ``{"model": {RadioSNR keyword arguments},
    "calibration": {figures of the fit}}`` — the model-file form ``--model FILE`` reads.
    A log with heights is fitted on 3-D distances to sources at ``source_height`` (m),
    and the model then carries ``source_height``.
    """
    d, z, src = source_distances(log, robots, source_height)
    extra: dict[str, Any] = {}
    if per_source_offset:
        shifts = source_offsets(d, z, src, d_min)
        z = z - np.array([shifts[s] for s in src])
        extra = {"source_offsets_db": shifts,
                 "offset_std_db": float(np.std(list(shifts.values())))}
    cand = np.unique(np.percentile(np.maximum(d, d_min), np.arange(1, 100)))
    fit = fit_radio_model(d, z, d_min=d_min, d_th_candidates=cand[cand > d_min])
    noise = fit_noise_levels(d, z, fit["params"], d_min=d_min)
    model = {**fit["params"], **noise, "d_min": d_min}
    if log.z is not None:
        model["source_height"] = float(source_height)
    RadioSNR(**model)  # validates (raises on an inconsistent fit)
    return {
        "model": model,
        "calibration": {
            "method": fit["method"],
            "n_readings": int(z.size),
            "n_sources": len(np.unique(src)),
            "distance_range_m": [float(d.min()), float(d.max())],
            "reading_range_db": [float(z.min()), float(z.max())],
            "sigma_los_db": fit["sigma_los"],
            "sigma_nlos_db": fit["sigma_nlos"],
            "los_fraction": fit["n_los"] / z.size,
            **extra,
        },
    }


# --- a radio nothing was calibrated on ---------------------------------------------
#: the uncalibrated model: one line for both branches, slope −10·2.5 dB/decade (a
#: textbook path-loss exponent 2.5), intercept 0 (the offset state carries the power),
#: ``R`` constant 36 dB²
GENERIC_MODEL: dict[str, float] = {
    "p1_los": -25.0,
    "p2_los": 0.0,
    "p1_nlos": -25.0,
    "p2_nlos": 0.0,
    "R_min": 36.0,
    "R_max": 36.0,
}
#: the generic model's offset prior std (dB) around the first readings' offset
GENERIC_OFFSET_STD = 10.0
#: how many first readings the generic offset's prior is centred on (their median)
GENERIC_FIRST_READINGS = 5


def unknown_radio(base: RadioSNR) -> WithOffset:
    """``WithOffset(WithSlope(base))``: a radio of unknown power *and* path-loss slope,
    state ``(x, y, a, b)`` (``a`` the slope change, ``b`` the offset, dB)."""
    return WithOffset(WithSlope(base))


def first_readings(snr: ArrayLike, t: ArrayLike | None = None) -> NDArray:
    """The first :data:`GENERIC_FIRST_READINGS` finite readings (dB) of ``snr`` (K,), in
    the order of the times ``t`` (K,) when given (several tracks side by side): what
    :func:`unknown_radio_prior` centres the offset on."""
    z = np.asarray(snr, dtype=float).reshape(-1)
    order = np.arange(z.size) if t is None else np.argsort(np.asarray(t, float), kind="stable")
    z = z[order]
    return z[np.isfinite(z)][:GENERIC_FIRST_READINGS]


def unknown_radio_prior(model: WithOffset, mean: ArrayLike, cov: ArrayLike,
                        readings: ArrayLike, offset_std: float = GENERIC_OFFSET_STD
                        ) -> tuple[NDArray, NDArray]:
    """The prior of :func:`unknown_radio`'s state: the position ``N(mean, cov)`` (m), the
    slope change ``N(0, slope_std²)`` and the offset ``b ~ N(b0, offset_std²)`` with
    ``b0 = median(z_1 … z_m) − ẑ(σ)`` — what the first readings (:func:`first_readings`,
    dB; their median, so that one fade or junk reading does not set it) say of the power if
    the source were at the prior's 1σ distance ``σ = √cov[0, 0]`` (the line's value there,
    :meth:`RadioSNR.h` of the innermost model)."""
    if not (isinstance(model, WithOffset) and isinstance(model.base, WithSlope)):
        raise GmflocError(f"model: expected unknown_radio(...), got {model!r}")
    z = np.asarray(readings, dtype=float).reshape(-1)
    if z.size == 0 or not np.all(np.isfinite(z)):
        raise GmflocError(f"first readings: expected finite numbers of dB, got {readings!r}")
    cov = np.asarray(cov, dtype=float)
    radio = model.base.base
    sigma = math.sqrt(float(cov[0, 0]))
    line = float(radio.h(np.array([[sigma, 0.0]]), 0, np.zeros(2))[0, 0])
    return model.prior(*model.base.prior(mean, cov), float(np.median(z)) - line, offset_std)


def scale_warning(model: RadioSNR, readings: ArrayLike, max_distance_m: float,
                  offset_std: float = 0.0, slope_std: float = 0.0) -> str | None:
    """A warning when the readings' median lies where the model predicts nothing: more
    than ``3 σ`` below both lines at ``max_distance_m`` (m) or above both at ``d_min`` —
    a log in another scale (RSSI in dBm against an SNR model) or of a much stronger or
    weaker radio, which the model would read as a wrong distance. ``σ² = R_max +
    offset_std² + (slope_std · max|p1| · log10 max_distance_m)²``: the noise and what an
    offset or slope state (their prior std) may move the lines by. ``None`` when the
    readings fit (or there are none)."""
    z = np.asarray(readings, dtype=float)
    z = z[np.isfinite(z)]
    if z.size == 0:
        return None
    p = model.params
    lines = [(p["p1_los"], p["p2_los"]), (p["p1_nlos"], p["p2_nlos"])]
    far = math.log10(max(float(max_distance_m), p["d_min"]))
    near = math.log10(p["d_min"])
    lo = min(a * far + b for a, b in lines)
    hi = max(a * near + b for a, b in lines)
    slope = slope_std * max(abs(a) for a, _ in lines) * far
    margin = 3.0 * math.sqrt(p["R_max"] + offset_std**2 + slope**2)
    median = float(np.median(z))
    if lo - margin <= median <= hi + margin:
        return None
    side = "below" if median < lo - margin else "above"
    return (f"the readings' median ({median:.1f} dB) lies {side} anything the model predicts "
            f"from {p['d_min']:g} to {max_distance_m:.0f} m ({lo:.1f} … {hi:.1f} dB, ± "
            f"{margin:.1f}): a log in another scale (dBm?) or a radio of another power; "
            "use --model generic, or a model file fitted by 'gmfloc radio calibrate'")
