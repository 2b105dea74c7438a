"""Rate-independent updates: how much one SNR reading is worth.

A robot that logs at 10 Hz while standing still does not make ten independent
measurements a second: the shadowing part of a reading's error is spatial (it is the
same at the same place), and the fading part is correlated over a short time. A
filter that takes every reading as independent grows certain of the shadowing's
bias — and the more readings, the more certain. Each reading ``j`` is therefore
*tempered*: its noise ``R_j`` is multiplied by ``r_scale_j = 1/α_j ≥ 1``, so that it
counts for ``α_j ∈ (0, 1]`` of an independent reading.

**The rule** (:class:`Tempering`, online; :func:`reading_scales`, a whole track).
Readings fall into square *cells* of side ``cell_m`` (default 2 m, about the
shadowing's decorrelation distance). Within a cell, readings share a fraction
``rho`` (default 0.5) of their variance, so ``n`` equally spaced readings carry the
information of

    I(n) = n / (1 + (n − 1) ρ) = 1 / (ρ + (1 − ρ)/n)

independent ones — at most ``1/ρ`` however many are taken. Time decorrelation: a
reading adds ``Δn = min(1, Δt / tau_s)`` to its cell's count ``n`` (``Δt`` the time
since the cell's previous reading, the first reading in a cell adds 1; default
``tau_s = 1 s``), so that ten readings within a second count as one. ``rho = 0``
makes every used reading worth one. The reading's
weight is what it adds,

    α_j = I(n_j) − I(n_j − Δn_j),   r_scale_j = 1 / α_j,

so a cell's readings together are worth ``I(n)`` independent ones whatever the
logging rate: at 1 Hz ``Δn = 1`` (each reading one step of ``I``), at 10 Hz
``Δn = 0.1`` (ten tenths of a step). A 60 s pause at one place adds at most ``1/ρ``
readings' worth.
**Cells that grow with range** (``cell_angle``, rad, default
:data:`DEFAULT_CELL_ANGLE`). Two readings of one transmitter share the obstacles near
it, and the more so the smaller the angle their paths make there: two receivers
``Δ`` apart at range ``d`` see the source ``Δ/d`` rad apart (the network-shadowing
picture, in which a link's loss is the obstacles within a thin ellipse around it).
So at range ``d`` the cell's side is ``max(cell_m, cell_angle · d)``, rounded to
``cell_m · 2^L`` (level ``L ≤`` :data:`MAX_LEVEL`; the cells of one level tile the
plane and each lies within one cell of every coarser level). ``d`` is the belief's
root-mean-square range ``√(‖p − μ‖² + tr P)`` (position mean ``μ``, covariance ``P``,
given by the caller; none: the fixed ``cell_m``). Every reading is counted in its
cell at every level, so a reading at level ``L`` is weighed by all the readings
before it in its level-``L`` cell, whatever their own levels were. Indoors (ranges
of metres) the cell stays ``cell_m``; a kilometre away it is tens of metres, which is
how far outdoor shadowing stays alike (and how coarse a range of hundreds of metres
can be told). ``cell_angle = 0`` keeps the fixed cell.
``r_scale`` is capped at :data:`MAX_R_SCALE` (a reading is never worth less than
``1e-6`` of an independent one, which keeps ``R`` finite).

**Aggregation window.** Weights alone do not make a filter rate independent: ten
times the rows are ten times the predict steps (the random walk's ``Q`` per row) and
the resampling events, which wear out a mixture's diversity. So the filter is stepped
at most once per ``window_s`` (default 0.95 s, :data:`DEFAULT_WINDOW_S`, just under
one second so that a 1 Hz log with up to 5 % jitter keeps every row): a reading less
than ``window_s`` after the last reading used and less than ``cell_m`` away from it is
*merged* into it (``r_scale = ∞``: no predict, no update; the estimate is held), and so
is a row without a reading less than ``window_s`` after the filter's last step. A 10
Hz log is thus stepped like the same walk logged at 1 Hz; a robot faster than
``cell_m / window_s`` (2.1 m/s) has its readings used more often, as it brings new
places. ``window_s = 0``
switches the merging off.

**The change test** (:meth:`Tempering.changed`). The cells' counts are right only while
the field is the one they were counted in. A reading close to readings taken before
in its cell gives ``d = z − z̄``, in which the shadowing (the same at the same place)
cancels: while the field is unchanged the signs of successive ``d`` are fair coins,
after a change (the source moved or its power changed) they agree along a stretch of
path. A CUSUM on the signs fires; the cells are then forgotten, and the recovery of
:mod:`gmfloc.radio.guard` takes it as a confirmed change. Successive signs at one place
count only ``CHANGE_GAP_S`` (5 s) apart: a receiver standing still sees its fading
correlated over seconds, and correlated signs agree without any change.

The scale reaches the model in the reading's context,
``RadioContext(position, r_scale)`` (:func:`radio_context`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import GmflocError
from gmfloc.models.radio import SNR_RANGE, RadioContext

__all__ = [
    "DEFAULT_CELL_ANGLE",
    "DEFAULT_CELL_M",
    "DEFAULT_RHO",
    "DEFAULT_TAU_S",
    "DEFAULT_WINDOW_S",
    "MAX_LEVEL",
    "MAX_R_SCALE",
    "Tempering",
    "information",
    "radio_context",
    "reading_scales",
    "snr_range",
]

#: the side (m) of a shadowing cell
DEFAULT_CELL_M = 2.0
#: the angle (rad) within which readings of one source share their shadowing
DEFAULT_CELL_ANGLE = 0.15
#: the coarsest cell level: ``cell_m · 2**MAX_LEVEL`` (8 km with the default cell)
MAX_LEVEL = 12
#: the fraction of a reading's variance shared by the readings of one cell
DEFAULT_RHO = 0.5
#: the time (s) after which a reading at the same place is a whole new one
DEFAULT_TAU_S = 1.0
#: the aggregation window (s): at most one filter step per window
DEFAULT_WINDOW_S = 0.95
#: the largest ``r_scale`` given to a reading
MAX_R_SCALE = 1e6
#: the change test (:meth:`Tempering.changed`): the probability that successive
#: differences agree in sign after a change, and the CUSUM threshold (nats)
CHANGE_AGREE, CHANGE_THRESHOLD = 0.75, 5.0
#: readings this close (m) are at the same place; a cell keeps its last CHANGE_KEEP
CHANGE_MATCH_M, CHANGE_KEEP = 0.5, 8
#: successive signs at one place (within CHANGE_MATCH_M) count only this far apart (s): a
#: receiver standing still sees its readings' fading correlated over seconds
CHANGE_GAP_S = 5.0


def information(n: ArrayLike, rho: float) -> NDArray:
    """``I(n) = n / (1 + (n − 1) ρ)`` (independent readings' worth of ``n`` correlated
    ones; ``I(0) = 0``)."""
    n = np.asarray(n, dtype=float)
    return n / (1.0 + (n - 1.0) * rho) if rho > 0 else n


def _check(name: str, v: object, lo: float, hi: float) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not (
        math.isfinite(v) and lo <= v <= hi
    ):
        raise GmflocError(f"{name}: expected a number in [{lo:g}, {hi:g}], got {v!r}")
    return float(v)


@dataclass
class Tempering:
    """The online rule of the module docstring: :meth:`scale` gives each reading its
    ``r_scale`` in the order they arrive (times non-decreasing)."""

    cell_m: float = DEFAULT_CELL_M
    rho: float = DEFAULT_RHO
    tau_s: float = DEFAULT_TAU_S
    window_s: float = DEFAULT_WINDOW_S
    cell_angle: float = DEFAULT_CELL_ANGLE
    _cells: dict[tuple[int, int, int], list[Any]] = field(default_factory=dict, repr=False)
    _last: tuple[float, NDArray] | None = field(default=None, repr=False)
    _stepped: float | None = field(default=None, repr=False)
    merged: int = 0
    changes: int = 0
    _cusum: float = field(default=0.0, repr=False)
    _sign: bool | None = field(default=None, repr=False)
    _sign_at: tuple[float, float, float] | None = field(default=None, repr=False)
    _changed: bool = field(default=False, repr=False)

    def __post_init__(self) -> None:
        self.cell_m = _check("cell_m", self.cell_m, 1e-3, 1e7)
        self.rho = _check("rho", self.rho, 0.0, 1.0 - 1e-9)
        self.tau_s = _check("tau_s", self.tau_s, 0.0, 1e7)
        self.window_s = _check("window_s", self.window_s, 0.0, 1e7)
        self.cell_angle = _check("cell_angle", self.cell_angle, 0.0, 10.0)

    def level(self, range_m: float | None) -> int:
        """The cell level ``L`` of a reading at range ``range_m`` (m): the side
        ``cell_m · 2^L`` nearest (in log) ``max(cell_m, cell_angle · range_m)``; 0 without a
        range or with ``cell_angle = 0``."""
        if not self.cell_angle or range_m is None or not math.isfinite(range_m):
            return 0
        ratio = self.cell_angle * float(range_m) / self.cell_m
        return 0 if ratio <= 1.0 else min(MAX_LEVEL, round(math.log2(ratio)))

    def hold(self, t: float) -> bool:
        """Whether a row without a reading at time ``t`` (s) is merged (less than
        ``window_s`` after the filter's last step); if not, it counts as a step."""
        if self._stepped is not None and float(t) - self._stepped < self.window_s:
            self.merged += 1
            return True
        self._stepped = float(t)
        return False

    def scale(self, t: float, position: ArrayLike, z: float | None = None,
              range_m: float | None = None) -> float:
        """``r_scale ≥ 1`` of a reading at time ``t`` (s) and robot ``position`` (m);
        ``math.inf`` when it is merged into the last reading used (module docstring).
        With the reading ``z`` (dB) the change test sees it too (:meth:`changed`);
        ``range_m`` (m), the belief's range from the robot, sizes its cell
        (:meth:`level`)."""
        p = np.asarray(position, dtype=float)
        t = float(t)
        if self._last is not None and t - self._last[0] < self.window_s and float(
                np.hypot(*(p[:2] - self._last[1]))) < self.cell_m:
            self.merged += 1
            return math.inf
        self._last = (t, p[:2].copy())
        self._stepped = t
        level = self.level(range_m)
        top = MAX_LEVEL if self.cell_angle else 0
        n0 = dn = 0.0
        for lv in range(top + 1):  # the reading counts at every level (nested cells)
            key = self._cell(lv, p[0], p[1])
            cell = self._cells.get(key)
            if cell is None:
                c0, cdn = 0.0, 1.0
                cell = self._cells[key] = [0.0, t, []]
            else:
                c0 = cell[0]
                cdn = 1.0 if self.tau_s == 0 else min(1.0, max(t - cell[1], 0.0) / self.tau_s)
            cell[0], cell[1] = c0 + cdn, t
            if lv == 0 and z is not None and math.isfinite(z):
                self._see_reading(cell[2], p[:2], float(z), t)
            if lv == level:
                n0, dn = c0, cdn
        alpha = float(information(n0 + dn, self.rho) - information(n0, self.rho))
        return 1.0 / alpha if alpha > 1.0 / MAX_R_SCALE else MAX_R_SCALE

    def _cell(self, level: int, x: float, y: float) -> tuple[int, int, int]:
        """The key of the level-``level`` cell (side ``cell_m · 2^level``) holding ``(x, y)``."""
        side = self.cell_m * 2.0**level
        return (level, math.floor(x / side), math.floor(y / side))

    def worth(self, positions: ArrayLike, range_m: ArrayLike) -> NDArray:
        """``α`` (L,): what readings taken next at ``positions`` (L, 2) m, one after the
        other a ``tau_s`` or more apart, would each be worth (``1 / r_scale`` of
        :meth:`scale`), at the belief's ranges ``range_m`` (L,) m — the cells' counts so
        far, plus the earlier ones of these readings; the cells are not changed (a search
        policy's look-ahead: a place read often is worth little more)."""
        pos = np.asarray(positions, dtype=float).reshape(-1, 2)
        rng = np.broadcast_to(np.asarray(range_m, dtype=float), pos.shape[:1])
        levels = [self.level(float(d)) for d in rng]
        used = sorted(set(levels))  # a reading counts at every level: those asked suffice
        extra: dict[tuple[int, int, int], float] = {}
        n0 = np.empty(pos.shape[0])
        for j, ((x, y), own) in enumerate(zip(pos, levels, strict=True)):
            for lv in used:
                key = self._cell(lv, x, y)
                if lv == own:
                    cell = self._cells.get(key)
                    n0[j] = (cell[0] if cell is not None else 0.0) + extra.get(key, 0.0)
                extra[key] = extra.get(key, 0.0) + 1.0
        return information(n0 + 1.0, self.rho) - information(n0, self.rho)

    def _see_reading(self, seen: list, xy: NDArray, z: float, t: float) -> None:
        """The change test's bookkeeping: a reading within :data:`CHANGE_MATCH_M` of
        readings already taken in its cell (the last :data:`CHANGE_KEEP` there) gives the
        difference ``d = z − z̄`` (``z̄`` their mean); the shadowing, the same at the same
        place, cancels, so while the field is unchanged the signs of successive ``d`` are
        independent fair coins, and after a change (the source moved: a stretch of path
        is now nearer, or farther) they agree. A CUSUM of the log-likelihood ratio of two
        successive signs agreeing with probability :data:`CHANGE_AGREE` rather than ½,
        ``S ← max(0, S + log(2 q))`` when they agree, ``S + log(2 (1 − q))`` when not,
        fires at ``S > CHANGE_THRESHOLD``. The test is blind to the noise level, which
        differs from place to place. Successive signs must be independent: a sign taken
        within :data:`CHANGE_MATCH_M` of the last one (``t`` s) counts only
        :data:`CHANGE_GAP_S` after it — a receiver standing still sees fading correlated
        over seconds, whose signs agree without any change (the Kolakowski BLE robot: 8
        false firings on its 6 sources with every sign, 2 with a 2 s gap, none from 3 s).
        Then the reading joins the cell's list."""
        near = [q[2] for q in seen if (q[0] - xy[0]) ** 2 + (q[1] - xy[1]) ** 2
                <= CHANGE_MATCH_M**2]
        if near:
            d = z - sum(near) / len(near)
            last = self._sign_at
            held = last is not None and t - last[0] < CHANGE_GAP_S and (
                (last[1] - xy[0]) ** 2 + (last[2] - xy[1]) ** 2 <= CHANGE_MATCH_M**2)
            if d != 0.0 and not held:
                sign = d > 0
                if self._sign is not None:
                    q = CHANGE_AGREE
                    self._cusum = max(0.0, self._cusum + math.log(
                        2 * q if sign == self._sign else 2 * (1 - q)))
                    if self._cusum > CHANGE_THRESHOLD:
                        self._changed = True
                self._sign = sign
                self._sign_at = (t, float(xy[0]), float(xy[1]))
        seen.append((float(xy[0]), float(xy[1]), z))
        if len(seen) > CHANGE_KEEP:
            del seen[0]

    def changed(self) -> bool:
        """Whether the change test fired since the last call (:meth:`_see_reading`): the
        readings at revisited places have changed — the field itself changed (the source
        moved, its power changed), which no spatial shadowing does. The cells are then
        forgotten (:meth:`forget`)."""
        if not self._changed:
            return False
        self._changed = False
        self.changes += 1
        self.forget()
        return True

    def forget(self) -> None:
        """Forget the cells' counts and readings (after a change: the readings counted
        there were evidence for a field that is gone, so places count afresh); the change
        test starts again."""
        self._cells.clear()
        self._cusum, self._sign, self._sign_at = 0.0, None, None

    def state(self) -> dict[str, Any]:
        """JSON-able: the settings and the number of cells visited."""
        return {"cell_m": self.cell_m, "rho": self.rho, "tau_s": self.tau_s,
                "window_s": self.window_s, "cell_angle": self.cell_angle,
                "cells": sum(1 for key in self._cells if key[0] == 0), "merged": self.merged,
                "changes": self.changes}


def reading_scales(
    t: ArrayLike, xy: ArrayLike, measured: ArrayLike | None = None,
    cell_m: float = DEFAULT_CELL_M, rho: float = DEFAULT_RHO, tau_s: float = DEFAULT_TAU_S,
    window_s: float = DEFAULT_WINDOW_S, cell_angle: float = DEFAULT_CELL_ANGLE,
    range_m: ArrayLike | None = None,
) -> NDArray:
    """The per-row ``r_scale`` ``(K,)`` of a track: times ``t`` (K,) s, positions ``xy``
    (K, 2) m, ``measured`` (K,) bool (rows without a reading get 1 and count for
    nothing; default: all measured), ``range_m`` (K,) m each reading's range (sizes its
    cell with ``cell_angle``; default: none) — :class:`Tempering` over the rows in
    order (``inf``: a merged reading)."""
    t = np.asarray(t, dtype=float).reshape(-1)
    xy = np.asarray(xy, dtype=float).reshape(t.shape[0], -1)
    ok = np.ones(t.shape[0], bool) if measured is None else np.asarray(measured, bool)
    rng_m = None if range_m is None else np.asarray(range_m, dtype=float).reshape(-1)
    temp = Tempering(cell_m, rho, tau_s, window_s, cell_angle)
    out = np.ones(t.shape[0])
    for i in np.flatnonzero(ok):
        out[i] = temp.scale(t[i], xy[i], range_m=None if rng_m is None else rng_m[i])
    return out


# --- the model's reading context ---------------------------------------------------
def radio_context(position: Sequence[float] | NDArray, r_scale: float = 1.0) -> RadioContext:
    """The measurement context of one reading: ``RadioContext(position, r_scale)``
    (``position`` ``(x, y)`` or ``(x, y, z)`` m)."""
    return RadioContext(np.asarray(position, dtype=float), float(r_scale))


def snr_range() -> tuple[float, float]:
    """The valid SNR range (dB) of a reading: the radio model's ``SNR_RANGE``."""
    lo, hi = SNR_RANGE
    return float(lo), float(hi)
