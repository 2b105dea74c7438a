"""Online tracking of several sources from several robots: one joint belief per source.

:class:`~gmfloc.radio.tracking.Tracker` follows one source with one robot's inputs.
A :class:`MultiTracker` takes inputs that name their ``robot`` and ``source`` and keeps
one :class:`~gmfloc.radio.fusion.JointFilter` per source, created when the source is
first named; every robot's readings of a source update that source's filter
(:mod:`gmfloc.radio.fusion`: a step per time stamp, one prediction, the step's
readings applied one after the other)::

    from gmfloc.radio.multi_tracking import MultiTracker

    mt = MultiTracker("gmf", n_particles=1000, seed=1, latency_s=2.0)
    for est in mt.step(t=0.0, x=29.0, y=3.0, snr=41.0, robot="r1", source="s1"):
        est["source"], est["estimate"], est["readings"]
    mt.flush(); mt.summary()["sources"]["s1"]

**Latency.** A step is applied once the newest time seen has passed it by
``latency_s`` (so a robot whose readings arrive up to ``latency_s`` late over the link
is fused in time order); the outputs of :meth:`MultiTracker.step` are the steps it
made ready, of any source. A reading later than that is applied with the next step
and counted (``late``). With ``latency_s = 0`` a time stamp's step is applied as soon
as a later time arrives (the readings of several robots at one time stamp are one
step), so the output lags one input; :meth:`MultiTracker.flush` applies the rest at
the end of the input.

**Checks** as the tracker's (:func:`~gmfloc.radio.tracking.check_input`): a refused
input raises :class:`~gmfloc.radio.tracking.TrackInputError` and changes nothing but
the ``rejected`` count; one robot's times must not go backwards; ``robot`` and
``source`` ids follow the log format's rules (default ``"r1"`` and ``"s1"``).

**Seeds.** Source ``s``'s filter draws from
:func:`~gmfloc.radio.localize.track_rng` ``(seed, "source", s)``, as
``gmfloc radio localize --fuse`` does, so the same inputs with the same prior and a fixed
``area`` give the beliefs of the log's fusion (without an area, the area grows with the
path walked so far, as the tracker's).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from gmfloc.errors import GmflocError
from gmfloc.files import floats
from gmfloc.filters import make_filter
from gmfloc.models.radio import RadioSNR
from gmfloc.radio.fusion import FusedStep, JointFilter, Reading, check_seconds
from gmfloc.radio.guard import Guard, Recovery
from gmfloc.radio.localize import (
    PRIOR_STD_M,
    check_area,
    check_prior,
    check_prior_std,
    position_prior,
    track_rng,
    validate_setup,
)
from gmfloc.radio.log_format import check_robot_id
from gmfloc.radio.tempering import Tempering, snr_range
from gmfloc.radio.tracking import TrackInputError, check_input, parse_counted

__all__ = ["MultiTracker", "step_dict"]


def step_dict(source: str, step: FusedStep) -> dict[str, Any]:
    """JSON-able output of one applied step of ``source``: ``{"source", "t", "k",
    "estimate": [x, y], "cov", "n_components", "iteration_time_s", "readings",
    "robots", "late", "recovered"}``."""
    return {"source": source, "t": step.t, "k": step.k, "estimate": floats(step.mean[:2]),
            "cov": [floats(row) for row in step.cov[:2, :2]],
            "n_components": step.n_components, "iteration_time_s": step.seconds,
            "readings": step.readings, "robots": list(step.robots), "late": step.late,
            "recovered": step.recovered}


class MultiTracker:
    """Several sources, several robots, online (module docstring).

    ``filter``, ``n_particles``, ``model``, ``options`` as for
    :class:`~gmfloc.radio.tracking.Tracker`; ``seed`` an integer (each source's
    generator is derived from it); ``priors`` source id → ``(mean, cov)`` (a source
    without one gets ``prior``, else ``N(p_1, prior_std² I)`` around the first position
    it is heard from); ``area``, ``recovery``, ``tempering`` as the tracker's (one of
    each per source); ``latency_s`` the latency window (s).
    """

    def __init__(
        self,
        filter: str = "gmf",
        n_particles: int = 3000,
        model: RadioSNR | None = None,
        seed: int = 0,
        prior: tuple[ArrayLike, ArrayLike] | None = None,
        priors: Mapping[str, tuple[ArrayLike, ArrayLike]] | None = None,
        prior_std: float = PRIOR_STD_M,
        area: ArrayLike | None = None,
        recovery: bool = True,
        tempering: bool = True,
        latency_s: float = 0.0,
        **options: Any,
    ) -> None:
        self.model = model if model is not None else RadioSNR()
        if getattr(self.model, "n", None) != 2:
            raise GmflocError("model: expected a 2-D model (positions x, y)")
        self.filter_name = filter
        self.n_particles = int(n_particles)
        self.options = validate_setup([filter], n_particles, {filter: options},
                                      self.model)[filter]
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise GmflocError(f"seed: expected an integer >= 0, got {seed!r}")
        self.seed = seed
        self.prior_std = check_prior_std(prior_std)
        self.prior = None if prior is None else check_prior(*prior)
        self.priors = {str(s): check_prior(*p) for s, p in (priors or {}).items()}
        self.area = None if area is None else check_area(area)
        self.recovery, self.tempering = bool(recovery), bool(tempering)
        self.latency_s = check_seconds("latency_s", latency_s)
        self.sources: dict[str, JointFilter] = {}
        self.last_t: dict[str, float] = {}  # per robot
        self.newest: float | None = None
        self.rejected = self.inputs = self.out_of_range = 0

    def _source(self, sid: str, xy: np.ndarray) -> JointFilter:
        joint = self.sources.get(sid)
        if joint is None:
            filt = make_filter(self.filter_name, self.model, n_particles=self.n_particles,
                               rng=track_rng(self.seed, "source", sid), **self.options)
            guard = Guard(filt, self.area, Recovery() if self.recovery else None,
                          Tempering() if self.tempering else None)
            joint = self.sources[sid] = JointFilter(guard, self.latency_s)
            prior = self.priors.get(sid) or self.prior or position_prior(xy[:2], self.prior_std)
            joint.start(prior, xy)
        return joint

    def step(self, t: object, x: object, y: object, snr: object = None, z: object = None,
             robot: object = None, source: object = None) -> list[dict[str, Any]]:
        """One input; returns the steps it made ready (:func:`step_dict`, in time order
        per source). :class:`~gmfloc.radio.tracking.TrackInputError` for a refused one."""
        try:
            tv, xv, yv, reading, zv = check_input(t, x, y, snr, z)
            rid = "r1" if robot is None else robot
            sid = "s1" if source is None else source
            for name, v in (("robot", rid), ("source", sid)):
                if not isinstance(v, str):
                    raise TrackInputError(f"{name}: expected a string id, got {v!r}")
                try:
                    check_robot_id(v)
                except ValueError as exc:
                    raise TrackInputError(f"{name}: {exc}") from None
            last = self.last_t.get(rid)
            if last is not None and tv < last:
                raise TrackInputError(f"t: time going backwards for robot {rid!r} ({tv!r} "
                                      f"is before its last accepted {last!r})")
        except TrackInputError:
            self.rejected += 1
            raise
        lo, hi = snr_range()
        if reading is not None and not lo <= reading <= hi:
            reading, self.out_of_range = None, self.out_of_range + 1
        self.inputs += 1
        self.last_t[rid] = tv
        p = np.array([xv, yv] if zv is None else [xv, yv, zv])
        self._source(sid, p).push(Reading(tv, rid, p, reading))
        self.newest = tv if self.newest is None else max(self.newest, tv)
        return self._advance(self.newest)

    def _advance(self, now: float) -> list[dict[str, Any]]:
        out = []
        for sid, joint in self.sources.items():
            # latency 0: a time stamp is complete only once a later one arrives (several
            # robots' readings of one time), so the horizon stays just before `now`
            horizon = now if self.latency_s > 0 else math.nextafter(now, -math.inf)
            out += [step_dict(sid, s) for s in joint.advance(horizon)]
        return out

    def refuse(self, problem: str) -> TrackInputError:
        """Count an input refused outside :meth:`feed` (a line too long to read); return
        the :class:`~gmfloc.radio.tracking.TrackInputError` to report."""
        self.rejected += 1
        return TrackInputError(problem)

    def feed(self, line: str) -> list[dict[str, Any]] | None:
        """One JSON line (:func:`~gmfloc.radio.tracking.parse_line`, with ``robot`` and
        ``source``) → :meth:`step`; ``None`` for a blank line."""
        row = parse_counted(self, line)
        if row is None:
            return None
        return self.step(**row)

    def flush(self) -> list[dict[str, Any]]:
        """Apply every buffered step (the end of the input)."""
        out = []
        for sid, joint in self.sources.items():
            out += [step_dict(sid, s) for s in joint.flush()]
        return out

    def summary(self) -> dict[str, Any]:
        """JSON-able: ``{"filter", "inputs", "rejected", "out_of_range", "latency_s",
        "sources": {id: {"steps", "received", "applied", "late", "pending", "last"}}}``."""
        return {
            "filter": self.filter_name, "inputs": self.inputs + self.rejected,
            "rejected": self.rejected, "out_of_range": self.out_of_range,
            "latency_s": self.latency_s,
            "sources": {sid: {**j.state(), "last": None if j.last is None
                              else step_dict(sid, j.last)} for sid, j in self.sources.items()},
        }
