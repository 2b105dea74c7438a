"""Online tracking: one radio source, localised one robot reading at a time.

:func:`gmfloc.radio.localize.localize_track` runs a filter over a whole log
that is already on disk. A robot in the field has no log yet: its pose and
SNR arrive one at a time, and it wants the current estimate after each. A
:class:`Tracker` is that loop turned inside out — the caller owns the loop and
hands it one input per call::

    from gmfloc.radio.tracking import Tracker

    tracker = Tracker("gmf", n_particles=1000, rng=1)
    est = tracker.step(t=0.0, x=29.0, y=3.0, snr=41.0)    # snr None: no reading
    est.mean, est.cov, est.n_components, est.iteration_time_s
    tracker.summary()                                      # counts, mean time, last estimate

Each accepted input is step ``k = 1, 2, …`` of the :class:`~gmfloc.models.RadioSNR`
model, exactly as in ``localize_track`` (the same
:func:`~gmfloc.filters.filter_step`): ``predict(k)``, then
``update(k, snr, context=(x, y))`` when there is a reading, then
``estimate()``; the iteration time covers those three calls. With the same
prior and the same generator a tracker gives the same numbers as
``localize_track`` on the same rows (the generator is only drawn from by the
filter).

**Prior.** ``prior=(mean, cov)`` when given; otherwise it is set at the first
step as ``N(p_1, prior_std² I)`` around the robot's first position
(:func:`~gmfloc.radio.localize.position_prior`, the rule of
:func:`~gmfloc.radio.localize.prior_for` for a log without a prior).

**Search area, recovery, tempering** (as in ``localize_track``, by the same
:class:`~gmfloc.radio.guard.Guard`): ``area=(xmin, ymin, xmax, ymax)`` bounds the
state; without it the path is not known in advance, so the area is the path walked so
far grown by the default margin (:func:`~gmfloc.radio.localize.default_area`),
recomputed whenever the robot leaves the box of the positions seen — it only grows.
``recovery=True`` (default) re-draws components from the area prior when the readings'
predictive likelihood drops (the step's output then says ``"recovered": true``, the
summary counts ``recoveries``); ``tempering=True`` (default) gives each reading its
``r_scale`` online (:class:`~gmfloc.radio.tempering.Tempering`). ``z`` (m) the robot's
height, for a model with a source height.

**Readings outside the valid range** (the radio model's ``SNR_RANGE``,
:func:`~gmfloc.radio.tempering.snr_range`, as in ``read_log``) count as no reading
(the summary counts them as ``out_of_range``); the bound below is a sanity bound.

**Bad input is refused before anything changes.** ``t``, ``x`` and ``y`` must be
finite real numbers (not booleans), ``snr`` ``None`` / NaN (no reading) or a
finite real number, and ``t`` must not be before the previous accepted ``t``;
``|x|, |y| <= 1e7`` m and ``|snr| <= 1000`` dB keep absurd values (which the
filters cannot represent) out. ``|t| <= 1e10`` s (:data:`MAX_ABS_TIME_S`, three
centuries: Unix times fit) and a step forward of at most ``max_gap_s`` (default one
day, :data:`DEFAULT_MAX_GAP_S`; ``None``: no limit) keep one absurd time from making
every later input "go backwards". The echo of a refused value in a message is cut to
200 characters (:data:`MAX_ECHO`). :func:`read_line` reads one line of a stream of
them, refusing a line longer than 1 MiB (:data:`MAX_LINE_BYTES`) — read to its end
and skipped, never held whole in memory — so that a stream without newlines
(``< /dev/zero``) cannot exhaust the memory.
A refused input raises :class:`TrackInputError` (a
:class:`~gmfloc.errors.GmflocError`, so a ``ValueError``) naming the problem;
the filter, the step index and the last time are left as they were, only the
count of rejected inputs grows. :meth:`Tracker.feed` does the same for one
JSON line ``{"t": .., "x": .., "y": .., "snr": .., "z": ..}`` (``z`` optional) — the format of the
``gmfloc radio track`` command, which is a thin loop over it.
"""

