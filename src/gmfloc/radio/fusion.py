"""Joint fusion: one belief per radio source from every robot's readings of it.

The paper's robots each localise their own radio alone; here every robot hears every
radio, and each radio ``s`` has **one filter** updated by all the robots' readings of
``s`` in time order. A :class:`JointFilter` is that filter with its input buffer::

    from gmfloc.radio.fusion import localize_joint

    res = localize_joint(log.tracks_of("s1"), "gmf", 3000, rng, prior)
    res["t"], res["mean"], res["error"], res["readings"], res["late"]

**Steps.** Readings are grouped into steps by their time stamp: the readings with the
same ``t`` (or, with ``step_s``, the same bin ``floor(t / step_s)``) form one step
``k``. A step is one prediction (the source's random walk, ``Q`` once per step — not
once per reading, so two robots do not make the source wander twice as fast) followed
by the step's readings applied **sequentially**, one EKF / likelihood update each, in
the order of the robots' ids (``Guard.step(..., predict=False)`` after the first). For
independent readings given the state, ``p(z_a, z_b | s) = p(z_a | s) p(z_b | s)``, so
the sequential updates are the one joint update of the stacked measurement for the
particle filters exactly and for the EKF-form filters (GMF, PGM, EKF, UKF) up to the
re-linearisation at the updated mean (which is the iterated, slightly more accurate
form). A step whose rows have no reading is a prediction only. Each reading keeps its
own tempering weight and recovery score (:mod:`gmfloc.radio.localize`): readings of
two robots at one time less than ``cell_m`` apart are one reading's worth (merged).

**Latency window.** Readings may arrive out of order (over a radio link). They are
held in a buffer and a step is applied only when the *horizon* ``now − latency_s``
has passed its time (:meth:`JointFilter.advance`), so every reading up to
``latency_s`` late is applied in its right place. A reading later than that — its
step already applied — is **late**: it is not dropped but applied with the next step
(for a static source a reading's information does not age; only the random walk's
``Q`` between its time and that step is not undone); each one is counted (``late`` in
the results and summaries). :meth:`JointFilter.flush` applies whatever is buffered.

**Determinism.** The order of the updates depends on the readings only (time, then
robot id), never on their arrival order; so two robots running the same fusion with
the same seed on the same readings hold the same belief — the decentralised mode of
``gmfloc radio bench --fusion decentralised`` (:func:`fuse_arrivals`: each robot's
filter of each source fed with its own readings at once and the others' as a lossy,
delayed link delivers them, :class:`gmfloc.radio.sim.link.Link`).

Every filter of the registry works: the filter is used through the same
:class:`~gmfloc.radio.guard.Guard` as :func:`~gmfloc.radio.localize.localize_track`.
A single track with at most one reading per step gives exactly ``localize_track``'s
estimates (same seed).
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import GmflocError
from gmfloc.filters import make_filter
from gmfloc.models.radio import RadioSNR
from gmfloc.numerics import kernels
from gmfloc.radio.guard import Guard, Recovery, default_area
from gmfloc.radio.localize import check_area, check_prior, check_track
from gmfloc.radio.logs import Track
from gmfloc.radio.tempering import Tempering

__all__ = ["FusedStep", "JointFilter", "Reading", "check_seconds", "fuse_arrivals",
           "localize_joint",
           "readings_of", "rows_of_steps"]


@dataclass(frozen=True)
class Reading:
    """One row of one robot: time ``t`` (s), ``robot`` id, ``position`` ``(x, y)`` or
    ``(x, y, z)`` (m), ``snr`` (dB) or ``None`` (no reading)."""

    t: float
    robot: str
    position: NDArray
    snr: float | None


@dataclass(frozen=True)
class FusedStep:
    """One applied step of a :class:`JointFilter`: step number ``k``, time ``t`` (s),
    the estimate ``mean`` ``(n,)`` / ``cov`` ``(n, n)`` after it, ``n_components``,
    ``seconds`` (wall time of the prediction and every update), ``readings`` (how many
    readings were applied), ``robots`` (whose), ``late`` (how many of them were late),
    ``recovered`` (a recovery fired)."""

    k: int
    t: float
    mean: NDArray
    cov: NDArray
    n_components: int
    seconds: float
    readings: int
    robots: tuple[str, ...]
    late: int
    recovered: bool


def check_seconds(name: str, value: object, positive: bool = False) -> float:
    """``value`` as a float if it is a finite number of seconds ``>= 0`` (``> 0`` with
    ``positive``), else a :class:`GmflocError` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not (
            math.isfinite(value) and (value > 0 if positive else value >= 0)):
        raise GmflocError(f"{name}: expected a number of seconds {'>' if positive else '>='} "
                          f"0, got {value!r}")
    return float(value)


