"""Compiled passes over the components for the radio model (``gmfloc[fast]``): the GMF's
measurement update, the particle filter's likelihood, the guard's predictive score.

The generic update (:class:`gmfloc.filters.gmf.GMF`) evaluates the model's terms — the
geometry, both LOS/NLOS branches' ``ẑ_b`` and ``H_b``, the dominant branch (eq. 17) —
then the EKF step (eq. 9, 10, 12, 13), each branch's predictive density, the outlier
gating (:func:`gmfloc.numerics.kalman.outlier_gated`) and the weights (eq. 11): some 60
whole-stack NumPy calls, each a pass over ``(N, n)`` or ``(N, n, n)``. For the radio
model — :class:`~gmfloc.models.radio.RadioSNR` itself or the map-aware
:class:`~gmfloc.models.walls.WithWalls` (its LOS line lowered by each component's wall
loss, computed before the pass; the LOS branch dominant and the priors constant), either
one alone or wrapped by
:class:`~gmfloc.models.offset.WithOffset` (the offset ``b`` as the last state entry:
``ẑ_b + b``, ``∂ẑ/∂b = 1``) — this module does the same arithmetic one component at a
time, its numbers read once. Per component ``i`` and reading ``z``:

- geometry: ``r = ‖s_i − p‖`` (with the receiver's height over ``source_height`` for a
  2-D state and a receiver ``(x, y, z)``), ``d = max(r, d_min)``, the unit vector
  ``(s_i − p)/d`` (zero inside ``d_min``), ``near = d ≤ d_th``;
- branches: ``ẑ_b = p1_b log10 d + p2_b (+ b)``, ``H_b = p1_b / (ln 10 · d) · unit
  (, 1)``, ``π_b`` by ``near``; the dominant branch is LOS when ``near``;
- the EKF step with the dominant ``H`` (the scalar Joseph form, as
  :func:`gmfloc.numerics.kalman.ekf_update`);
- ``log p_i = log Σ_b π_b N(z − ẑ_b; 0, H_b P_i H_bᵀ + R)``, computed as
  ``m + log Σ_b (π_b / √s_b) e^{−q_b/2 − m} − ½ log 2π`` with ``q_b`` the branch's
  squared standardised innovation and ``m = max_b(−q_b/2)``: one exponential and one
  logarithm for both branches, and never an underflow (the largest term is
  ``π_b / √s_b > 0``);
- with an outlier component (the model's ``outlier_terms``), the gating: ``ρ_i`` and
  ``log((1 − ε) p_i + ε U)`` from one exponential;
- for ``weight_cov="R"`` (the paper's eq. 11), the model's full likelihood at the
  predicted mean, ``log((1 − ε) Σ_b π_b N(z; ẑ_b, R₀) + ε U)`` with ``R₀`` the model's
  un-inflated noise (:meth:`~gmfloc.models.radio.RadioSNR.noise_var`): the pass gives the
  clean sum, the model's own :meth:`~gmfloc.models.radio.RadioSNR.mix_outlier` adds ``ε U``.

:func:`radio_log_likelihood` is the same pass without the update: the model's
``log_likelihood`` of every particle (the particle filter's weights, eq. 17 with the
outlier component).

:func:`radio_predictive_cdf` is the predictive distribution function of a reading under
a mixture, ``Σ_i w_i Σ_b π_ib Φ((z − ẑ_ib)/√s_ib)`` (the radio guard's detector).

Each returns ``None`` for any other model (or a subclass that overrides
something), and the caller takes the generic path; the two agree to round-off (tests on
both paths, every option the fused pass covers).
"""

from __future__ import annotations

import functools
import math
from types import SimpleNamespace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gmfloc.models.offset import WithOffset
from gmfloc.models.protocol import outlier_terms
from gmfloc.models.radio import RadioSNR
from gmfloc.models.walls import WithWalls
from gmfloc.numerics import kernels
from gmfloc.numerics.gaussian import LOG_2PI

