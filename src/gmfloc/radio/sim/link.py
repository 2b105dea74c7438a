"""The robots' radio link: which readings of the other robots arrive, and when.

In decentralised fusion (:mod:`gmfloc.radio.fusion`) every robot sends each of its
rows to the others. A :class:`Link` loses each message independently with
probability ``drop`` and delays the others by ``δ ~ U(0, delay_s)`` s (a row taken at
``t`` arrives at ``t + δ``)::

    from gmfloc.radio.sim.link import Link

    arrive = Link(drop=0.2, delay_s=5.0).arrivals(track.t, rng)   # NaN: lost

A robot's own rows arrive at once (``t``). Every draw comes from the generator passed
in: ``drop`` uniform draws first, then the delays, so a seed fixes the deliveries.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import GmflocError

__all__ = ["Link"]


@dataclass(frozen=True)
class Link:
    """A lossy, delaying link: ``drop`` ∈ [0, 1] the probability a message is lost,
    ``delay_s`` ≥ 0 the largest delay (s; delays uniform in ``[0, delay_s]``)."""

    drop: float = 0.0
    delay_s: float = 0.0

    def __post_init__(self) -> None:
        for name, v, hi in (("drop", self.drop, 1.0), ("delay_s", self.delay_s, 1e7)):
            if isinstance(v, bool) or not isinstance(v, int | float) or not (
                    math.isfinite(v) and 0.0 <= v <= hi):
                raise GmflocError(f"link {name}: expected a number in [0, {hi:g}], got {v!r}")

    def arrivals(self, t: ArrayLike, rng: np.random.Generator) -> NDArray:
        """Arrival times ``(K,)`` s of messages sent at ``t`` ``(K,)`` s; NaN for a lost one."""
        t = np.asarray(t, dtype=float).reshape(-1)
        lost = rng.random(t.shape[0]) < self.drop
        out = t + rng.uniform(0.0, self.delay_s, t.shape[0])
        out[lost] = np.nan
        return out