def readings_of(tracks: Sequence[Track]) -> list[Reading]:
    """Every row of ``tracks`` as a :class:`Reading`, sorted by time then robot id."""
    out = []
    for tr in tracks:
        pos = tr.positions
        for i in range(len(tr)):
            s = float(tr.snr[i])
            out.append(Reading(float(tr.t[i]), tr.robot, pos[i], s if math.isfinite(s) else None))
    out.sort(key=lambda r: (r.t, r.robot))
    return out


class JointFilter:
    """One source's filter fed by every robot's readings through a latency buffer
    (module docstring). ``guard`` the :class:`~gmfloc.radio.guard.Guard` around the
    filter (area, recovery, tempering); ``latency_s`` ≥ 0 the window (s) during which
    a reading may arrive late and still be applied in its place; ``step_s`` ``None``
    (a step per time stamp) or the width (s) of a step's time bin.

    :meth:`start` initialises, :meth:`push` buffers one :class:`Reading`,
    :meth:`advance` applies the steps the horizon has passed, :meth:`flush` the rest.
    Counters: ``received``, ``late``, ``applied`` (readings), ``k`` (steps).
    """

    def __init__(self, guard: Guard, latency_s: float = 0.0, step_s: float | None = None
                 ) -> None:
        self.guard = guard
        self.latency_s = check_seconds("latency_s", latency_s)
        self.step_s = None if step_s is None else check_seconds("step_s", step_s, positive=True)
        self._pending: list[tuple[float, float, str, int, Reading]] = []  # a heap
        self._seq = itertools.count()
        self._late: list[Reading] = []
        self._done: float | None = None  # the key of the last applied step
        self.k = 0
        self.received = self.late = self.applied = 0
        self.last: FusedStep | None = None

    def key(self, t: float) -> float:
        """The step a time ``t`` (s) belongs to: ``t``, or its bin's start."""
        return t if self.step_s is None else math.floor(t / self.step_s) * self.step_s

    def start(self, prior: tuple[NDArray, NDArray], xy: ArrayLike) -> None:
        """Initialise the filter with ``prior`` (``xy`` a first robot position)."""
        self.guard.start(prior, xy)

    def push(self, reading: Reading) -> None:
        """Buffer ``reading``; one whose step is already applied is counted as late and
        held for the next step."""
        self.received += 1
        if self._done is not None and self.key(reading.t) <= self._done:
            if reading.snr is not None:  # a late row without a reading carries nothing
                self.late += 1
                self._late.append(reading)
            return
        heapq.heappush(self._pending, (self.key(reading.t), reading.t, reading.robot,
                                       next(self._seq), reading))

    def advance(self, now: float) -> list[FusedStep]:
        """Apply, in time order, every buffered step at or before ``now − latency_s``."""
        horizon = self.key(now - self.latency_s)
        out = []
        heap = self._pending
        while heap and heap[0][0] <= horizon:
            kt = heap[0][0]
            group = []
            while heap and heap[0][0] == kt:
                group.append(heapq.heappop(heap)[4])
            out.append(self._apply(group))
        return out

    def pending_steps(self) -> list[float]:
        """The keys of the buffered steps, in order."""
        return sorted({e[0] for e in self._pending})

    def flush(self) -> list[FusedStep]:
        """Apply everything buffered (the late readings too)."""
        out = self.advance(math.inf)
        if self._late:
            last = self.last
            t = last.t if last is not None else self._late[0].t
            out.append(self._apply([], t))
        return out

    def _apply(self, group: list[Reading], t: float | None = None) -> FusedStep:
        late, self._late = self._late, []
        t = max(r.t for r in group) if group else float(t)  # type: ignore[arg-type]
        with_reading = [r for r in group if r.snr is not None] + late
        k = self.k + 1
        seconds, recovered, predicted = 0.0, False, False
        guard = self.guard
        if not with_reading:
            mean, cov, seconds, recovered, _ = guard.step(k, t, None, group[0].position)
        for r in with_reading:
            mean, cov, dt, rec, scale = guard.step(k, t, r.snr, r.position,
                                                   predict=not predicted)
            predicted = predicted or scale != math.inf  # a merged reading calls no filter
            seconds += dt
            recovered = recovered or rec
        self.k = k
        self._done = self.key(t)
        self.applied += len(with_reading)
        self.last = FusedStep(k, t, mean, cov, int(guard.filt.n_components), seconds,
                              len(with_reading), tuple(dict.fromkeys(r.robot for r in
                                                                     with_reading)),
                              len(late), recovered)
        return self.last

    def state(self) -> dict[str, Any]:
        """JSON-able counters: ``steps``, ``received``, ``applied``, ``late``,
        ``pending`` (buffered, not yet applied), ``latency_s``."""
        return {"steps": self.k, "received": self.received, "applied": self.applied,
                "late": self.late, "pending": len(self._pending) + len(self._late),
                "latency_s": self.latency_s}