__all__ = ["radio_log_likelihood", "radio_predictive_cdf", "radio_update"]


def _radio_base(model: Any) -> tuple[RadioSNR, bool] | None:
    """``(base, offset)`` for the models the pass covers (exact types: a subclass may
    change any formula), else ``None``."""
    offset = type(model) is WithOffset
    base = model.base if offset else model
    return (base, offset) if type(base) in (RadioSNR, WithWalls) else None


def radio_update(
    model: Any, x: NDArray, P: NDArray, z: NDArray, k: int, context: object, by_r: bool,
) -> tuple[NDArray, NDArray, NDArray, NDArray] | None:
    """``(x', P', log p, log ℓ)`` of the GMF update (module docstring) on the radio model:
    the updated components (gated), each component's predictive log-density ``log p``
    (N,) and its weight factor ``log ℓ`` (N,) (``log p`` itself unless ``by_r``: the
    model's full likelihood at the predicted mean). ``None`` when the compiled pass does
    not apply (no numba, another model, a non-positive innovation variance)."""
    found = _radio_base(model) if kernels.ENABLED else None
    if found is None:
        return None
    R = float(model.R(k, z, context)[0, 0])
    if not (R > 0.0 and math.isfinite(R)):
        return None
    terms = outlier_terms(model, z, k, context)
    keep, out = (0.0, 0.0) if terms is None else terms
    x_new, P_new, log_pred, log_lik, ok = _call(
        *found, x, P, z, context, by_r, (R, terms is not None, float(keep), float(out)))
    if not ok:
        return None
    return x_new, P_new, log_pred, log_pred if not by_r else log_lik


def radio_log_likelihood(
    model: Any, z: NDArray, x: NDArray, k: int, context: object
) -> NDArray | None:
    """The model's ``log_likelihood(z, x, k, context)`` (N,) on the radio model from the
    same compiled pass (the particle filter's weights); ``None`` for any other model."""
    found = _radio_base(model) if kernels.ENABLED else None
    if found is None:
        return None
    return _call(*found, x, None, z, context, True, None)[3]


def radio_predictive_cdf(
    model: Any, z: NDArray, k: int, context: object, log_w: NDArray, means: NDArray,
    covs: NDArray | None,
) -> float | None:
    """``F(z) = Σ_i w_i Σ_b π_ib Φ((z − ẑ_ib) / √(H_ib P_i H_ibᵀ + R))`` of a mixture
    (``covs`` ``None``: particles, ``S = R``), ``R`` the model's ``R(k, z, context)`` — the
    predictive distribution function of the reading that the radio guard's detector scores
    (:func:`gmfloc.radio.guard.predictive_score`), from one compiled pass; ``None`` for any
    other model."""
    found = _radio_base(model) if kernels.ENABLED else None
    if found is None:
        return None
    base, offset = found
    R = float(model.R(k, z, context)[0, 0])
    w = np.exp(log_w - np.max(log_w))
    w /= w.sum()
    geo, z0 = _geometry_terms(base, z, context)
    n = means.shape[1]
    c = np.ascontiguousarray
    return float(_compiled().radio_cdf(
        c(means, dtype=float), np.zeros((0, n, n)) if covs is None else c(covs, dtype=float),
        w, geo, _los_shift(base, means, context), base.n, offset, z0, R))


def _geometry_terms(base: RadioSNR, z: NDArray, context: object) -> tuple[NDArray, float]:
    """The kernels' model constants: the receiver, its squared height over the source
    (−1: none), ``d_min``, ``d_th``, the lines and the branch priors; and ``z`` as a float.
    The map-aware model (:class:`~gmfloc.models.walls.WithWalls`): ``d_th = ∞`` (the LOS
    line, lowered by :func:`_los_shift`, is always the dominant branch) and the priors
    ``1 − unmapped_prob`` / ``unmapped_prob`` at every distance."""
    p, _ = base._robot(context)
    dz2 = (p[2] - base.source_height) ** 2 if p.shape[0] > base.n else -1.0
    near, far, d_th = base.pi_los_near, base.pi_los_far, base.d_th
    if type(base) is WithWalls:
        near = far = 1.0 - base.unmapped_prob
        d_th = math.inf
    geo = np.array([p[0], p[1], p[2] if base.n == 3 else 0.0, dz2, base.d_min, d_th,
                    base.p1_los, base.p2_los, base.p1_nlos, base.p2_nlos,
                    near, far, 1.0 - near, 1.0 - far])
    return geo, float(np.asarray(z, dtype=float).reshape(-1)[0])


