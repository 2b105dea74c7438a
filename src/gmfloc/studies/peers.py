"""Peer implementations for the speed benchmark: the same filters written as plain loops.

The paper's reference code (and most textbook code) runs a particle filter or a
Gaussian mixture filter as a Python ``for`` loop over the particles, each
particle handled with small NumPy operations on its own ``(n,)`` vector and
``(n, n)`` matrix. :mod:`gmfloc` runs the same arithmetic on whole ``(N, n)`` /
``(N, n, n)`` stacks. This module is the loop version, on the radio model
(:class:`~gmfloc.models.RadioSNR`, ``n = 2``), so that ``gmfloc bench speed``
can report how much the vectorisation buys (the ratio loop / gmfloc):

- :func:`loop_sir_step` — one SIR step (Gordon, Salmond & Smith 1993):
  ``x_j ← x_j + w_j``, ``log w_j += log p(z | x_j)`` (the model's bimodal
  likelihood, :func:`loop_log_likelihood`), systematic resampling every step;
- :func:`loop_gmf_step` — one step of the paper's GMF (``mean_noise=True``,
  ``mi_bound="replace"``, ``weight_cov="R"``, ``resample="always"``): per
  component ``x_i ← x_i + w_i``, ``P_i ← P_i + Q`` (eq. 6–7), MI bounding by
  replacement with ``h² Ĉ`` (eq. 8), a Joseph-form EKF update on the dominant
  branch (eq. 9–13), weights by the full likelihood at the predicted mean
  (eq. 11), then resampling from the mixture and the covariance reset (eq. 14).

The arithmetic per particle is the one of :class:`gmfloc.filters.PF` /
:class:`gmfloc.filters.GMF` with the options above (the tests check the
likelihood and the Kalman update against the vectorised code to round-off),
so only the cost of the loop differs. Random draws come in another order, so
the estimates agree statistically, not bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from gmfloc.models.radio import RadioSNR
from gmfloc.numerics.gaussian import LOG_2PI

__all__ = [
    "PAPER_GMF_OPTIONS",
    "SIR_OPTIONS",
    "loop_ekf_update",
    "loop_gmf_step",
    "loop_log_likelihood",
    "loop_sir_step",
    "systematic_indices",
]

#: the options of gmfloc's GMF that :func:`loop_gmf_step` implements (the paper's GMF)
PAPER_GMF_OPTIONS = {"resample": "always", "mean_noise": True, "weight_cov": "R",
                     "mi_bound": "replace", "scheme": "systematic",
                     "mi_bound_order": "paper"}
#: the options of gmfloc's PF that :func:`loop_sir_step` implements (resample every step)
SIR_OPTIONS = {"ess_threshold": 1.0, "scheme": "systematic"}


def _particle_log_lik(z: float, x: NDArray, robot: NDArray, model: RadioSNR, R: float) -> float:
    """``log p(z | x)`` of one particle ``x`` (n,) under the bimodal model."""
    r = math.sqrt(float(np.dot(x - robot, x - robot)))
    d = max(r, model.d_min)
    pi = model.pi_los_near if d <= model.d_th else model.pi_los_far
    l10 = math.log10(d)
    a = math.log(pi) - 0.5 * ((z - (model.p1_los * l10 + model.p2_los)) ** 2 / R
                              + math.log(R) + LOG_2PI)
    b = math.log1p(-pi) - 0.5 * ((z - (model.p1_nlos * l10 + model.p2_nlos)) ** 2 / R
                                 + math.log(R) + LOG_2PI)
    return float(np.logaddexp(a, b))


def loop_log_likelihood(z: float, particles: NDArray, robot: NDArray, model: RadioSNR) -> NDArray:
    """``log p(z | x_j)`` (N,), one particle at a time."""
    R = float(model.R(0, np.array([z]), robot)[0, 0])
    out = np.empty(particles.shape[0])
    for j in range(particles.shape[0]):
        out[j] = _particle_log_lik(float(z), particles[j], robot, model, R)
    return out


def systematic_indices(W: NDArray, rng: np.random.Generator) -> NDArray:
    """Systematic resampling as a loop: one uniform ``U``, strata ``u_m = (m + U)/N``, a
    moving pointer to the first particle whose cumulative weight exceeds ``u_m``."""
    N = W.shape[0]
    U = rng.random()
    idx = np.empty(N, dtype=np.intp)
    c = W[0]
    i = 0
    for m in range(N):
        u = (m + U) / N
        while u >= c and i < N - 1:
            i += 1
            c += W[i]
        idx[m] = i
    return idx


def _normalise(log_w: NDArray) -> NDArray:
    c = float(np.max(log_w))
    W = np.empty_like(log_w)
    for j in range(log_w.shape[0]):
        W[j] = math.exp(log_w[j] - c)
    return W / W.sum()


def loop_sir_step(
    particles: NDArray,
    log_w: NDArray,
    z: float,
    robot: NDArray,
    model: RadioSNR,
    rng: np.random.Generator,
) -> tuple[NDArray, NDArray]:
    """One SIR predict + update + resample step; returns ``(particles, log_w)`` (new arrays)."""
    N, n = particles.shape
    sq = math.sqrt(model.q_var)
    x = np.empty_like(particles)
    for j in range(N):  # predict: random walk
        x[j] = particles[j] + sq * rng.standard_normal(n)
    R = float(model.R(0, np.array([z]), robot)[0, 0])
    lw = np.empty(N)
    for j in range(N):  # update
        lw[j] = log_w[j] + _particle_log_lik(float(z), x[j], robot, model, R)
    W = _normalise(lw)
    idx = systematic_indices(W, rng)
    new = np.empty_like(x)
    for m in range(N):
        new[m] = x[idx[m]]
    return new, np.full(N, -math.log(N))


def loop_ekf_update(
    x: NDArray, P: NDArray, z: float, robot: NDArray, model: RadioSNR, R: float
) -> tuple[NDArray, NDArray]:
    """Joseph-form EKF update of one component ``(x (n,), P (n, n))`` on the dominant branch."""
    n = x.shape[0]
    diff = x - robot
    r = math.sqrt(float(np.dot(diff, diff)))
    d = max(r, model.d_min)
    near = d <= model.d_th
    p1 = model.p1_los if near else model.p1_nlos
    p2 = model.p2_los if near else model.p2_nlos
    zhat = p1 * math.log10(d) + p2
    H = (p1 / (math.log(10.0) * d)) * (diff / d) if r > model.d_min else np.zeros(n)
    H = H.reshape(1, n)
    S = float((H @ P @ H.T)[0, 0]) + R
    K = (P @ H.T) / S  # (n, 1)
    x_new = x + K[:, 0] * (z - zhat)
    A = np.eye(n) - K @ H
    P_new = A @ P @ A.T + R * (K @ K.T)
    return x_new, 0.5 * (P_new + P_new.T)


def _sample_cov(x: NDArray, h: float) -> NDArray:
    """``h² Ĉ`` of the rows of ``x`` (equal weights, the ``1/(N−1)`` sample covariance of
    eq. 8), with the loop's own accumulation."""
    N, n = x.shape
    mu = np.zeros(n)
    for j in range(N):
        mu += x[j]
    mu /= N
    C = np.zeros((n, n))
    for j in range(N):
        e = x[j] - mu
        C += np.outer(e, e)
    C = h**2 * C / (N - 1)
    lam, V = np.linalg.eigh(C)
    lam = np.maximum(lam, max(1e-10 * lam[-1], 1e-12))
    return (V * lam) @ V.T