def _joint_filter(
    tracks: Sequence[Track], filter_name: str, n_particles: int,
    rng: np.random.Generator | None, prior: tuple[NDArray, NDArray], model: Any,
    options: Mapping[str, Any] | None, area: ArrayLike | None, recovery: bool | Recovery,
    tempering: bool | Tempering, latency_s: float, step_s: float | None,
) -> tuple[JointFilter, NDArray]:
    """The started :class:`JointFilter` of ``tracks`` and its search area (checked)."""
    if not tracks:
        raise GmflocError("tracks: expected at least one track of the source")
    model = model or RadioSNR()
    filt = make_filter(filter_name, model, n_particles=int(n_particles), rng=rng,
                       **dict(options or {}))
    heard = [tr for tr in tracks if tr.n_readings > 0]
    if not heard:
        raise GmflocError(f"source {tracks[0].source!r}: no readings at all in "
                          f"{len(tracks)} tracks")
    for tr in heard:
        check_track(tr)
    try:
        prior = check_prior(*prior, n=model.n)
    except (TypeError, ValueError) as exc:
        raise GmflocError(f"prior: {exc}") from None
    xy = np.concatenate([tr.xy for tr in tracks])
    box = check_area(area) if area is not None else default_area(xy)
    rec = (Recovery() if recovery is True else recovery) or None
    temp = (Tempering() if tempering is True else tempering) or None
    joint = JointFilter(Guard(filt, box, rec, temp), latency_s, step_s)
    first = min(tracks, key=lambda tr: (float(tr.t[0]), tr.robot))
    joint.start(prior, first.positions[0])
    kernels.warm_up()
    return joint, box


def _stack(steps: Sequence[FusedStep], truth: NDArray | None, box: NDArray,
           joint: JointFilter) -> dict[str, Any]:
    mean = np.array([s.mean[:2] for s in steps], dtype=float).reshape(-1, 2)
    return {
        "t": np.array([s.t for s in steps], dtype=float),
        "mean": mean,
        "cov": np.array([s.cov[:2, :2] for s in steps], dtype=float).reshape(-1, 2, 2),
        "error": None if truth is None else np.linalg.norm(mean - truth[None, :2], axis=1),
        "n_components": np.array([s.n_components for s in steps], dtype=np.int64),
        "iter_s": np.array([s.seconds for s in steps], dtype=float),
        "readings": np.array([s.readings for s in steps], dtype=np.int64),
        "measured": np.array([s.readings > 0 for s in steps], dtype=bool),
        "recovered": np.array([s.recovered for s in steps], dtype=bool),
        "late": int(joint.late),
        "area": box,
    }


def localize_joint(
    tracks: Sequence[Track],
    filter_name: str,
    n_particles: int,
    rng: np.random.Generator | None,
    prior: tuple[NDArray, NDArray],
    model: Any = None,
    options: Mapping[str, Any] | None = None,
    capture_steps: Sequence[int] = (),
    *,
    area: ArrayLike | None = None,
    recovery: bool | Recovery = True,
    tempering: bool | Tempering = True,
    step_s: float | None = None,
) -> dict[str, Any]:
    """One filter over every track of one source (module docstring), offline: every
    reading is known, so none is late.

    ``tracks`` the robots' tracks of the source (``RadioLog.tracks_of``; the truth is
    the first track's ``source_xy``), the rest as
    :func:`~gmfloc.radio.localize.localize_track` (``area`` default: the
    :func:`~gmfloc.radio.guard.default_area` of all the tracks' positions). Returns
    ``{"t" (S,), "mean" (S, 2), "cov" (S, 2, 2), "error" (S,) or None,
    "n_components" (S,), "iter_s" (S,), "readings" (S,) readings applied per step,
    "measured" (S,), "recovered" (S,), "late" 0, "area" (4,), "beliefs" {k: Mixture},
    "robots" [ids]}`` for the ``S`` steps.
    """
    joint, box = _joint_filter(tracks, filter_name, n_particles, rng, prior, model, options,
                               area, recovery, tempering, 0.0, step_s)
    wanted = {int(s) for s in capture_steps}
    beliefs = {}
    steps: list[FusedStep] = []
    for r in readings_of(tracks):
        joint.push(r)
    # one step at a time, so that the beliefs asked for can be copied
    for key in joint.pending_steps():
        for st in joint.advance(key + joint.latency_s):
            steps.append(st)
            if st.k in wanted:
                beliefs[st.k] = joint.guard.filt.belief.copy()
    res = _stack(steps, tracks[0].source_xy, box, joint)
    res["beliefs"] = beliefs
    res["robots"] = [tr.robot for tr in tracks]
    return res