def _los_shift(base: RadioSNR, x: NDArray, context: object) -> NDArray:
    """What the LOS line of each row loses (N,) dB: the map-aware model's wall losses
    (:meth:`~gmfloc.models.walls.WithWalls.wall_loss`), none (an empty array) otherwise."""
    if type(base) is WithWalls:
        return np.ascontiguousarray(base.wall_loss(x[:, :base.n], context), dtype=float)
    return np.zeros(0)


def _call(base: RadioSNR, offset: bool, x: NDArray, P: NDArray | None, z: NDArray,
          context: object, lik: bool, update: tuple | None) -> tuple:
    """The kernel on ``x`` (and ``P`` with the ``update`` terms ``(R, gated, log(1 − ε),
    log(ε U))``), the model's full likelihood when ``lik``: the kernel's clean bimodal
    part with the outlier component added by the model's own ``mix_outlier``."""
    geo, z0 = _geometry_terms(base, z, context)
    R0 = float(base.noise_var(z, context)) if lik else 0.0
    c = np.ascontiguousarray
    n = x.shape[1]
    R, gated, keep, out = (1.0, False, 0.0, 0.0) if update is None else update
    x_new, P_new, log_pred, log_lik, ok = _compiled().radio_update(
        c(x, dtype=float), np.zeros((0, n, n)) if P is None else c(P, dtype=float), geo,
        _los_shift(base, x, context), base.n, offset, z0, R, gated, keep, out, lik, R0,
        update is not None)
    return x_new, P_new, log_pred, base.mix_outlier(log_lik, z) if lik else log_lik, ok


