"""Unknown transmit power: a model's state augmented with a measurement offset.

A hidden radio's reference power is unknown in practice, so the intercept of
its path-loss line (the radio model's ``p2``) is too. :class:`WithOffset`
wraps any model with one measurement channel and appends the *offset* ``b``
(dB) to its state, ``x' = (x, b)`` (n + 1), as a slowly varying random walk:

    x_k = f(x_{k−1}, w_k),      b_k = b_{k−1} + u_k,   u_k ~ N(0, q_offset)

    ẑ'_β(x, b) = ẑ_β(x) + b     for every likelihood branch β,
    H'_β       = [H_β, 1],

so ``p(z | x, b) = Σ_β π_β(x) N(z; ẑ_β(x) + b, R)``. The base model is not
touched: every filter runs on the wrapper as on any model, the offset is
estimated with the position, and the estimates' first ``n`` entries are the
base state. ``b`` is a shift of the whole line (every branch by the same
amount), i.e. of ``p2``; a different slope is not modelled (calibrate it).

:meth:`WithOffset.prior` extends a base prior ``N(m, P)`` with
``b ~ N(b0, offset_std²)``, independent of ``x``.

Ranges (anything else is a :class:`~gmfloc.errors.GmflocError` naming it):
``0 < q_offset <= 1e6`` dB², ``|b0| <= 1000`` dB and
``0.001 <= offset_std <= 1000`` dB (:data:`OFFSET_STD_RANGE`) — the bounds of the
readings themselves.
"""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import GmflocError
from gmfloc.models.protocol import (
    AppendedWalk,
    Branch,
    MeasurementTerms,
    Model,
    block_augment,
    generic_measurement_terms,
    measurement_terms,
    outlier_terms,
)
from gmfloc.numerics.gaussian import log_gaussian

__all__ = ["DEFAULT_OFFSET_Q", "DEFAULT_OFFSET_STD", "OFFSET_SLACK_DB", "OFFSET_STD_RANGE",
           "WithOffset"]

#: default random-walk variance of the offset per step (dB²): slowly varying
DEFAULT_OFFSET_Q = 0.01
#: default prior standard deviation of the offset (dB): wide enough for real transmitters.
#: Measured (``python scripts/fit_outlier_prob.py``): each source's intercept about a
#: leave-one-out calibration of the other sources spreads by 2.8 dB (kolakowski-ble-flat,
#: 6 sources, largest |offset| 4.0 dB), 3.9 dB (danis-ble-tracks, 12, 8.8 dB) and
#: 11.1 dB (powder-frs-walking, 29, 41.2 dB); the default is the larger of the widest
#: spread and a third of the largest offset (so it lies within 3σ), rounded up: 14 dB
DEFAULT_OFFSET_STD = 14.0
#: how far (dB) an offset may shift the line in the outlier bound of the base model's
#: ``R`` (:meth:`gmfloc.models.radio.RadioSNR.robust_R`): three default prior deviations
OFFSET_SLACK_DB = 3.0 * DEFAULT_OFFSET_STD
#: the allowed prior standard deviations of the offset (dB)
OFFSET_STD_RANGE = (1e-3, 1e3)
#: the largest offset random-walk variance (dB²) and prior mean (dB)
_MAX_OFFSET_Q = 1e6
_MAX_OFFSET_DB = 1e3


def _real(v: object) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool | np.bool_)


def _append_ones(H: NDArray) -> NDArray:
    """``[H, 1]``: a Jacobian (N, m, n) with ``∂ẑ/∂b = 1`` appended (N, m, n + 1)."""
    return np.concatenate([H, np.ones((*H.shape[:2], 1))], axis=2)