def rows_of_steps(step_t: ArrayLike, t: ArrayLike) -> NDArray:
    """For each row time ``t`` (K,), the index of the last step at or before it in the
    step times ``step_t`` (S,) (−1: before the first step)."""
    return np.searchsorted(np.asarray(step_t, float), np.asarray(t, float), side="right") - 1


def fuse_arrivals(
    tracks: Sequence[Track],
    arrivals: Sequence[ArrayLike],
    eval_t: ArrayLike,
    filter_name: str,
    n_particles: int,
    rng: np.random.Generator | None,
    prior: tuple[NDArray, NDArray],
    model: Any = None,
    options: Mapping[str, Any] | None = None,
    *,
    latency_s: float = 0.0,
    area: ArrayLike | None = None,
    recovery: bool | Recovery = True,
    tempering: bool | Tempering = True,
    step_s: float | None = None,
    capture: Sequence[int] = (),
) -> dict[str, Any]:
    """One robot's online fusion of one source: row ``i`` of ``tracks[j]`` reaches it at
    ``arrivals[j][i]`` (s; NaN: never, the link dropped it), and its belief is read at
    the times ``eval_t`` (E,) — after every row that has arrived by then is pushed and
    :meth:`JointFilter.advance` has run with ``now = eval_t``.

    Returns ``{"t" (E,), "mean" (E, 2), "cov" (E, 2, 2), "error" (E,) or None, "steps"
    (the applied steps, as :func:`localize_joint`'s arrays), "late", "received",
    "dropped", "beliefs" {e: Mixture}}`` — ``beliefs`` at the 1-based evaluations ``e``
    in ``capture``; before its first step the estimate is the prior.
    """
    joint, box = _joint_filter(tracks, filter_name, n_particles, rng, prior, model, options,
                               area, recovery, tempering, latency_s, step_s)
    events = []
    for tr, arr in zip(tracks, arrivals, strict=True):
        a = np.asarray(arr, dtype=float).reshape(-1)
        if a.shape != (len(tr),):
            raise GmflocError(f"arrivals: expected ({len(tr)},) times for robot "
                              f"{tr.robot!r}, got {a.shape}")
        pos = tr.positions
        for i in np.flatnonzero(np.isfinite(a)):
            s = float(tr.snr[i])
            events.append((float(a[i]), float(tr.t[i]), tr.robot,
                           Reading(float(tr.t[i]), tr.robot, pos[i],
                                   s if math.isfinite(s) else None)))
    events.sort(key=lambda e: e[:3])
    eval_t = np.asarray(eval_t, dtype=float).reshape(-1)
    prior_mean = np.asarray(prior[0], dtype=float)[:2]
    prior_cov = np.asarray(prior[1], dtype=float)[:2, :2]
    mean = np.empty((eval_t.shape[0], 2))
    cov = np.empty((eval_t.shape[0], 2, 2))
    steps: list[FusedStep] = []
    wanted = {int(c) for c in capture}
    beliefs = {}
    j = 0
    for e, now in enumerate(eval_t):
        while j < len(events) and events[j][0] <= now:
            joint.push(events[j][3])
            j += 1
        steps += joint.advance(float(now))
        last = joint.last
        mean[e], cov[e] = (prior_mean, prior_cov) if last is None else (
            last.mean[:2], last.cov[:2, :2])
        if e + 1 in wanted:
            beliefs[e + 1] = joint.guard.filt.belief.copy()
    truth = tracks[0].source_xy
    return {
        "t": eval_t,
        "mean": mean,
        "cov": cov,
        "error": None if truth is None else np.linalg.norm(mean - truth[None, :2], axis=1),
        "steps": _stack(steps, truth, box, joint),
        "late": int(joint.late),
        "received": int(joint.received),
        "dropped": int(sum(int(np.sum(~np.isfinite(np.asarray(a, float))))
                           for a in arrivals)),
        "beliefs": beliefs,
    }
