"""The one run loop every study, benchmark and tracker uses.

- :func:`filter_step` — one step ``k``: ``predict(k)``, ``update(k, z, context)``
  when there is a measurement, ``estimate()`` when asked, timed together with
  ``clock``; a :class:`StepResult`.
- :func:`run_filter` — :func:`filter_step` over a sequence of ``(z, context)``
  pairs for ``k = first, first + 1, …``; a :class:`FilterRun` of stacked arrays,
  with copies of the belief at the steps asked for.

Neither draws a random number itself (``estimate()`` draws none), so a loop
written by hand with the same calls gives bit-identical results.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.filters.base import Filter, Mixture
from gmfloc.numerics import kernels

__all__ = ["FilterRun", "StepResult", "filter_step", "run_filter"]


@dataclass(frozen=True)
class StepResult:
    """What one :func:`filter_step` gives.

    ``mean`` ``(n,)`` and ``cov`` ``(n, n)`` the estimate (``None`` when not
    estimated), ``n_components`` the filter's mixture size after the step,
    ``seconds`` the wall time of the predict / update / estimate calls, ``measured``
    whether ``z`` held a value (an update was made), ``log_evidence`` the filter's
    ``log p(z_k | z_{1:k−1})`` of the update (NaN when there was no reading).
    """

    k: int
    mean: NDArray | None
    cov: NDArray | None
    n_components: int
    seconds: float
    measured: bool
    log_evidence: float = float("nan")


@dataclass(frozen=True)
class FilterRun:
    """The stacked :class:`StepResult` of :func:`run_filter`, ``K`` steps.

    ``k`` ``(K,)`` the step numbers; ``mean`` ``(K, n)`` and ``cov`` ``(K, n, n)``
    the estimates (``None`` when run with ``estimate=False``); ``n_components``
    ``(K,)``; ``seconds`` ``(K,)`` per-step wall time (:attr:`StepResult.seconds`);
    ``measured`` ``(K,)`` bool; ``log_evidence`` ``(K,)`` (NaN at steps without a
    reading; their sum over the measured steps is the log marginal likelihood of the
    readings, ``log p(z_{1:K})``); ``beliefs`` ``{k: Mixture}`` copies of the belief
    after the steps in ``capture``.
    """

    k: NDArray
    mean: NDArray | None
    cov: NDArray | None
    n_components: NDArray
    seconds: NDArray
    measured: NDArray
    beliefs: dict[int, Mixture] = field(default_factory=dict)
    log_evidence: NDArray = field(default_factory=lambda: np.zeros(0))

    def __len__(self) -> int:
        return int(self.k.shape[0])


def _has_value(z: ArrayLike | None) -> bool:
    return z is not None and np.size(z) > 0


def filter_step(
    filt: Filter,
    k: int,
    z: ArrayLike | None = None,
    context: object = None,
    *,
    estimate: bool = True,
    clock: Callable[[], float] = time.perf_counter,
    predict: bool = True,
) -> StepResult:
    """Step ``k`` of ``filt``: ``predict(k)``; ``update(k, z, context)`` unless ``z`` is
    ``None``; ``estimate()`` if ``estimate``. ``seconds`` is ``clock()`` around those
    calls; ``n_components`` is read after them (untimed). ``z`` with no values (an
    empty array: no channel measured) is passed on and counts as not measured.
    ``predict=False`` leaves the prediction out: a further reading of the same step
    (sequential updates, :mod:`gmfloc.radio.fusion`)."""
    t0 = clock()
    if predict:
        filt.predict(k)
    if z is not None:
        filt.update(k, z, context)
    mean, cov = filt.estimate() if estimate else (None, None)
    seconds = clock() - t0
    measured = _has_value(z)
    ev = float(filt.log_evidence) if measured else float("nan")
    return StepResult(int(k), mean, cov, int(filt.n_components), float(seconds), measured, ev)


def run_filter(
    filt: Filter,
    steps: Iterable[tuple[ArrayLike | None, Any]],
    *,
    prior: tuple[ArrayLike, ArrayLike] | None = None,
    capture: Iterable[int] = (),
    estimate: bool = True,
    first: int = 1,
    warm_up: bool = True,
    clock: Callable[[], float] = time.perf_counter,
) -> FilterRun:
    """Run ``filt`` over ``steps``, one ``(z, context)`` pair per step ``k = first,
    first + 1, …`` (``z`` ``None``: predict only), each by :func:`filter_step`.

    ``prior=(mean, cov)`` initialises the filter first (else it must be initialised
    already); ``warm_up`` then loads the compiled kernels
    (:func:`gmfloc.numerics.kernels.warm_up`) so that no step's time includes it.
    ``capture`` lists the step numbers ``k`` whose belief is copied into
    ``FilterRun.beliefs``.
    """
    if prior is not None:
        filt.initialize(*prior)
    if warm_up:
        kernels.warm_up()
    wanted = {int(s) for s in capture}
    results: list[StepResult] = []
    beliefs: dict[int, Mixture] = {}
    for k, (z, context) in enumerate(steps, start=int(first)):
        results.append(filter_step(filt, k, z, context, estimate=estimate, clock=clock))
        if k in wanted:
            beliefs[k] = filt.belief.copy()
    n = filt.model.n
    mean = cov = None
    if estimate:
        mean = np.array([r.mean for r in results], dtype=float).reshape(len(results), n)
        cov = np.array([r.cov for r in results], dtype=float).reshape(len(results), n, n)
    return FilterRun(
        k=np.array([r.k for r in results], dtype=np.int64),
        mean=mean,
        cov=cov,
        n_components=np.array([r.n_components for r in results], dtype=np.int64),
        seconds=np.array([r.seconds for r in results], dtype=float),
        measured=np.array([r.measured for r in results], dtype=bool),
        beliefs=beliefs,
        log_evidence=np.array([r.log_evidence for r in results], dtype=float),
    )