def loop_gmf_step(
    means: NDArray,
    covs: NDArray,
    z: float,
    robot: NDArray,
    model: RadioSNR,
    rng: np.random.Generator,
    h: float | None = None,
) -> tuple[NDArray, NDArray]:
    """One step of the paper's GMF, a loop over components; returns ``(means, covs)``
    (the weights are uniform after the step's resampling)."""
    N, n = means.shape
    h = N ** (-0.2) if h is None else h
    sq = math.sqrt(model.q_var)
    Q = model.q_var * np.eye(n)
    x = np.empty_like(means)
    P = np.empty_like(covs)
    for i in range(N):  # eq. (6)-(7)
        x[i] = means[i] + sq * rng.standard_normal(n)
        P[i] = covs[i] + Q
    Pb = _sample_cov(x, h)  # eq. (8)
    for i in range(N):
        if np.linalg.eigvalsh(Pb - P[i])[0] <= 0.0:
            P[i] = Pb
    R = float(model.R(0, np.array([z]), robot)[0, 0])
    lw = np.empty(N)
    for i in range(N):  # eq. (9)-(13), weight eq. (11) at the predicted mean
        lw[i] = _particle_log_lik(float(z), x[i], robot, model, R)
        x[i], P[i] = loop_ekf_update(x[i], P[i], float(z), robot, model, R)
    W = _normalise(lw)
    idx = systematic_indices(W, rng)
    new = np.empty_like(x)
    for m in range(N):  # eq. (14): draw from the chosen components
        L = np.linalg.cholesky(P[idx[m]])
        new[m] = x[idx[m]] + L @ rng.standard_normal(n)
    Pr = _sample_cov(new, h)
    out = np.empty_like(P)
    for m in range(N):
        out[m] = Pr
    return new, out