@functools.cache
def _compiled() -> SimpleNamespace:
    """Import numba and define the kernel (once per process)."""
    import numba

    # error_model="numpy": no zero-division checks (every divisor is guarded > 0)
    _jit = numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
    half_log_2pi = 0.5 * LOG_2PI
    ln10 = math.log(10.0)

    @_jit
    def _radio_update(x, P, geo, shift, n_s, offset, z, R, gated, keep, out,
                      lik, R0, do_update):  # pragma: no cover - compiled
        # do_update False: the likelihood (lik) only, P unused (a particle filter);
        # shift (N,) lowers the LOS line (the map's walls) or is empty
        N, n = x.shape
        shifted = shift.shape[0] == N
        px, py, pz, dz2, d_min, d_th = geo[0], geo[1], geo[2], geo[3], geo[4], geo[5]
        p1l, p2l, p1n, p2n = geo[6], geo[7], geo[8], geo[9]
        pi_nl, pi_fl, pi_nn, pi_fn = geo[10], geo[11], geo[12], geo[13]  # π_b near / far
        pn = np.array([px, py, pz])
        x_new = np.empty((N, n) if do_update else (0, n))
        P_new = np.empty((N, n, n) if do_update else (0, n, n))
        log_pred = np.empty(N if do_update else 0)
        log_lik = np.empty(N if lik else 0)
        rho = np.zeros(N)
        diff = np.empty(3)
        h = np.empty(n)  # the dominant branch's H
        hl = np.empty(n)  # LOS
        hn = np.empty(n)  # NLOS
        u = np.empty(n)
        K = np.empty(n)
        any_rho = False
        for i in range(N):
            # geometry (RadioSNR._geometry, _unit)
            r2 = 0.0
            for j in range(n_s):
                diff[j] = x[i, j] - pn[j]
                r2 += diff[j] * diff[j]
            if dz2 >= 0.0:
                r2 = r2 + dz2
            r = np.sqrt(r2)
            d = max(r, d_min)
            near = d <= d_th
            log10d = np.log10(d)
            b = x[i, n_s] if offset else 0.0
            zl = p1l * log10d + p2l + b - (shift[i] if shifted else 0.0)
            zn = p1n * log10d + p2n + b
            pil = pi_nl if near else pi_fl
            pin = pi_nn if near else pi_fn
            if do_update:
                Pi = P[i]
                g_den = ln10 * d  # the Jacobians (RadioSNR._terms)
                gl = p1l / g_den
                gn = p1n / g_den
                gd = gl if near else gn
                for j in range(n_s):
                    unit = diff[j] / d if r > d_min else 0.0
                    hl[j] = gl * unit
                    hn[j] = gn * unit
                    h[j] = gd * unit
                if offset:
                    hl[n_s] = hn[n_s] = h[n_s] = 1.0
                nu = z - (zl if near else zn)
                # the EKF step (the scalar kernel's order)
                for rr in range(n):
                    acc = 0.0
                    for cc in range(n):
                        acc += Pi[rr, cc] * h[cc]
                    u[rr] = acc
                s = R
                for rr in range(n):
                    s += h[rr] * u[rr]
                if not s > 0.0:
                    return x_new, P_new, log_pred, log_lik, False
                for rr in range(n):
                    K[rr] = u[rr] / s
                    x_new[i, rr] = x[i, rr] + K[rr] * nu
                for rr in range(n):
                    for cc in range(rr + 1):
                        v = Pi[rr, cc] - K[rr] * u[cc] - u[rr] * K[cc] + s * K[rr] * K[cc]
                        w = Pi[cc, rr] - K[cc] * u[rr] - u[cc] * K[rr] + s * K[cc] * K[rr]
                        v = 0.5 * (v + w)
                        P_new[i, rr, cc] = v
                        P_new[i, cc, rr] = v
                # both branches' predictive densities, one exp and one log
                sl = R
                sn = R
                for rr in range(n):
                    al = 0.0
                    an = 0.0
                    for cc in range(n):
                        al += Pi[rr, cc] * hl[cc]
                        an += Pi[rr, cc] * hn[cc]
                    sl += hl[rr] * al
                    sn += hn[rr] * an
                if not (sl > 0.0 and sn > 0.0):
                    return x_new, P_new, log_pred, log_lik, False
                el = -0.5 * (z - zl) * (z - zl) / sl
                en = -0.5 * (z - zn) * (z - zn) / sn
                m = max(el, en)
                # e^(el − m), e^(en − m): the larger is e^0 = 1 exactly, one exponential
                tl, tn = (1.0, np.exp(en - el)) if el >= en else (np.exp(el - en), 1.0)
                lg = m + np.log(pil / np.sqrt(sl) * tl + pin / np.sqrt(sn) * tn) - half_log_2pi
                if gated:  # the outlier gating's log-add-exp and ρ from one exponential
                    a = keep + lg
                    if a >= out:
                        e = np.exp(out - a)
                        lg, rho[i] = a + np.log1p(e), e / (1.0 + e)
                    else:
                        e = np.exp(a - out)
                        lg, rho[i] = out + np.log1p(e), 1.0 / (1.0 + e)
                    any_rho = any_rho or rho[i] > 1e-12
                log_pred[i] = lg
            if lik:  # the clean likelihood at the predicted mean (+ outlier part: _call)
                el = -0.5 * (z - zl) * (z - zl) / R0
                en = -0.5 * (z - zn) * (z - zn) / R0
                m = max(el, en)
                # e^(el − m), e^(en − m): the larger is e^0 = 1 exactly, one exponential
                tl, tn = (1.0, np.exp(en - el)) if el >= en else (np.exp(el - en), 1.0)
                log_lik[i] = m + np.log(pil * tl + pin * tn) - 0.5 * np.log(R0) - half_log_2pi
        if do_update and any_rho:  # x' = x⁺ − ρ d, P' = (1 − ρ) P⁺ + ρ P + ρ(1 − ρ) d dᵀ
            dd = np.empty(n)
            for i in range(N):
                ri = rho[i]
                for rr in range(n):
                    dd[rr] = x_new[i, rr] - x[i, rr]
                for rr in range(n):
                    for cc in range(rr + 1):
                        v = ((1.0 - ri) * P_new[i, rr, cc]
                             + ri * 0.5 * (P[i, rr, cc] + P[i, cc, rr])
                             + ri * (1.0 - ri) * dd[rr] * dd[cc])
                        P_new[i, rr, cc] = v
                        P_new[i, cc, rr] = v
                for rr in range(n):
                    x_new[i, rr] = x_new[i, rr] - ri * dd[rr]
        return x_new, P_new, log_pred, log_lik, True

    @_jit
    def _radio_cdf(x, P, w, geo, shift, n_s, offset, z, R):  # pragma: no cover - compiled
        # the geometry and branches of _radio_update, written again: a cached numba kernel
        # cannot call another compiled function
        N, n = x.shape
        shifted = shift.shape[0] == N
        px, py, pz, dz2, d_min, d_th = geo[0], geo[1], geo[2], geo[3], geo[4], geo[5]
        p1l, p2l, p1n, p2n = geo[6], geo[7], geo[8], geo[9]
        pi_nl, pi_fl, pi_nn, pi_fn = geo[10], geo[11], geo[12], geo[13]
        pn = np.array([px, py, pz])
        has_cov = P.shape[0] == N and N > 0
        diff = np.empty(3)
        hl = np.empty(n)
        hn = np.empty(n)
        F = 0.0
        for i in range(N):
            r2 = 0.0
            for j in range(n_s):
                diff[j] = x[i, j] - pn[j]
                r2 += diff[j] * diff[j]
            if dz2 >= 0.0:
                r2 = r2 + dz2
            r = np.sqrt(r2)
            d = max(r, d_min)
            near = d <= d_th
            log10d = np.log10(d)
            b = x[i, n_s] if offset else 0.0
            zl = p1l * log10d + p2l + b - (shift[i] if shifted else 0.0)
            zn = p1n * log10d + p2n + b
            sl = R
            sn = R
            if has_cov:
                g_den = ln10 * d
                for j in range(n_s):
                    unit = diff[j] / d if r > d_min else 0.0
                    hl[j] = p1l / g_den * unit
                    hn[j] = p1n / g_den * unit
                if offset:
                    hl[n_s] = hn[n_s] = 1.0
                for rr in range(n):
                    al = 0.0
                    an = 0.0
                    for cc in range(n):
                        al += P[i, rr, cc] * hl[cc]
                        an += P[i, rr, cc] * hn[cc]
                    sl += hl[rr] * al
                    sn += hn[rr] * an
            pil = pi_nl if near else pi_fl
            pin = pi_nn if near else pi_fn
            # Φ(t) = erfc(−t/√2)/2
            F += w[i] * (pil * 0.5 * math.erfc(-(z - zl) / np.sqrt(2.0 * sl))
                         + pin * 0.5 * math.erfc(-(z - zn) / np.sqrt(2.0 * sn)))
        return F

    return SimpleNamespace(radio_update=_radio_update, radio_cdf=_radio_cdf)


def _warm_up() -> None:
    """Load (or compile) the kernel (registered with :func:`gmfloc.numerics.kernels.warm_up`)."""
    model = WithOffset(RadioSNR())
    P = np.eye(3)[None].repeat(2, axis=0)
    z, ctx = np.array([-50.0]), np.array([1.0, 1.0])
    radio_update(model, np.zeros((2, 3)), P, z, 0, ctx, True)
    radio_predictive_cdf(model, z, 0, ctx, np.zeros(2), np.zeros((2, 3)), P)


kernels.on_warm_up(_warm_up)