class WithOffset(AppendedWalk):
    """``base`` with its measurement offset ``b`` (dB) appended to the state (module
    docstring). ``q_offset`` (dB² per step) is the offset's random-walk variance.

    ``offset_slack_db`` is how far (dB) ``b`` may shift the lines in the base's outlier
    bound (:meth:`robust_R`): by default :data:`OFFSET_SLACK_DB`, widened by
    :meth:`prior` to ``|offset| + 3 · offset_std`` of the prior it builds when that is
    larger (a generic model whose offset prior is centred far from 0)."""

    walk_q = "q_offset"

    def __init__(self, base: Model, q_offset: float = DEFAULT_OFFSET_Q,
                 offset_slack_db: float | None = None) -> None:
        if not isinstance(base, Model):
            raise GmflocError(f"base: expected a gmfloc Model, got {base!r}")
        if isinstance(base, WithOffset):
            raise GmflocError("base: already has an offset state")
        if base.m != 1:
            raise GmflocError(f"base: expected one measurement channel, got m = {base.m}")
        if not (_real(q_offset) and 0 < q_offset <= _MAX_OFFSET_Q):
            raise GmflocError(f"q_offset: expected a positive number (dB²) <= "
                              f"{_MAX_OFFSET_Q:g}, got {q_offset!r}")
        if offset_slack_db is not None and not (
                _real(offset_slack_db) and 0 <= offset_slack_db <= 10 * _MAX_OFFSET_DB):
            raise GmflocError(f"offset_slack_db: expected a number in [0, "
                              f"{10 * _MAX_OFFSET_DB:g}] dB, got {offset_slack_db!r}")
        self.base = base
        self.q_offset = float(q_offset)
        self._fixed_slack = offset_slack_db is not None
        self.offset_slack_db = OFFSET_SLACK_DB if offset_slack_db is None else float(
            offset_slack_db)
        self.n = base.n + 1
        self.q = base.q + 1
        self.m = 1

    def __repr__(self) -> str:
        return f"WithOffset({self.base!r}, q_offset={self.q_offset!r})"

    def prior(
        self, mean: ArrayLike, cov: ArrayLike, offset: float = 0.0,
        offset_std: float = DEFAULT_OFFSET_STD,
    ) -> tuple[NDArray, NDArray]:
        """The base prior ``(mean (n,), cov (n, n))`` extended with ``b ~ N(offset,
        offset_std²)``: ``(n + 1,)``, ``(n + 1, n + 1)``. Widens :attr:`offset_slack_db`
        to ``|offset| + 3 · offset_std`` when that is larger (unless it was given)."""
        lo, hi = OFFSET_STD_RANGE
        if not (_real(offset) and _real(offset_std) and abs(offset) <= _MAX_OFFSET_DB
                and lo <= offset_std <= hi):
            raise GmflocError(
                f"offset prior: expected a mean with |mean| <= {_MAX_OFFSET_DB:g} dB and a std "
                f"in [{lo:g}, {hi:g}] dB, got {offset!r}, {offset_std!r}"
            )
        mean = np.asarray(mean, dtype=float).reshape(-1)
        cov = np.asarray(cov, dtype=float)
        n0 = self.base.n
        if mean.shape != (n0,) or cov.shape != (n0, n0):
            raise GmflocError(
                f"prior: expected mean ({n0},) and cov ({n0}, {n0}), got {mean.shape}, {cov.shape}"
            )
        if not self._fixed_slack:
            self.offset_slack_db = max(self.offset_slack_db, abs(offset) + 3.0 * offset_std)
        return np.append(mean, offset), block_augment(cov, None, offset_std**2)

    # --- measurement -----------------------------------------------------------
    def channels(self, k: int, context: object = None) -> NDArray:
        return self.base.channels(k, context)

    def h(self, x: NDArray, k: int, context: object = None) -> NDArray:
        return self.base.h(x[:, : self.base.n], k, context) + x[:, self.base.n :]

    def H(self, x: NDArray, k: int, context: object = None) -> NDArray:
        return _append_ones(self.base.H(x[:, : self.base.n], k, context))

    @property
    def offset_index(self) -> int:
        """The offset's index in the state (the last entry)."""
        return self.n - 1

    def R(self, k: int, z: NDArray, context: object = None) -> NDArray:
        """The base's ``R``; a base with an outlier bound (``robust_R``) gets its lines
        widened by :attr:`offset_slack_db`, since ``b`` shifts them."""
        return self.robust_R(k, z, context, 0.0)

    def robust_R(self, k: int, z: NDArray, context: object = None,
                 slack_db: float = 0.0) -> NDArray:
        robust = getattr(self.base, "robust_R", None)
        if robust is None:
            return self.base.R(k, z, context)
        return robust(k, z, context, slack_db + self.offset_slack_db)

    def log_likelihood(
        self, z: NDArray, x: NDArray, k: int, context: object = None
    ) -> NDArray:
        """``log Σ_β π_β N(z; ẑ_β + b, R)`` (N,) by log-sum-exp over the branches — or,
        for a base with the ``shifted_log_likelihood`` hook (the radio model and
        :class:`~gmfloc.models.slope.WithSlope`), the base's own likelihood with ``b``
        added to every branch (its outlier component included)."""
        n0 = self.base.n
        shifted = getattr(self.base, "shifted_log_likelihood", None)
        if shifted is not None:
            return shifted(z, x[:, :n0], k, context, x[:, n0])
        R = self.R(k, z, context)
        terms = [
            br.log_prior + log_gaussian(self.residual(z, br.zhat), R)
            for br in self.branches(x, k, context)
        ]
        return np.logaddexp.reduce(np.stack(terms), axis=0)

    def outlier_terms(self, z: NDArray, k: int, context: object = None
                      ) -> tuple[float, float] | None:
        """The base model's outlier terms (the protocol's optional hook): the
        offset state shifts the clean part only."""
        return outlier_terms(self.base, z, k, context)

    def residual(self, z: NDArray, zhat: NDArray) -> NDArray:
        return self.base.residual(z, zhat)

    def sample_readings(self, x: NDArray, k: int, context: object,
                        rng: np.random.Generator) -> NDArray:
        """One reading (N, 1) per row of ``x`` from the shifted branches (the radio base's
        sampler, :meth:`gmfloc.models.radio.RadioSNR.sample_readings`): what
        :func:`gmfloc.metrics.pcrb` draws for the Fisher information of ``(x, b)``."""
        return _radio_base(self).readings_of_branches(self.branches(x, k, context), context,
                                                      rng)

    def score(self, z: NDArray, x: NDArray, k: int, context: object = None) -> NDArray:
        """``∂ log p(z_i | x_i, b_i) / ∂(x_i, b_i)`` (N, n + 1): the radio base's mixture
        score (:meth:`gmfloc.models.radio.RadioSNR.score`) of the shifted branches, whose
        ``∂ẑ/∂b = 1``."""
        return _radio_base(self).score_of_branches(self.branches(x, k, context), z, context)

    def branches(self, x: NDArray, k: int, context: object = None) -> list[Branch]:
        """The base branches, each shifted by ``b`` and with ``∂ẑ/∂b = 1`` appended."""
        n0 = self.base.n
        return _shifted(self.base.branches(x[:, :n0], k, context), x[:, n0:])

    def measurement_terms(
        self, x: NDArray, k: int, context: object = None, z: NDArray | None = None,
        branches: bool = True,
    ) -> MeasurementTerms:
        """``h``, ``H`` and ``branches`` from the base's fused terms (one geometry instead
        of three for the radio model: the optional fused method of
        :func:`gmfloc.models.protocol.measurement_terms`, the same values as the protocol
        methods), ``log_likelihood`` as :meth:`log_likelihood`. A subclass that overrides
        any of them gets the generic path."""
        if type(self) is not WithOffset and any(
            getattr(type(self), name) is not getattr(WithOffset, name)
            for name in ("h", "H", "branches", "log_likelihood")
        ):
            return generic_measurement_terms(self, x, k, context, z, branches)
        n0 = self.base.n
        b = x[:, n0:]
        t = measurement_terms(self.base, x[:, :n0], k, context, None, branches)
        return MeasurementTerms(
            t.zhat + b, _append_ones(t.H), None if t.branches is None else _shifted(t.branches, b),
            None if z is None else self.log_likelihood(z, x, k, context))


def _shifted(branches: list[Branch], b: NDArray) -> list[Branch]:
    """``branches`` of the base with the offset ``b`` ``(N, 1)`` added to ``ẑ`` and
    ``∂ẑ/∂b = 1`` appended to ``H``."""
    return [Branch(br.log_prior, br.zhat + b, _append_ones(br.H)) for br in branches]


def _radio_base(model: Model) -> Any:
    """The innermost model with a mixture score (the radio model under the wrappers)."""
    m = model.base
    while not hasattr(m, "score_of_branches"):
        m = getattr(m, "base", None)
        if m is None:
            raise GmflocError(f"{type(model).__name__}: the readings' score needs a radio "
                              "model (RadioSNR) under the wrappers")
    return m
