"""The stress suite's transformations of any log (variants 1, 2, 3, 6 and 8 of
:mod:`gmfloc.studies.stress`, whose module docstring says what each does) and the checks
that say what a transformation changed."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

import gmfloc.models.radio as radio_model
from gmfloc.errors import GmflocError
from gmfloc.radio.logs import Track

__all__ = ["JUNK_RANGE", "PAUSE_S", "apply_variant", "early_fade", "junk_readings",
           "power_offset", "resample_with_pauses", "steeper_slope", "variant_checks"]

#: the valid reading range (dB) the junk is drawn from
JUNK_RANGE: tuple[float, float] = tuple(getattr(radio_model, "SNR_RANGE", (-200.0, 200.0)))
RATE_HZ = 10.0
PAUSE_S = 60.0
FADE_DB = 30.0
FADE_READING = 5
JUNK_FRACTION = 0.05
POWER_DB = 15.0
SLOPE_FACTOR = 1.3


# --- transformations of any track -------------------------------------------------
def _with(track: Track, **kw: Any) -> Track:
    return replace(track, **kw)


def resample_with_pauses(track: Track, rate_hz: float = RATE_HZ, pause_s: float = PAUSE_S,
                         n_pauses: int = 2) -> Track:
    """Variant 1 (module docstring): ``m = max(1, round(rate_hz · Δt))`` rows per row
    (``Δt`` the median time step, s), interpolated positions, readings held;
    ``n_pauses`` standing pauses of ``pause_s`` s at the new rate, inserted after rows
    ``i K / (n_pauses + 1)``; the times after each pause shifted by it."""
    K = len(track)
    dt = np.diff(track.t)
    step = float(np.median(dt[dt > 0])) if np.any(dt > 0) else 1.0
    factor = max(1, round(rate_hz * step))
    dt = np.append(dt, step)
    nxt = np.vstack([track.xy[1:], track.xy[-1:]])
    j = np.arange(factor) / factor
    t = (track.t[:, None] + dt[:, None] * j[None]).reshape(-1)
    xy = (track.xy[:, None, :] + (nxt - track.xy)[:, None, :] * j[None, :, None]).reshape(-1, 2)
    snr = np.repeat(track.snr, factor)
    n_pause = round(pause_s / (step / factor))
    cuts = [factor * (K * (i + 1) // (n_pauses + 1)) for i in range(n_pauses)]
    parts_t, parts_xy, parts_z, last, shift = [], [], [], 0, 0.0
    for c in cuts:
        parts_t.append(t[last:c] + shift)
        parts_xy.append(xy[last:c])
        parts_z.append(snr[last:c])
        held = snr[:c][np.isfinite(snr[:c])]
        t0 = t[c - 1] + shift
        parts_t.append(t0 + (np.arange(n_pause) + 1) * step / factor)
        parts_xy.append(np.repeat(xy[c - 1:c], n_pause, axis=0))
        parts_z.append(np.full(n_pause, held[-1] if held.size else np.nan))
        shift += n_pause * step / factor
        last = c
    parts_t.append(t[last:] + shift)
    parts_xy.append(xy[last:])
    parts_z.append(snr[last:])
    return _with(track, t=np.concatenate(parts_t), xy=np.concatenate(parts_xy),
                 snr=np.concatenate(parts_z))


def early_fade(track: Track, drop_db: float = FADE_DB, nth: int = FADE_READING) -> Track:
    """Variant 2: the ``nth`` reading (1-based, among the rows with one) ``drop_db`` lower."""
    idx = np.flatnonzero(np.isfinite(track.snr))
    if idx.size < nth:
        raise GmflocError(f"robot {track.robot!r}: fewer than {nth} readings to fade")
    snr = track.snr.copy()
    snr[idx[nth - 1]] -= drop_db
    return _with(track, snr=snr)


def junk_readings(track: Track, rng: np.random.Generator, fraction: float = JUNK_FRACTION,
                  valid: tuple[float, float] = JUNK_RANGE) -> Track:
    """Variant 3: ``round(fraction · n)`` readings, drawn without replacement with
    ``rng``, replaced by ``U(valid)`` draws."""
    idx = np.flatnonzero(np.isfinite(track.snr))
    k = round(fraction * idx.size)
    pick = rng.choice(idx, size=k, replace=False)
    snr = track.snr.copy()
    snr[pick] = rng.uniform(valid[0], valid[1], size=k)
    return _with(track, snr=snr)


def power_offset(track: Track, offset_db: float = POWER_DB) -> Track:
    """Variant 6: every reading ``offset_db`` higher."""
    return _with(track, snr=track.snr + offset_db)


def steeper_slope(track: Track, source_xy: NDArray, p1: float, factor: float = SLOPE_FACTOR,
                  d_min: float = 0.5) -> Track:
    """Variant 8: ``z' = z + (factor − 1) p1 log10 max(‖p − s‖, d_min)`` (dB)."""
    d = np.maximum(np.linalg.norm(track.xy - np.asarray(source_xy)[None, :2], axis=1), d_min)
    return _with(track, snr=track.snr + (factor - 1.0) * p1 * np.log10(d))


def apply_variant(variant: int, track: Track, source_xy: NDArray, rng: np.random.Generator,
                  p1: float, pause_s: float = PAUSE_S) -> Track:
    """The log variant ``variant`` (0: none) of ``track`` (``p1`` the model's LOS slope, for
    variant 8; ``pause_s`` the pauses of variant 1)."""
    if variant == 0:
        return track
    if variant == 1:
        return resample_with_pauses(track, pause_s=pause_s)
    if variant == 2:
        return early_fade(track)
    if variant == 3:
        return junk_readings(track, rng)
    if variant == 6:
        return power_offset(track)
    if variant == 8:
        return steeper_slope(track, source_xy, p1)
    raise GmflocError(f"variant {variant}: not a transformation of a log")


def variant_checks(variant: int, before: Track, after: Track) -> dict[str, Any]:
    """What the variant changed (JSON-able), for the report and the tests."""
    out: dict[str, Any] = {"rows_before": len(before), "rows_after": len(after)}
    if len(before) == len(after):
        a, b = before.snr, after.snr
        changed = np.isfinite(a) & ~np.isclose(a, b, equal_nan=True)
        out["changed_fraction"] = float(changed.sum() / max(np.isfinite(a).sum(), 1))
        if changed.any():
            out["mean_change_db"] = float(np.mean(b[changed] - a[changed]))
    return out