# --- Stone Soup (optional peer) -----------------------------------------------------------
def stonesoup_available() -> bool:
    """True when ``stonesoup`` imports (``pip install gmfloc[peers]``)."""
    try:
        import stonesoup  # noqa: F401
    except ImportError:
        return False
    return True


def make_stonesoup_pf(model: RadioSNR, N: int, mean: NDArray, cov: NDArray, seed: int):
    """Stone Soup's SIR on the radio model: :class:`~stonesoup.predictor.particle.
    ParticlePredictor` with a 2-D random walk (``q = q_var`` per second, steps 1 s apart),
    :class:`~stonesoup.updater.particle.ParticleUpdater` with a systematic resampler
    (every step, like :data:`SIR_OPTIONS`) and a measurement model whose ``logpdf`` is
    the radio model's bimodal likelihood (its ``function`` the dominant branch, ``covar``
    the adaptive ``R`` of the reading). Returns ``step(k, z, robot)`` (one predict +
    update) and ``state()`` (the current :class:`~stonesoup.types.state.ParticleState`)."""
    import datetime

    from stonesoup.base import Property
    from stonesoup.models.measurement.base import MeasurementModel
    from stonesoup.models.transition.linear import (
        CombinedLinearGaussianTransitionModel,
        RandomWalk,
    )
    from stonesoup.predictor.particle import ParticlePredictor
    from stonesoup.resampler.particle import SystematicResampler
    from stonesoup.types.array import StateVector, StateVectors
    from stonesoup.types.detection import Detection
    from stonesoup.types.hypothesis import SingleHypothesis
    from stonesoup.types.state import ParticleState
    from stonesoup.updater.particle import ParticleUpdater

    class RadioMeasurement(MeasurementModel):
        """The radio model's SNR reading at the robot position ``robot``."""

        radio: object = Property(doc="gmfloc RadioSNR")
        robot: object = Property(default=None, doc="robot position (n,)")

        @property
        def ndim_meas(self) -> int:
            return 1

        def function(self, state, noise=False, **kwargs):
            x = np.asarray(state.state_vector, dtype=float).T
            return StateVectors(self.radio.h(x, 0, self.robot).T)

        def covar(self, **kwargs):
            return self.radio.R(0, np.array([self.radio.z_hi]), self.robot)

        def rvs(self, num_samples=1, **kwargs):  # pragma: no cover - not used
            raise NotImplementedError

        def logpdf(self, state1, state2, **kwargs):
            x = np.asarray(state2.state_vector, dtype=float).T
            z = np.asarray(state1.state_vector, dtype=float).reshape(-1)
            return self.radio.log_likelihood(z, x, 0, self.robot)

        def pdf(self, state1, state2, **kwargs):
            return np.exp(self.logpdf(state1, state2, **kwargs))

    n = model.n
    transition = CombinedLinearGaussianTransitionModel(
        [RandomWalk(model.q_var) for _ in range(n)], seed=seed)
    meas = RadioMeasurement(ndim_state=n, mapping=tuple(range(n)), radio=model)
    predictor = ParticlePredictor(transition)
    updater = ParticleUpdater(meas, resampler=SystematicResampler())
    rng = np.random.default_rng(seed)
    x0 = mean + rng.standard_normal((N, n)) @ np.linalg.cholesky(cov).T
    t0 = datetime.datetime(2026, 1, 1)
    box = {"state": ParticleState(StateVectors(x0.T), log_weight=np.full(N, -math.log(N)),
                                  timestamp=t0)}

    def step(k: int, z: float, robot: NDArray) -> None:
        meas.robot = np.asarray(robot, dtype=float)
        ts = t0 + datetime.timedelta(seconds=int(k))
        pred = predictor.predict(box["state"], timestamp=ts)
        det = Detection(StateVector([float(z)]), timestamp=ts, measurement_model=meas)
        box["state"] = updater.update(SingleHypothesis(pred, det))

    return step, lambda: box["state"]