from __future__ import annotations

import json
import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import GmflocError
from gmfloc.files import finite_or_none, floats
from gmfloc.filters import is_deterministic, make_filter
from gmfloc.filters.run import filter_step
from gmfloc.models.offset import DEFAULT_OFFSET_STD, WithOffset
from gmfloc.models.radio import RadioSNR
from gmfloc.models.slope import DEFAULT_SLOPE_STD, WithSlope
from gmfloc.radio.calibrate import (
    GENERIC_FIRST_READINGS,
    GENERIC_MODEL,
    GENERIC_OFFSET_STD,
    scale_warning,
    unknown_radio_prior,
)
from gmfloc.radio.guard import Guard, Recovery
from gmfloc.radio.localize import (
    MAX_ABS_POSITION_M,
    MAX_ABS_SNR_DB,
    PRIOR_STD_M,
    check_area,
    check_prior,
    check_prior_std,
    iteration_times,
    position_prior,
    validate_setup,
)
from gmfloc.radio.tempering import Tempering, snr_range

__all__ = [
    "DECIDE_WITHIN",
    "DEFAULT_MAX_GAP_S",
    "MAX_ABS_POSITION_M",
    "MAX_ABS_SNR_DB",
    "MAX_ABS_TIME_S",
    "MAX_ECHO",
    "MAX_LINE_BYTES",
    "TrackEstimate",
    "TrackInputError",
    "Tracker",
    "check_input",
    "names_robot",
    "parse_counted",
    "parse_line",
    "read_line",
]


class TrackInputError(GmflocError):
    """An input the tracker refuses (malformed, non-finite, or time going backwards)."""


@dataclass(frozen=True, eq=False)
class TrackEstimate:
    """The tracker's output after one step.

    ``t`` the input's time (s), ``mean`` (2,) and ``cov`` (2, 2) the source
    position estimate (m, m²), ``n_components`` the mixture size,
    ``iteration_time_s`` the wall time of predict + update + estimate, ``k`` the
    1-based step index, ``measured`` whether the input had a reading.
    """

    t: float
    mean: NDArray
    cov: NDArray
    n_components: int
    iteration_time_s: float
    k: int
    measured: bool
    offset_db: float | None = None
    recovered: bool = False

    def to_dict(self) -> dict[str, Any]:
        """JSON-able: ``{"t", "k", "estimate": [x, y], "cov": [[..], [..]],
        "n_components", "iteration_time_s", "measured"}`` (non-finite numbers as ``None``),
        plus ``"offset_db"`` when the tracker estimates the source's SNR offset."""
        out = {
            "t": self.t,
            "k": self.k,
            "estimate": floats(self.mean),
            "cov": [floats(row) for row in self.cov],
            "n_components": self.n_components,
            "iteration_time_s": self.iteration_time_s,
            "measured": self.measured,
        }
        if self.offset_db is not None:
            out["offset_db"] = finite_or_none(self.offset_db)
        if self.recovered:
            out["recovered"] = True
        return out


#: largest accepted ``|t|`` (s): three centuries (Unix times in seconds fit)
MAX_ABS_TIME_S = 1e10
#: the default largest step forward in time between accepted inputs (s): one day
DEFAULT_MAX_GAP_S = 86_400.0
#: the readings whose median :meth:`Tracker._check_scale` compares with the model, once
SCALE_CHECK_READINGS = 30
#: the longest echo of a refused value in a message (characters)
MAX_ECHO = 200
#: the longest accepted input line (bytes, newline excluded): 1 MiB
MAX_LINE_BYTES = 1 << 20


def _show(value: object) -> str:
    """``repr(value)``, cut to :data:`MAX_ECHO` characters."""
    text = repr(value)
    return text if len(text) <= MAX_ECHO else f"{text[:MAX_ECHO]}… ({len(text)} characters)"


