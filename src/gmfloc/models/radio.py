"""Radio source localisation from SNR: the paper's bimodal log-linear model (§V-B, eq. 17).

State ``s = (x, y)`` (m) — the unknown position of a fixed 5 GHz radio (``dim=3``
adds a height). Motion: a random walk for diversity,
``s_k = s_{k−1} + w_k``, ``w_k ~ N(0, Q)``, ``Q = q_var · I`` (default 0.5 m² per step),
so ``F = Γ = I`` (the paper's ``Q = 0.5``).

Measurement (the paper's §V-B, eq. 17): one SNR reading ``z`` (dB) per step, taken at
the robot position ``p_k`` — the step's ``context``, so the same model serves
logs and online use: ``filt.update(k, z, context=robot_xy)``. With
``d = max(‖s − p_k‖, d_min)`` the two branches predict

    ẑ_LOS  = p1_los  · log10 d + p2_los
    ẑ_NLOS = p1_nlos · log10 d + p2_nlos

and the LOS prior is gated by distance: ``π_LOS = pi_los_near`` (0.95) if
``d ≤ d_th``, else ``pi_los_far`` (0.05); ``π_NLOS = 1 − π_LOS``. (The paper
prints ``π_NLOS = 0.5`` for the far case; we read it as a typo for 0.95, so that
the two priors sum to one at every distance.) The full likelihood is the
two-branch mixture

    p(z | s) = π_LOS N(z; ẑ_LOS, R_k) + π_NLOS N(z; ẑ_NLOS, R_k).

Adaptive noise (the paper's linear blend of ``R_min`` and ``R_max`` by SNR)::

    R_k = R_max − (R_max − R_min) · clip((z − z_lo)/(z_hi − z_lo), 0, 1)   dB²

— strong readings are trusted (``R_min = 8``), weak ones not (``R_max = 35``);
the paper does not give the blend's end points, ``z_lo = 5`` and ``z_hi = 45``
dB are ours.

Linearisation: ``h`` and ``H`` are those of the *dominant* branch (LOS when
``d ≤ d_th``, NLOS otherwise), ``H = p1 / (ln 10 · d) · (s − p)ᵀ / d`` (zero
inside ``d_min``, where ``d`` is clamped); the Kalman-type updates (GMF, EKF,
UKF, PGM) use them. :meth:`RadioSNR.branches` lists both branches for filters
that use them (GMF's ``weight_cov="S"`` and ``branches="split"``).

**Context.** A plain position — ``(n,)``, or for the 2-D state ``(x, y, z)`` — or a
:class:`RadioContext` ``(position, r_scale)``: ``r_scale ≥ 1`` multiplies the reading's
``R`` (tempering: the reading counts as ``1/r_scale`` of an independent one). A
:class:`RadioContext` of scale 1 gives the same bits as its plain position.

**Receiver height.** For the 2-D state and a receiver ``p = (x, y, z)`` the distance is
3-D, ``d = max(√(‖s − p_xy‖² + (z − source_height)²), d_min)`` (m), and
``H = p1 / (ln 10 · d) · (s − p_xy)ᵀ / d`` is ``∂h/∂(x, y)`` of it.

**Outliers.** With ``ε = outlier_prob`` the likelihood is

    p(z | s) = (1 − ε) · p_bimodal(z | s) + ε · U(z),   U = 1/(hi − lo) on SNR_RANGE

(what the PF and the mixture weights use). The Kalman-type updates get
``R / (1 − ρ)`` (:meth:`RadioSNR.R`), ``ρ = ε U / (ε U + (1 − ε) L̄(z))`` the reading's
outlier responsibility with ``L̄(z) ≥ max_s p_bimodal(z | s)`` (a bound over every
source position, since ``R`` is shared by all components): a reading that no source
position explains (``ρ → 1``) moves no estimate. The default ``ε`` = 0.014 is the EM
estimate on the simulator the line parameters were fitted to (``los`` 0.022, ``nlos``
0.0026, pooled 0.014; ``python scripts/fit_outlier_prob.py``; the real data sets under
leave-one-out calibration give ε < 1e-4). ``outlier_prob = 0`` is the bimodal model,
bit for bit.

**Parameter ranges** (:data:`BOUNDS`; anything outside is a :class:`GmflocError`
naming the parameter, so that a model file with absurd values is refused before
a filter runs): ``|p1_*| <= 1000`` dB/decade, ``|p2_*| <= 1000`` dB, ``|z_lo|,
|z_hi| <= 1000`` dB (the readings' own bound), ``0.001 <= d_min < d_th <= 1e7`` m,
``0.001 <= R_min <= R_max <= 1e6`` dB², ``1e-12 <= q_var <= 1e10`` m², the LOS
priors in ``(0, 1)``, ``|source_height| <= 1e7`` m, ``0 <= outlier_prob <= 0.5``. They
are far wider than any radio or robot world and keep every quantity the filters compute
(``H ∝ p1 / d``, ``R``, ``ẑ``) representable.

The paper does not publish ``p1``, ``p2`` or ``d_th``. The defaults were fitted
once to data of the built-in simulator (``gmfloc.radio.sim``, both scenarios, 40
runs each) by least squares on log-distance per branch and a likelihood scan for
``d_th``: ``python scripts/fit_radio_model.py`` prints them and the test suite
re-fits a smaller sample and checks these values. They are not tuned per scenario.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import GmflocError, ShapeError
from gmfloc.models.protocol import Branch, MeasurementTerms, Model, generic_measurement_terms
from gmfloc.numerics.gaussian import LOG_2PI, log_gaussian

__all__ = ["BOUNDS", "DEFAULTS", "SNR_RANGE", "RadioContext", "RadioSNR", "branch_log_densities"]

_LN10 = math.log(10.0)

#: the one valid SNR range (dB or dBm) of a reading: ``read_log`` drops readings outside it
#: (counted), the tracker refuses them, and the outlier component is uniform over it
SNR_RANGE: tuple[float, float] = (-200.0, 200.0)

#: default outlier probability ``ε`` (module docstring): the EM estimate on the simulator
#: the defaults were fitted to (both scenarios, 10 runs each, 10 785 readings: 0.014)
OUTLIER_PROB = 0.014

#: the position bound (m) of a receiver (as the log format's)
_MAX_POSITION_M = 1e7

#: the largest outlier probability accepted
_MAX_OUTLIER_PROB = 0.5

#: documented defaults (see the module docstring for where the fitted ones come from)
DEFAULTS: dict[str, float] = {
    # fitted: python scripts/fit_radio_model.py --runs 40 --seed 2026 (43 764 readings)
    "p1_los": -22.14,  # dB per decade of distance
    "p2_los": 59.23,  # dB at 1 m
    "p1_nlos": -25.52,
    "p2_nlos": 51.99,
    "d_th": 15.5,  # m
    "pi_los_near": 0.95,
    "pi_los_far": 0.05,
    "d_min": 0.5,
    "R_min": 8.0,
    "R_max": 35.0,
    "z_lo": 5.0,
    "z_hi": 45.0,
    "q_var": 0.5,
    # the height (m) of the source above the floor the receiver's z is measured from
    "source_height": 0.0,
    # measured: python scripts/fit_outlier_prob.py (EM, module docstring)
    "outlier_prob": OUTLIER_PROB,
}

#: the closed range ``(lo, hi)`` each parameter must lie in (module docstring); the LOS
#: priors are checked separately, in the open interval ``(0, 1)``
BOUNDS: dict[str, tuple[float, float]] = {
    "p1_los": (-1e3, 1e3), "p2_los": (-1e3, 1e3), "p1_nlos": (-1e3, 1e3), "p2_nlos": (-1e3, 1e3),
    "d_th": (1e-3, 1e7), "d_min": (1e-3, 1e7), "R_min": (1e-3, 1e6), "R_max": (1e-3, 1e6),
    "z_lo": (-1e3, 1e3), "z_hi": (-1e3, 1e3), "q_var": (1e-12, 1e10),
    "source_height": (-_MAX_POSITION_M, _MAX_POSITION_M),
    "outlier_prob": (0.0, _MAX_OUTLIER_PROB),
}


@dataclass(frozen=True, eq=False)
class RadioContext:
    """The context of one reading: the receiver's ``position`` ``(x, y)`` or ``(x, y, z)``
    (m; 2 or 3 finite entries within ±1e7 m) and ``r_scale`` (finite, ≥ 1), which
    multiplies the reading's ``R`` — a reading worth ``1/r_scale`` of an independent
    one (tempering). ``position`` is stored as a read-only float array."""

    position: Any
    r_scale: float = 1.0

    def __post_init__(self) -> None:
        try:
            p = np.array(self.position, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise GmflocError(
                f"RadioContext.position: expected (x, y) or (x, y, z) in metres, "
                f"got {self.position!r}") from None
        if p.shape not in ((2,), (3,)) or not np.all(np.isfinite(p)) or np.any(
                np.abs(p) > _MAX_POSITION_M):
            raise GmflocError(
                f"RadioContext.position: expected 2 or 3 finite numbers within "
                f"±{_MAX_POSITION_M:g} m, got {self.position!r}")
        r = self.r_scale
        if isinstance(r, bool) or not (isinstance(r, numbers.Real) and math.isfinite(r)
                                       and 1.0 <= r <= 1e12):
            raise GmflocError(f"RadioContext.r_scale: expected a finite number in [1, 1e12], "
                              f"got {r!r}")
        p.setflags(write=False)
        object.__setattr__(self, "position", p)
        object.__setattr__(self, "r_scale", float(r))

    def __repr__(self) -> str:
        return f"RadioContext(position={self.position.tolist()!r}, r_scale={self.r_scale!r})"


class RadioSNR(Model):
    """The bimodal log-linear SNR model (see the module docstring).

    All parameters are keyword arguments with the documented defaults
    (:data:`DEFAULTS`); ``dim`` is 2 (default) or 3. ``RadioSNR()`` is a
    usable model for the built-in simulator. The ``context`` of every
    measurement function is the robot position ``(dim,)`` in metres.
    """

    m = 1
    #: how far (dB) a subclass's lines fall below these (the outlier bound widens them)
    below_db = 0.0

    def __init__(self, *, dim: int = 2, **params: float) -> None:
        unknown = sorted(set(params) - set(DEFAULTS))
        if unknown:
            raise GmflocError(
                f"RadioSNR: unknown parameter(s) {unknown}; valid: {sorted(DEFAULTS)} and dim"
            )
        if dim not in (2, 3):
            raise GmflocError(f"dim: expected 2 or 3, got {dim!r}")
        p = {**DEFAULTS, **params}
        for name, v in p.items():
            if isinstance(v, bool) or not (isinstance(v, numbers.Real) and math.isfinite(v)):
                raise GmflocError(f"{name}: expected a finite number, got {v!r}")
        p = {k: float(v) for k, v in p.items()}
        for name, (lo, hi) in BOUNDS.items():
            if not lo <= p[name] <= hi:
                what = "a positive number" if lo > 0 else "a number"
                raise GmflocError(
                    f"{name}: expected {what} in [{lo:g}, {hi:g}], got {p[name]:g}"
                )
        for name in ("pi_los_near", "pi_los_far"):
            if not 0.0 < p[name] < 1.0:
                raise GmflocError(f"{name}: expected a probability in (0, 1), got {p[name]}")
        if p["d_min"] >= p["d_th"]:
            raise GmflocError(f"d_min ({p['d_min']}) must be below d_th ({p['d_th']})")
        if p["R_min"] > p["R_max"]:
            raise GmflocError(f"R_min ({p['R_min']}) must not exceed R_max ({p['R_max']})")
        if not p["z_lo"] < p["z_hi"]:
            raise GmflocError(f"z_lo ({p['z_lo']}) must be below z_hi ({p['z_hi']})")
        self.params = p
        self.n = self.q = int(dim)
        for name, v in p.items():
            setattr(self, name, v)

    def __repr__(self) -> str:
        args = [f"{k}={v!r}" for k, v in self.params.items() if v != DEFAULTS[k]]
        return f"RadioSNR({', '.join((['dim=3'] if self.n == 3 else []) + args)})"

    def to_dict(self) -> dict[str, Any]:
        """The parameters as a JSON-able dict (``RadioSNR(**d)`` rebuilds the model)."""
        return {"dim": self.n, **self.params}

    # --- dynamics: a random walk -------------------------------------------------
    def f(self, x: NDArray, k: int, w: NDArray | None = None) -> NDArray:
        return x.copy() if w is None else x + w

    def F(self, x: NDArray, k: int) -> NDArray:
        """``I`` (n, n), shared by all rows (see :mod:`gmfloc.models.protocol`)."""
        return np.eye(self.n)

    def Gamma(self, x: NDArray, k: int) -> NDArray:
        return np.eye(self.n)

    def Q(self, k: int) -> NDArray:
        return self.q_var * np.eye(self.n)

    def for_time_step(self, dt: float) -> RadioSNR:
        """The random walk over ``dt`` s: ``Q = q_var · dt · I`` (``q_var`` is the variance
        of one 1-s step, m²; a random walk's variance grows linearly in time)."""
        return RadioSNR(dim=self.n, **{**self.params, "q_var": self.q_var * float(dt)})

    # --- measurement (eq. 17, two branches) -------------------------------------
    def _robot(self, context: object) -> tuple[NDArray, float]:
        """The receiver position ``(n,)`` (or ``(3,)`` for a 2-D state: a height) and the
        reading's ``r_scale`` from a plain position or a :class:`RadioContext`."""
        r_scale = 1.0
        if isinstance(context, RadioContext):
            context, r_scale = context.position, context.r_scale
        try:
            p = np.asarray(context, dtype=float)
        except (TypeError, ValueError):
            raise ShapeError(
                f"context: expected the robot position ({self.n},), got {context!r}"
            ) from None
        ok = p.shape == (self.n,) or (self.n == 2 and p.shape == (3,))
        if not ok or not np.all(np.isfinite(p)):
            sizes = "2 or 3" if self.n == 2 else str(self.n)
            raise ShapeError(
                f"context: expected the robot position as {sizes} finite numbers, got {context!r}"
            )
        return p, r_scale

    def _geometry(self, x: NDArray, context: object) -> tuple[NDArray, NDArray, NDArray]:
        """``(s − p)`` (N, n), the raw distance (N,) and ``d`` clamped at ``d_min``.

        The distance is ``‖s − p‖``, or for a 2-D state and a receiver ``(x, y, z)``
        ``√(‖s − p_xy‖² + (z − source_height)²)``. ``s − p`` column by column: NumPy's
        broadcasting over a trailing axis of 2 or 3 costs several times a plain pass over
        each column (same values).
        """
        p, _ = self._robot(context)
        diff = np.empty(x.shape)
        for j in range(self.n):
            np.subtract(x[:, j], p[j], out=diff[:, j])
        if p.shape[0] == self.n:
            r = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        else:  # a receiver at height z over a source at source_height
            dz = p[2] - self.source_height
            r = np.sqrt(np.einsum("ij,ij->i", diff, diff) + dz * dz)
        return diff, r, np.maximum(r, self.d_min)

    def los_prior(self, d: NDArray) -> NDArray:
        """``π_LOS`` at distance ``d`` (m): ``pi_los_near`` within ``d_th``, else ``pi_los_far``."""
        return np.where(d <= self.d_th, self.pi_los_near, self.pi_los_far)

    def _log_priors(self) -> tuple[NDArray, NDArray]:
        """``(log π_near, log π_far)`` and ``(log(1 − π_near), log(1 − π_far))`` by NumPy's
        ``log`` / ``log1p`` (as applied elementwise to :meth:`los_prior`), computed once."""
        lp = self.__dict__.get("_log_pi")
        if lp is None:
            pi = np.array([self.pi_los_near, self.pi_los_far])
            lp = self.__dict__["_log_pi"] = (np.log(pi), np.log1p(-pi))
        return lp

    def _unit(self, diff: NDArray, r: NDArray, d: NDArray) -> NDArray:
        """``(s − p)/d`` (N, n), zero inside ``d_min``."""
        inside = ~(r > self.d_min)
        unit = np.empty(diff.shape)
        for j in range(self.n):
            np.divide(diff[:, j], d, out=unit[:, j])
        if inside.any():
            unit[inside] = 0.0
        return unit

    def _terms(
        self, x: NDArray, context: object, z0: float | None = None, R: float | None = None,
        jacobians: bool = True,
    ) -> tuple[NDArray, NDArray | None, list[Branch], NDArray | None]:
        """One geometry for everything: the dominant ``ẑ`` (N, 1) and ``H`` (N, 1, n), both
        branches, and (given ``z0, R``) the full log-likelihood (N,). ``jacobians=False``
        skips the ``H`` (dominant: ``None``; branches: empty ``(N, 1, 0)`` placeholders)."""
        diff, r, d = self._geometry(x, context)
        N, n = x.shape
        near = d <= self.d_th
        log10d = np.log10(d)
        (lp_near, lp_far), (lq_near, lq_far) = self._log_priors()
        if jacobians:
            unit = self._unit(diff, r, d)
            g_den = _LN10 * d
        out = []
        for p1, p2, log_pi in (
            (self.p1_los, self.p2_los, np.where(near, lp_near, lp_far)),
            (self.p1_nlos, self.p2_nlos, np.where(near, lq_near, lq_far)),
        ):
            zhat = p1 * log10d + p2
            if jacobians:
                H = np.empty((N, 1, n))
                g = p1 / g_den
                for j in range(n):
                    np.multiply(g, unit[:, j], out=H[:, 0, j])
            else:
                H = np.empty((N, 1, 0))
            out.append(Branch(log_pi, zhat[:, None], H))
        los, nlos = out
        zhat_dom = np.where(near, los.zhat[:, 0], nlos.zhat[:, 0])[:, None]
        H_dom = None
        if jacobians:  # the dominant branch's gain p1 / (ln 10 · d) times the unit vector
            g = np.where(near, self.p1_los, self.p1_nlos) / g_den
            H_dom = np.empty((N, 1, n))
            for j in range(n):
                np.multiply(g, unit[:, j], out=H_dom[:, 0, j])
        ll = None
        if z0 is not None:
            ll = np.logaddexp(*branch_log_densities(out, z0, R, math.log(R)))
        return zhat_dom, H_dom, out, ll

    def branches(self, x: NDArray, k: int, context: object = None) -> list[Branch]:
        """The LOS and NLOS branches: ``(log π_b (N,), ẑ_b (N, 1), H_b (N, 1, n))``."""
        return self._terms(x, context)[2]

    def h(self, x: NDArray, k: int, context: object = None) -> NDArray:
        _, _, d = self._geometry(x, context)
        near = d <= self.d_th
        p1 = np.where(near, self.p1_los, self.p1_nlos)
        p2 = np.where(near, self.p2_los, self.p2_nlos)
        return (p1 * np.log10(d) + p2)[:, None]

    def H(self, x: NDArray, k: int, context: object = None) -> NDArray:
        diff, r, d = self._geometry(x, context)
        g = np.where(d <= self.d_th, self.p1_los, self.p1_nlos) / (_LN10 * d)
        unit = self._unit(diff, r, d)
        H = np.empty((x.shape[0], 1, self.n))
        for j in range(self.n):
            np.multiply(g, unit[:, j], out=H[:, 0, j])
        return H

    def measurement_terms(self, x: NDArray, k: int, context: object = None,
                          z: NDArray | None = None, branches: bool = True) -> MeasurementTerms:
        """``h``, ``H``, ``branches`` and (given ``z``) ``log_likelihood`` from one geometry
        (the optional fused method of :func:`gmfloc.models.protocol.measurement_terms`; the same
        values as the four protocol methods): :meth:`fused_terms`."""
        return self.fused_terms(RadioSNR, x, k, context, z, branches)

    def fused_terms(self, owner: type, x: NDArray, k: int, context: object = None,
                    z: NDArray | None = None, branches: bool = True) -> MeasurementTerms:
        """:meth:`measurement_terms` from :meth:`_terms`, which ``owner`` (this class or a
        subclass that redefines ``_terms`` with its protocol methods) keeps consistent with
        them; a further subclass that overrides any of them gets the generic path."""
        if type(self) is not owner and any(
            getattr(type(self), name) is not getattr(owner, name)
            for name in ("h", "H", "branches", "log_likelihood", "R", "residual", "_geometry",
                         "noise_var", "_terms")):
            return generic_measurement_terms(self, x, k, context, z, branches)
        if z is None:
            return MeasurementTerms(*self._terms(x, context)[:3], None)
        z0 = float(np.asarray(z, dtype=float).reshape(-1)[0])
        zhat, H, br, ll = self._terms(x, context, z0, self.noise_var(z, context))
        return MeasurementTerms(zhat, H, br, self.mix_outlier(ll, z))

    def noise_var(self, z: NDArray, context: object = None) -> float:
        """The reading's variance ``R_k · r_scale`` (dB²) of the LOS/NLOS branches: the
        adaptive blend by ``z`` (module docstring) times the context's ``r_scale``."""
        R = self.adaptive_var(float(np.asarray(z, dtype=float).reshape(-1)[0]))
        if isinstance(context, RadioContext) and context.r_scale != 1.0:
            R = R * context.r_scale
        return R

    def adaptive_var(self, z: Any) -> Any:
        """The adaptive blend ``R_k`` (dB²) of a reading ``z`` (a float, or an array:
        elementwise): ``R_max − (R_max − R_min) · clip((z − z_lo)/(z_hi − z_lo), 0, 1)``."""
        a = (z - self.z_lo) / (self.z_hi - self.z_lo)
        # a float per step on the filters' hot path (np.clip of a scalar costs ~10 µs)
        a = min(max(a, 0.0), 1.0) if isinstance(a, float) else np.clip(a, 0.0, 1.0)
        return self.R_max - (self.R_max - self.R_min) * a

    def outlier_density(self, z: NDArray) -> float:
        """``U(z)``: ``1 / (hi − lo)`` inside :data:`SNR_RANGE`, 0 outside (1/dB)."""
        z0 = float(np.asarray(z, dtype=float).reshape(-1)[0])
        lo, hi = SNR_RANGE
        return 1.0 / (hi - lo) if lo <= z0 <= hi else 0.0

    def outlier_responsibility(
        self, z: NDArray, context: object = None, slack_db: float = 0.0
    ) -> float:
        """A lower bound of the posterior probability that ``z`` is an outlier, whatever
        the source position: ``ρ = ε U / (ε U + (1 − ε) L̄)``, with ``L̄ ≥ max_s p(z | s)``
        the bimodal likelihood's upper bound over every distance ``d ≥ d_min``: for each
        branch and distance region (``d ≤ d_th``: ``π_near``; beyond: ``π_far``) the
        Gaussian at the predicted ``ẑ`` nearest to ``z`` (the lines' ranges widened by
        ``slack_db`` dB each way, for wrappers whose state shifts the line), summed.
        Zero when ``outlier_prob`` is 0."""
        eps = self.outlier_prob
        if eps == 0.0:
            return 0.0
        u = self.outlier_density(z)
        if u == 0.0:
            return 0.0
        z0 = float(np.asarray(z, dtype=float).reshape(-1)[0])
        R = self.noise_var(z, context)
        l0, l1 = math.log10(self.d_min), math.log10(self.d_th)
        bound = 0.0
        for p1, p2, pis in ((self.p1_los, self.p2_los, (self.pi_los_near, self.pi_los_far)),
                            (self.p1_nlos, self.p2_nlos,
                             (1.0 - self.pi_los_near, 1.0 - self.pi_los_far))):
            a0, a1 = p1 * l0 + p2, p1 * l1 + p2
            far_end = -math.inf if p1 < 0 else math.inf if p1 > 0 else a1
            for (e0, e1), pi in (((a0, a1), pis[0]), ((a1, far_end), pis[1])):
                lo, hi = min(e0, e1) - slack_db - self.below_db, max(e0, e1) + slack_db
                gap = z0 - min(max(z0, lo), hi)
                bound += pi * math.exp(-0.5 * gap * gap / R) / math.sqrt(2.0 * math.pi * R)
        out = eps * u
        return out / (out + (1.0 - eps) * bound)

    def R(self, k: int, z: NDArray, context: object = None) -> NDArray:
        """``R`` (1, 1) in dB² for the Kalman-type updates: the adaptive ``R_k`` (a linear
        blend by the reading ``z``) times the context's ``r_scale``, divided by ``1 − ρ``
        with ``ρ`` the reading's outlier responsibility
        (:meth:`outlier_responsibility`), so a reading no source position explains
        moves no estimate (``ρ → 1``: ``R → ∞``); ``ρ`` is capped at ``1 − 1e-12``."""
        return self._R(z, context, 0.0)

    def _R(self, z: NDArray, context: object, slack_db: float) -> NDArray:
        R = self.noise_var(z, context)
        if self.outlier_prob > 0.0:
            rho = min(self.outlier_responsibility(z, context, slack_db), 1.0 - 1e-12)
            R = R / (1.0 - rho)
        return np.array([[R]])

    def robust_R(self, k: int, z: NDArray, context: object = None,
                 slack_db: float = 0.0) -> NDArray:
        """:meth:`R` with the predicted lines widened by ``slack_db`` dB each way in the
        outlier bound (what :class:`~gmfloc.models.offset.WithOffset` and
        :class:`~gmfloc.models.slope.WithSlope` use: their state shifts the line)."""
        return self._R(z, context, float(slack_db))

    def outlier_terms(self, z: NDArray, k: int = 0, context: object = None
                      ) -> tuple[float, float] | None:
        """``(log(1 − ε), log(ε U(z)))`` (the model protocol's outlier hook); ``None``
        when ``ε = 0`` or ``z`` lies outside :data:`SNR_RANGE` (``U = 0``)."""
        eps = self.outlier_prob
        u = self.outlier_density(z) if eps > 0.0 else 0.0
        if u == 0.0:
            return None
        return math.log1p(-eps), math.log(eps * u)

    def mix_outlier(self, ll: NDArray, z: NDArray) -> NDArray:
        """``log((1 − ε) p + ε U(z))`` (N,) from the clean ``log p`` (N,) (``ε =
        outlier_prob``; ``ll`` itself when ``ε = 0``)."""
        eps = self.outlier_prob
        if eps == 0.0:
            return ll
        u = self.outlier_density(z)
        if u == 0.0:
            return ll + math.log1p(-eps)
        return np.logaddexp(ll + math.log1p(-eps), math.log(eps * u))

    def log_likelihood(
        self, z: NDArray, x: NDArray, k: int, context: object = None
    ) -> NDArray:
        """``log((1 − ε)(π_LOS N(z; ẑ_LOS, R) + π_NLOS N(z; ẑ_NLOS, R)) + ε U(z))`` (N,):
        the bimodal likelihood (``R`` = :meth:`noise_var`, not inflated) with the outlier
        component (``ε = outlier_prob``, ``U`` uniform over :data:`SNR_RANGE`), by
        log-sum-exp so it never underflows."""
        R = self.noise_var(z, context)
        z0 = float(np.asarray(z, dtype=float).reshape(-1)[0])
        return self.mix_outlier(self._terms(x, context, z0, R, jacobians=False)[3], z)

    def shifted_log_likelihood(
        self, z: NDArray, x: NDArray, k: int, context: object, shift: NDArray
    ) -> NDArray:
        """:meth:`log_likelihood` with every branch's ``ẑ`` shifted by ``shift`` (N,) dB —
        what :class:`~gmfloc.models.offset.WithOffset` needs: ``log((1 − ε) Σ_β π_β N(z;
        ẑ_β + b, R) + ε U)``, ``R`` = :meth:`noise_var`."""
        R = np.array([[self.noise_var(z, context)]])
        b = np.asarray(shift, dtype=float).reshape(-1, 1)
        terms = [br.log_prior + log_gaussian(z - (br.zhat + b), R)
                 for br in self.branches(x, k, context)]
        return self.mix_outlier(np.logaddexp.reduce(np.stack(terms), axis=0), z)

    # --- the Fisher information of a reading (gmfloc.metrics.pcrb) ---------------
    def sample_readings(self, x: NDArray, k: int, context: object,
                        rng: np.random.Generator) -> NDArray:
        """One reading (N, 1) dB per row of ``x`` (N, n) (each row a source position) at
        the receiver ``context``: :meth:`readings_of_branches` of this model's branches."""
        return self.readings_of_branches(self.branches(x, k, context), context, rng)

    def readings_of_branches(self, br: Sequence[Branch], context: object,
                             rng: np.random.Generator) -> NDArray:
        """One reading (N, 1) dB per row of the branches ``br`` (LOS, NLOS: this model's, or
        a wrapper's that shifts or turns its lines): an outlier, uniform over
        :data:`SNR_RANGE`, with probability ``outlier_prob``; else the branch by its prior
        ``π_b`` and ``N(ẑ_b, R(ẑ_b) · r_scale)`` (as :meth:`simulate_readings`)."""
        los, nlos = br
        N = los.zhat.shape[0]
        zhat = np.where(rng.random(N) < np.exp(los.log_prior), los.zhat[:, 0], nlos.zhat[:, 0])
        var = self.adaptive_var(zhat) * self._robot(context)[1]
        z = zhat + np.sqrt(var) * rng.standard_normal(N)
        if self.outlier_prob > 0.0:
            junk = rng.random(N) < self.outlier_prob
            z[junk] = rng.uniform(*SNR_RANGE, size=int(junk.sum()))
        return z[:, None]

    def score(self, z: NDArray, x: NDArray, k: int, context: object = None) -> NDArray:
        """``∂ log p(z_i | x_i) / ∂x_i`` (N, n), the gradient of :meth:`log_likelihood` for
        row ``i`` of ``x`` with its own reading ``z_i``: :meth:`score_of_branches`."""
        return self.score_of_branches(self.branches(x, k, context), z, context)

    def score_of_branches(self, br: Sequence[Branch], z: NDArray, context: object
                          ) -> NDArray:
        """The score of the branches ``br`` (this model's, or a wrapper's whose ``H_b``
        carry its own state entries: the gradient then has their width) at the readings
        ``z`` (N,) or (N, 1): ``∇ log p = (1 − ε) p_clean / p · Σ_b r_b H_bᵀ (z − ẑ_b) / R(z)``,
        ``r_b = π_b N(z; ẑ_b, R) / p_clean`` the branch's responsibility and ``ε U`` the
        outlier part (``R`` depends on the reading, not on ``x``). ``π_b`` is treated as
        locally constant (its step at ``d_th`` has zero gradient almost everywhere)."""
        N, n = br[0].H.shape[0], br[0].H.shape[2]
        z = np.asarray(z, dtype=float).reshape(N)
        R = self.adaptive_var(z) * self._robot(context)[1]
        terms = branch_log_densities(br, z, R, np.log(R))
        ll = np.logaddexp.reduce(np.stack(terms), axis=0)
        g = np.zeros((N, n))
        for b, t in zip(br, terms, strict=True):
            g += (np.exp(t - ll) * (z - b.zhat[:, 0]) / R)[:, None] * b.H[:, 0, :]
        eps = self.outlier_prob
        if eps > 0.0:  # the clean part's share of log((1 − ε) p + ε U(z))
            lo, hi = SNR_RANGE
            clean = ll + math.log1p(-eps)
            junk = np.where((z >= lo) & (z <= hi), math.log(eps / (hi - lo)), -np.inf)
            g *= np.exp(clean - np.logaddexp(clean, junk))[:, None]
        return g

    def distance(self, x: NDArray, context: object = None) -> NDArray:
        """The distance ``d`` (N,) m from each row of ``x`` to the receiver, clamped at
        ``d_min`` (3-D for a receiver ``(x, y, z)``, see :meth:`_geometry`)."""
        return self._geometry(np.asarray(x, dtype=float), context)[2]

    def simulate_readings(
        self, source: ArrayLike, robot_xy: ArrayLike, rng: np.random.Generator
    ) -> NDArray:
        """Readings drawn from *this model* (not the simulator) at robot positions (K, n):
        the branch by its prior, then ``N(ẑ_b, R(ẑ_b))``. For tests and model checks."""
        if not isinstance(rng, np.random.Generator):
            raise GmflocError(f"rng: expected a numpy.random.Generator, got {rng!r}")
        s = np.asarray(source, dtype=float).reshape(1, self.n)
        P = np.asarray(robot_xy, dtype=float)
        P = P.reshape(-1, P.shape[-1] if P.ndim == 2 and P.shape[-1] in (2, 3) else self.n)
        out = np.empty(P.shape[0])
        for j, p in enumerate(P):  # one reading per robot pose (not per particle)
            los, nlos = self.branches(s, 0, p)
            b = los if rng.random() < math.exp(los.log_prior[0]) else nlos
            zhat = b.zhat[0, 0]
            out[j] = zhat + math.sqrt(self.noise_var(np.array([zhat]), p)) * rng.standard_normal()
        return out


def branch_log_densities(branches: list[Branch], z: Any, R: Any, log_R: Any) -> list[NDArray]:
    """``log π_b + log N(z; ẑ_b, R)`` (N,) per branch (eq. 17); ``z, R``: floats or (N,)."""
    return [b.log_prior - 0.5 * ((z - b.zhat[:, 0]) ** 2 / R + log_R + LOG_2PI)
            for b in branches]