def _as_float(name: str, value: object, expected: str = "a number") -> float:
    """``value`` (a real number, not a boolean) as a float, or a :class:`TrackInputError`."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise TrackInputError(f"{name}: expected {expected}, got {_show(value)}")
    try:
        return float(value)
    except (OverflowError, ValueError):
        raise TrackInputError(f"{name}: {_show(value)} is out of range") from None


def _real(name: str, value: object, bound: float = math.inf) -> float:
    """``value`` as a finite float with ``|value| <= bound``, or a :class:`TrackInputError`."""
    v = _as_float(name, value)
    if not math.isfinite(v):
        raise TrackInputError(f"{name}: expected a finite number, got {_show(value)}")
    if abs(v) > bound:
        raise TrackInputError(f"{name}: {_show(value)} is out of range (|{name}| <= {bound:g})")
    return v


def _reading(value: object) -> float | None:
    """``snr`` as a finite float, or ``None`` for no reading (``None`` or NaN)."""
    if value is None:
        return None
    v = _as_float("snr", value, "a number or null (no reading)")
    if math.isnan(v):
        return None
    if not math.isfinite(v):
        raise TrackInputError(f"snr: expected a finite number or null, got {_show(value)}")
    if abs(v) > MAX_ABS_SNR_DB:
        raise TrackInputError(
            f"snr: {_show(value)} dB is out of range (|snr| <= {MAX_ABS_SNR_DB:g})")
    return v


def check_input(t: object, x: object, y: object, snr: object = None, z: object = None
                ) -> tuple[float, float, float, float | None, float | None]:
    """``(t, x, y, snr or None, z or None)`` as floats if they are an input the tracker
    accepts (the module docstring's bounds; time order is the caller's), else a
    :class:`TrackInputError` naming the problem."""
    tv = _real("t", t, MAX_ABS_TIME_S)
    xv, yv = _real("x", x, MAX_ABS_POSITION_M), _real("y", y, MAX_ABS_POSITION_M)
    return tv, xv, yv, _reading(snr), None if z is None else _real("z", z, MAX_ABS_POSITION_M)


def parse_line(line: str) -> dict[str, Any] | None:
    """One JSON line → ``{"t", "x", "y", "snr", "z", "robot", "source"}`` (raw values,
    checked by :meth:`Tracker.step`; ``robot`` and ``source`` ``None`` when absent, for
    :class:`gmfloc.radio.multi_tracking.MultiTracker`).

    ``None`` for a blank line; :class:`TrackInputError` when it is not a JSON
    object with ``t``, ``x`` and ``y``. ``snr`` absent means no reading, ``z`` absent
    no height; other keys are ignored.
    """
    text = line.strip()
    if not text:
        return None
    try:
        obj = json.loads(text)
    except (ValueError, RecursionError) as exc:
        msg = str(exc) if isinstance(exc, ValueError) else "nested too deeply"
        raise TrackInputError(f"not valid JSON ({msg})") from None
    if not isinstance(obj, dict):
        raise TrackInputError(f"expected a JSON object, got {type(obj).__name__}")
    missing = [key for key in ("t", "x", "y") if key not in obj]
    if missing:
        raise TrackInputError(f"missing key(s) {', '.join(map(repr, missing))}")
    return {"t": obj["t"], "x": obj["x"], "y": obj["y"], "snr": obj.get("snr"),
            "z": obj.get("z"), "robot": obj.get("robot"), "source": obj.get("source")}


#: How many leading lines ``gmfloc radio track`` reads, at most, for a valid one to decide
#: between one robot's and several robots' tracking (:func:`names_robot`)
DECIDE_WITHIN = 1000


def names_robot(row: dict[str, Any] | None) -> bool | None:
    """Whether a parsed line (:func:`parse_line`) names a ``robot`` or a ``source`` —
    ``None`` when it cannot decide: a blank line, or a row :func:`check_input` refuses
    (it will be refused, so it must not choose the tracking mode)."""
    if row is None:
        return None
    try:
        check_input(row["t"], row["x"], row["y"], row["snr"], row["z"])
    except TrackInputError:
        return None
    return row["robot"] is not None or row["source"] is not None


def parse_counted(tracker: Any, line: str) -> dict[str, Any] | None:
    """:func:`parse_line`, counting a refused line in ``tracker.rejected``."""
    try:
        return parse_line(line)
    except TrackInputError:
        tracker.rejected += 1
        raise


def read_line(
    readline: Callable[[int], bytes | str], limit: int = MAX_LINE_BYTES
) -> tuple[str | None, int]:
    """The next line of a stream, by its ``readline(size)`` (binary or text):
    ``(text, size)`` — ``("", 0)`` at the end of the stream; ``(None, size)`` for a line
    longer than ``limit`` (newline excluded), which is read to its end in pieces of at
    most ``limit`` and dropped. Bytes that are not UTF-8 are replaced (the line is then
    refused as bad JSON)."""
    raw = readline(limit + 1)
    size = len(raw)
    newline = b"\n" if isinstance(raw, bytes) else "\n"
    if size > limit and not raw.endswith(newline):
        while True:  # skip to the next newline (or the end)
            more = readline(limit)
            size += len(more)
            if not more or more.endswith(newline):
                return None, size
    text = raw.decode("utf-8", errors="replace") if isinstance(raw, bytes) else raw
    return text, size


class Tracker:
    """A filter localising one radio source online (see the module docstring).

    ``filter`` a registered filter name, ``n_particles`` its N (ignored by the
    deterministic EKF/UKF), ``model`` a :class:`~gmfloc.models.RadioSNR` (default
    ``RadioSNR()``), ``rng`` a generator or an int seed (``None``: fresh entropy),
    ``prior`` ``(mean (2,), cov (2, 2))`` or ``None`` for ``N(p_1, prior_std² I)``,
    ``options`` the filter's keyword options on top of the study's defaults
    (:data:`~gmfloc.radio.localize.DEFAULT_OPTIONS`). ``estimate_offset`` adds the
    source's SNR offset to the state (:class:`~gmfloc.models.offset.WithOffset`, prior
    ``N(0, offset_std²)`` dB; a 2-entry ``prior`` is extended with it); the estimate
    stays the position and ``offset_db`` reports the offset. ``max_gap_s`` is the
    largest accepted step forward in time (s; ``None``: no limit). Bad settings (a
    prior that is not sensible: :func:`~gmfloc.radio.localize.check_prior`) raise
    :class:`~gmfloc.errors.GmflocError` here, before any input. ``warm_up`` runs one
    throwaway step on a separate copy of the filter first (it never touches ``rng``),
    so that the first real iteration time is not that of loading compiled kernels.
    ``estimate_slope`` adds the path-loss slope factor to the state (``WithSlope``;
    with ``estimate_offset`` too: ``WithOffset(WithSlope(model))``, state ``(x, y, a,
    b)``). ``model="generic"``: a radio nothing was calibrated on
    (:data:`~gmfloc.radio.calibrate.GENERIC_MODEL` with the offset and the slope in the
    state, :func:`~gmfloc.radio.calibrate.unknown_radio`); the offset's prior is then
    centred on what the first readings say (their median,
    :func:`~gmfloc.radio.calibrate.unknown_radio_prior`, ``offset_std`` default
    :data:`~gmfloc.radio.calibrate.GENERIC_OFFSET_STD`), so the filter starts at the
    input with the :data:`~gmfloc.radio.calibrate.GENERIC_FIRST_READINGS`-th reading and
    replays the inputs before it (which return the position prior, ``k`` 0): then the
    same numbers as :func:`~gmfloc.radio.localize.localize_track`.
    ``offset_std`` ``None``: :data:`~gmfloc.models.offset.DEFAULT_OFFSET_STD`.
    ``area``, ``recovery``, ``tempering``: the module
    docstring (``True``/``False`` or a
    :class:`~gmfloc.radio.guard.Recovery` / :class:`~gmfloc.radio.tempering.Tempering`).
    """

    def __init__(
        self,
        filter: str = "gmf",
        n_particles: int = 3000,
        model: RadioSNR | Literal["generic"] | None = None,
        rng: np.random.Generator | int | None = None,
        prior: tuple[ArrayLike, ArrayLike] | None = None,
        prior_std: float = PRIOR_STD_M,
        warm_up: bool = True,
        estimate_offset: bool = False,
        offset_std: float | None = None,
        max_gap_s: float | None = DEFAULT_MAX_GAP_S,
        area: ArrayLike | None = None,
        recovery: bool | Recovery = True,
        tempering: bool | Tempering = True,
        estimate_slope: bool = False,
        **options: Any,
    ) -> None:
        self.generic = isinstance(model, str)
        if self.generic and model != "generic":
            raise GmflocError(f"model: expected a RadioSNR model or 'generic', got {model!r}")
        if self.generic:
            estimate_offset = estimate_slope = True
            model = RadioSNR(**GENERIC_MODEL)
        if offset_std is None:
            offset_std = GENERIC_OFFSET_STD if self.generic else DEFAULT_OFFSET_STD
        self.model = model if model is not None else RadioSNR()
        self._radio = self.model  # the RadioSNR the offset / slope states wrap
        if max_gap_s is not None and (
            isinstance(max_gap_s, bool) or not isinstance(max_gap_s, numbers.Real)
            or not 0 < max_gap_s <= MAX_ABS_TIME_S
        ):
            raise GmflocError(f"max_gap_s: expected a number of seconds in (0, "
                              f"{MAX_ABS_TIME_S:g}] or None, got {max_gap_s!r}")
        self.max_gap_s = None if max_gap_s is None else float(max_gap_s)
        dim = getattr(self.model, "n", None)
        if dim != 2:
            raise GmflocError(f"model: expected a 2-D model (positions x, y), got n={dim!r}")
        self.offset_std = float(offset_std) if estimate_offset else None
        self.estimate_slope = bool(estimate_slope)
        if estimate_slope:
            self.model = WithSlope(self.model)
        if estimate_offset:
            self.model = WithOffset(self.model)
            self._with_offset(np.zeros(2), np.eye(2))  # checks offset_std
        self.filter_name = filter
        resolved = validate_setup([filter], n_particles, {filter: options}, self.model)
        self.options: dict[str, Any] = resolved[filter]
        self.prior_std = check_prior_std(prior_std)
        if prior is not None:
            try:
                mean, cov = prior
            except (TypeError, ValueError):
                raise GmflocError("prior: expected (mean (2,), cov (2, 2))") from None
            prior = check_prior(mean, cov)
        if not is_deterministic(filter) and rng is None:
            rng = np.random.default_rng()
        self.filter = make_filter(filter, self.model, n_particles=int(n_particles), rng=rng,
                                  **self.options)
        self.area = None if area is None else check_area(area)
        self.guard = Guard(self.filter, self.area,
                           (Recovery() if recovery is True else recovery) or None,
                           (Tempering() if tempering is True else tempering) or None)
        if warm_up:
            self._warm_up(n_particles)
        self._prior_position = prior
        self._pending: list[tuple[float, NDArray, float | None, tuple[float, float]]] = []
        self._initialized = False
        self.k = 0
        self.last_t: float | None = None
        self.last: TrackEstimate | None = None
        self.rejected = 0
        self.readings = 0
        self._times: list[float] = []  # each reading's step time (s): 8 B a reading
        self._components = 0
        self.recoveries = 0
        self.out_of_range = 0
        self.warnings: list[str] = []
        self._first: list[float] = []  # the first SCALE_CHECK_READINGS readings (dB)

    def _with_offset(self, mean: ArrayLike, cov: ArrayLike,
                     first_readings: list[float] | None = None) -> tuple[NDArray, NDArray]:
        """The position prior, extended with the slope's and the offset's when they are
        estimated (the generic model's offset centred on ``first_readings``)."""
        if self.generic and first_readings is not None:
            return unknown_radio_prior(self.model, mean, cov, first_readings, self.offset_std)
        if self.offset_std is None:
            return self.model.prior(mean, cov) if self.estimate_slope else (
                np.asarray(mean, dtype=float), np.asarray(cov, dtype=float))
        base = self.model.base
        if self.estimate_slope:
            mean, cov = base.prior(mean, cov)
        return self.model.prior(mean, cov, 0.0, self.offset_std)

    def _warm_up(self, n_particles: int) -> None:
        """One throwaway step on a copy of the filter with its own generator, so that the
        first real step does not pay for loading compiled kernels (a few 0.1 s)."""
        filt = make_filter(self.filter_name, self.model, n_particles=int(n_particles),
                           rng=np.random.default_rng(0), **self.options)
        filt.initialize(*self._with_offset(np.zeros(2), np.eye(2)))
        filter_step(filt, 1, 30.0, np.array([5.0, 0.0]))

    def step(self, t: float, x: float, y: float, snr: float | None = None,
             z: float | None = None) -> TrackEstimate:
        """One input: the robot at ``(x, y)`` m (height ``z`` m, or ``None``) at time ``t``
        s, with SNR ``snr`` dB or ``None`` (outside the valid range: no reading).

        Returns the estimate after it; raises :class:`TrackInputError` (state
        unchanged) for a refused input. An error of the filter itself on an
        accepted input (a numerical failure) propagates, and leaves the tracker
        unusable.
        """
        try:
            tv = _real("t", t, MAX_ABS_TIME_S)
            xv, yv = _real("x", x, MAX_ABS_POSITION_M), _real("y", y, MAX_ABS_POSITION_M)
            reading = _reading(snr)
            zv = None if z is None else _real("z", z, MAX_ABS_POSITION_M)
            if self.last_t is not None and tv < self.last_t:
                raise TrackInputError(
                    f"t: time going backwards ({tv!r} is before the last accepted {self.last_t!r})"
                )
            gap = self.max_gap_s
            if self.last_t is not None and gap is not None and tv - self.last_t > gap:
                raise TrackInputError(
                    f"t: a jump of {tv - self.last_t:g} s forward from the last accepted "
                    f"{self.last_t!r} (at most {gap:g} s: max_gap_s, --max-gap)"
                )
        except TrackInputError:
            self.rejected += 1
            raise
        lo, hi = snr_range()
        if reading is not None and not lo <= reading <= hi:
            reading = None
            self.out_of_range += 1
        z = reading
        p = np.array([xv, yv] if zv is None else [xv, yv, zv])
        if not self._initialized:
            if self._prior_position is None:  # around the first input's position
                self._prior_position = position_prior(p[:2], self.prior_std)
            if self.generic:  # the offset is centred on the first readings: wait for them
                self._pending.append((tv, p, z, (xv, yv)))
                first = [r for *_, r, _ in self._pending if r is not None]
                if len(first) < GENERIC_FIRST_READINGS:
                    self.last_t = tv
                    mean, cov = (np.array(a, dtype=float) for a in self._prior_position)
                    mean.setflags(write=False)
                    cov.setflags(write=False)
                    self.last = TrackEstimate(tv, mean, cov, 0, 0.0, 0, z is not None, None,
                                              False)
                    return self.last
                self.guard.start(self._with_offset(*self._prior_position, first),
                                 self._pending[0][1])
                self._initialized = True
                for row in self._pending[:-1]:  # the inputs before, replayed in the filter
                    self._advance(*row)
                self._pending = []
            else:
                self.guard.start(self._with_offset(*self._prior_position), p)
                self._initialized = True
        return self._advance(tv, p, z, (xv, yv))

    def _advance(self, tv: float, p: NDArray, z: float | None, xy: tuple[float, float]
                 ) -> TrackEstimate:
        """One filter step (predict / update / recovery / estimate) of an accepted input."""
        k = self.k + 1
        mean, cov, dt, recovered, _ = self.guard.step(k, tv, z, p)
        n = int(self.filter.n_components)
        self.recoveries += int(recovered)
        self.k, self.last_t = k, tv
        if z is not None:
            self.readings += 1
            self._times.append(float(dt))
            self._check_scale(z)
        self._components += n
        offset = None if self.offset_std is None else float(mean[self.model.offset_index])
        mean, cov = np.array(mean[:2], dtype=float), np.array(cov[:2, :2], dtype=float)
        mean.setflags(write=False)
        cov.setflags(write=False)
        self.last = TrackEstimate(tv, mean, cov, n, dt, k, z is not None, offset, recovered)
        self._last_xy = xy
        return self.last

    def refuse(self, problem: str) -> TrackInputError:
        """Count an input refused outside :meth:`feed` (e.g. a line too long to read:
        :func:`read_line`); return the :class:`TrackInputError` to report."""
        self.rejected += 1
        return TrackInputError(problem)

    def feed(self, line: str) -> TrackEstimate | None:
        """One JSON line (see :func:`parse_line`) → :meth:`step`; ``None`` for a blank line."""
        row = parse_counted(self, line)
        if row is None:
            return None
        return self.step(row["t"], row["x"], row["y"], row["snr"], row["z"])

    def next_waypoint(self, map: Any, policy: str = "info", **options: Any) -> NDArray:
        """The next waypoint ``(x, y)`` (m) to drive to from the last input's position, by
        the search ``policy`` (:mod:`gmfloc.radio.search`: ``info``, ``greedy``,
        ``explore``) on ``map`` (a floor plan, a scenario, a ROS map YAML or a scenario
        file: :func:`gmfloc.radio.search.online.load_map`), from the filter's belief.
        ``options``: ``rng`` (the policy's generator or seed, default 0: the filter's is
        never drawn from), ``speed_mps``, ``rate_hz`` and the policy's options. The planner
        is kept between calls (for the same ``map``, ``policy`` and ``options``); its last
        :class:`~gmfloc.radio.search.Decision` (with the A* path) is
        ``self.planner.last``."""
        from gmfloc.radio.search.online import WaypointPlanner

        if self.last is None:
            raise GmflocError("next_waypoint: no input yet (the robot's position is unknown)")
        key = (id(map), policy, tuple(sorted(options.items())))
        if getattr(self, "_planner_key", None) != key:
            self.planner = WaypointPlanner(map, policy, **options)
            self._planner_key = key
        dec = self.planner.next(self.filter.belief, self._last_xy, self.model,
                                self.guard.tempering)
        return np.array(dec.goal, dtype=float)

    def _check_scale(self, z: float) -> None:
        """After :data:`SCALE_CHECK_READINGS` readings, once: a
        :func:`~gmfloc.radio.calibrate.scale_warning` of their median against the model
        in the search area (its diagonal as the farthest distance) joins
        :attr:`warnings` (the generic model, which has no scale, is not checked)."""
        if self.generic or len(self._first) >= SCALE_CHECK_READINGS:
            return
        self._first.append(z)
        if len(self._first) == SCALE_CHECK_READINGS and self.guard.area is not None:
            a = self.guard.area
            w = scale_warning(self._radio, np.array(self._first), math.hypot(*(a[2:] - a[:2])),
                              self.offset_std or 0.0,
                              DEFAULT_SLOPE_STD if self.estimate_slope else 0.0)
            if w is not None:
                self.warnings.append(w)

    def summary(self) -> dict[str, Any]:
        """JSON-able: ``{"filter", "inputs", "steps", "readings", "rejected",
        "iteration_time_s", "iteration_time_iqr_s"`` (median and interquartile range over
        the steps with a reading, ``None`` if none),
        ``"mean_mixtures", "recoveries", "out_of_range", "area"`` (the search area now,
        ``[xmin, ymin, xmax, ymax]``), ``"last"`` (the last :meth:`TrackEstimate.to_dict`
        or ``None``), ``"warnings"`` (:attr:`warnings`)``}``."""
        return {
            "filter": self.filter_name,
            "inputs": self.k + self.rejected,
            "steps": self.k,
            "readings": self.readings,
            "rejected": self.rejected,
            **iteration_times(self._times),
            "mean_mixtures": self._components / self.k if self.k else None,
            "recoveries": self.recoveries,
            "out_of_range": self.out_of_range,
            "area": None if self.guard.area is None else floats(self.guard.area),
            "last": None if self.last is None else self.last.to_dict(),
            "warnings": list(self.warnings),
        }
