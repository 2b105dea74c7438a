"""Psiaki's blind tricyclist: the nonlinear, weakly observable benchmark (the paper's §IV).

M. L. Psiaki, "The blind tricyclist problem and a comparative study of nonlinear
filters: a challenging benchmark for evaluating nonlinear estimation methods",
*IEEE Control Systems Magazine* 33(3), 2013. A tricyclist rides blind through a
park; two friends ride merry-go-rounds and shout now and then; each shout gives
the *relative bearing* from the rider to that friend. Nothing else is measured.

State (``n = 7``), in Psiaki's order (the paper's eq. 15 lists the same states as
``[X, Y, θ, φ1, φ̇1, φ2, φ̇2]``, but the published scenario values — :data:`X0`,
:data:`P0` — follow this one)::

    x = [X, Y, θ, φ1, φ2, φ̇1, φ̇2]

``X, Y`` (m): east/north position of the mid-point between the rear wheels;
``θ`` (rad): heading, from east, counter-clockwise; ``φ1, φ2`` (rad): the
merry-go-round angles; ``φ̇1, φ̇2`` (rad/s): their (constant) rates. Angles in
the state are *not* wrapped (a filter's mean of nearby angles stays meaningful);
only bearings and bearing residuals are wrapped to ``(−π, π]``.

Dynamics. Sample times ``t_k = Δ k`` with ``Δ = 0.5 s``, ``k = 0 … 282``. The
command ``u_k = (V_k, γ_k)`` (speed m/s, front-wheel steer angle rad, positive
left; :data:`COMMANDS`) acts over the interval ``[t_k, t_{k+1})``. Following the
protocol of :mod:`gmfloc.models.protocol`, ``f(x, k, w)`` is the transition *into*
step ``k`` (from ``t_{k−1}`` to ``t_k``), so **f at step k uses u_{k−1}**
(``COMMANDS[k − 1]``), ``k = 1 … 282``. With process noise
``w = (w1 … w5)`` (speed, steer, east slip rate, north slip rate, heading slip
rate), ``V = V_{k−1} + w1``, ``γ = γ_{k−1} + w2``, wheel base ``b_w = 1.25 m``::

    η  = Δ V tan(γ) / b_w                    (heading change over the interval)
    s(η) = sin η / η,   c(η) = (cos η − 1) / η     (Taylor series for |η| ≤ 0.02)
    X' = X + V Δ (sin θ · c + cos θ · s) + w3 Δ
    Y' = Y + V Δ (−cos θ · c + sin θ · s) + w4 Δ
    θ' = θ + η + w5 Δ
    φm' = φm + φ̇m Δ,   φ̇m' = φ̇m            (m = 1, 2)

(the exact integral of a constant-speed, constant-turn-rate arc). ``w ~ N(0, Q)``
with ``Q`` = :data:`Q_DIAG` on the diagonal. ``F = ∂f/∂x`` and ``Γ = ∂f/∂w`` are
analytic; the speed and steer columns of ``Γ`` carry ``ds/dη`` and ``dc/dη``
(also by Taylor series near ``η = 0``).

Measurement. Rider position ``X_r = X + b_r cos θ``, ``Y_r = Y + b_r sin θ``
(``b_r = 0.3 m``); friend ``m`` sits at ``(Xc_m + ρ_m cos φm, Yc_m + ρ_m sin φm)``
with centres ``(0, −15)``, ``(2, 15)`` m and radii ``7.5``, ``6.5`` m. With
``ΔX = X_friend − X_r``, ``ΔY = Y_friend − Y_r`` the measured relative bearing is::

    ψ_m = wrap(atan2(ΔY, ΔX) − θ) + v_m,   v_m ~ N(0, σ_m²)

``σ1 = 1°``, ``σ2 = 2/3°`` (in rad). Channel 0 (friend 1) is measured at
``k = 1, 7, …, 277``, channel 1 (friend 2) at ``k = 4, 10, …, 280``; at every
other step there is no measurement. Residuals are wrapped to ``(−π, π]``.

Example::

    import numpy as np, gmfloc
    from gmfloc.models.tricyclist import Tricyclist, X0, P0, N_STEPS

    model = Tricyclist()
    rng = np.random.default_rng(0)
    truth, zs = model.simulate(rng)
    filt = gmfloc.make_filter("ekf", model)
    filt.initialize(model.initial_mean(rng), P0)
    for k in range(1, N_STEPS + 1):
        filt.predict(k)
        filt.update(k, zs[k])
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import ShapeError
from gmfloc.models.protocol import Model, wrap_angle

__all__ = [
    "B_R",
    "B_W",
    "CENTERS",
    "COMMANDS",
    "DT",
    "ETA_TAYLOR",
    "N_STEPS",
    "P0",
    "Q_DIAG",
    "RADII",
    "SIGMAS",
    "X0",
    "Tricyclist",
    "commands",
    "sinc_terms",
]

#: sample interval Δ (s)
DT = 0.5
#: number of transitions; samples k = 0 … N_STEPS
N_STEPS = 282
#: wheel base b_w (m)
B_W = 1.25
#: rider offset b_r ahead of the rear-axle mid-point (m)
B_R = 0.3
#: merry-go-round centres (m), one row per friend
CENTERS = np.array([[0.0, -15.0], [2.0, 15.0]])
#: merry-go-round radii (m)
RADII = np.array([7.5, 6.5])
#: bearing noise standard deviations σ1, σ2 (rad): 1° and 2/3°
SIGMAS = np.array([0.017453292519943295, 0.011635528346628864])
#: diagonal of the process-noise covariance Q (speed, steer, east, north, heading slip)
Q_DIAG = np.array(
    [
        0.05673758865248227,
        3.852729067437278e-06,
        0.006304176516942474,
        0.006304176516942474,
        2.894774931249095e-06,
    ]
)
#: true initial state x0
X0 = np.array(
    [
        40.197042439166424,
        -32.09704143228378,
        np.pi / 2,
        5.119059895756811,
        5.691258590395267,
        2 * np.pi / 50,
        -2 * np.pi / 70,
    ]
)
#: prior covariance P0
P0 = np.diag(
    [
        18.75**2,
        18.75**2,
        (5 * np.pi / 8) ** 2,
        (5 * np.pi / 6) ** 2,
        (5 * np.pi / 6) ** 2,
        0.01857**2,
        0.01857**2,
    ]
)
#: |η| at or below which s, c and their derivatives use Taylor series
ETA_TAYLOR = 0.02

# steer angles of Psiaki's command table (rad)
_GAMMA_R = -0.21480044750582214
_GAMMA_L = 0.12951931887297355
# shout schedule: first step and period of each channel
_FIRST_SHOUT = (1, 4)
_SHOUT_PERIOD = 6


def commands() -> NDArray:
    """The ``(282, 2)`` command table ``(V_k, γ_k)``, ``k = 0 … 281`` (Psiaki 2013's scenario).

    Row ``k`` acts over ``[t_k, t_{k+1})``, i.e. in the transition ``f(·, k + 1, ·)``.
    """
    u = np.zeros((N_STEPS, 2))
    k = np.arange(N_STEPS, dtype=float)
    V, g = u[:, 0], u[:, 1]
    segments = [  # (first, last, speed as a function of k, steer)
        (0, 20, lambda k: 0.09 * k, 0.0),
        (21, 64, lambda k: np.full_like(k, 1.8), 0.0),
        (65, 74, lambda k: 1.755 - 0.09 * (k - 65), 0.0),
        (75, 94, lambda k: np.full_like(k, 0.9), _GAMMA_R),
        (95, 97, lambda k: -0.225 * (k - 95), _GAMMA_L),
        (98, 162, lambda k: np.full_like(k, -0.45), _GAMMA_L),
        (163, 164, lambda k: -0.225 * (164 - k), _GAMMA_L),
        (165, 185, lambda k: 0.09 * (k - 165), 0.0),
        (186, 204, lambda k: np.full_like(k, 1.8), 0.0),
        (205, 214, lambda k: 1.755 - 0.09 * (k - 205), 0.0),
        (215, 234, lambda k: np.full_like(k, 0.9), _GAMMA_R),
        (235, 244, lambda k: 0.945 + 0.09 * (k - 235), 0.0),
        (245, 261, lambda k: np.full_like(k, 1.8), 0.0),
        (262, 281, lambda k: 1.71 - 0.09 * (k - 262), 0.0),
    ]
    for first, last, speed, steer in segments:
        sl = slice(first, last + 1)
        V[sl] = speed(k[sl])
        g[sl] = steer
    return u


#: the command table, computed once (read-only)
COMMANDS = commands()
COMMANDS.setflags(write=False)


def _taylor_terms(eta: NDArray) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Taylor series of s, c, ds/dη, dc/dη about 0 (error < 1e-19 for |η| ≤ 0.02)."""
    e2 = eta * eta
    s = 1.0 - e2 / 6.0 * (1.0 - e2 / 20.0 * (1.0 - e2 / 42.0))
    c = -eta / 2.0 * (1.0 - e2 / 12.0 * (1.0 - e2 / 30.0 * (1.0 - e2 / 56.0)))
    ds = -eta / 3.0 * (1.0 - e2 / 10.0 * (1.0 - e2 / 28.0 * (1.0 - e2 / 54.0)))
    dc = -0.5 + e2 / 8.0 * (1.0 - e2 / 18.0 * (1.0 - e2 / 40.0))
    return s, c, ds, dc


def _closed_terms(eta: NDArray) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Closed forms of s, c, ds/dη, dc/dη (η ≠ 0); ``cos η − 1 = −2 sin²(η/2)``
    avoids the cancellation of the textbook form."""
    sin, cos = np.sin(eta), np.cos(eta)
    one_minus_cos = 2.0 * np.sin(0.5 * eta) ** 2
    s = sin / eta
    c = -one_minus_cos / eta
    ds = (eta * cos - sin) / eta**2
    dc = (one_minus_cos - eta * sin) / eta**2
    return s, c, ds, dc


def sinc_terms(eta: ArrayLike) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """``s(η) = sin η / η``, ``c(η) = (cos η − 1) / η`` and their derivatives.

    Returns ``(s, c, ds/dη, dc/dη)``, each shaped like ``eta``; Taylor series
    for ``|η| ≤`` :data:`ETA_TAYLOR`, closed forms above.
    """
    eta = np.asarray(eta, dtype=float)
    small = np.abs(eta) <= ETA_TAYLOR
    safe = np.where(small, 1.0, eta)  # keeps the closed forms finite where unused
    tay = _taylor_terms(eta)
    clo = _closed_terms(safe)
    s, c, ds, dc = (np.where(small, t, cl) for t, cl in zip(tay, clo, strict=True))
    return s, c, ds, dc


class Tricyclist(Model):
    """The blind tricyclist (see the module docstring for the equations).

    ``n = 7`` states, ``q = 5`` noise inputs, ``m = 2`` bearing channels (friend 1,
    friend 2; at most one measured per step). Stateless: the constants are the
    module's (:data:`COMMANDS`, :data:`Q_DIAG`, :data:`SIGMAS`, …).
    """

    n = 7
    q = 5
    m = 2

    # --- input checks ----------------------------------------------------------
    def _check_x(self, x: ArrayLike) -> NDArray:
        arr = np.asarray(x, dtype=float)
        if arr.ndim != 2 or arr.shape[1] != self.n:
            raise ShapeError(f"x: expected shape (N, {self.n}), got {arr.shape}")
        return arr

    def _check_w(self, w: ArrayLike | None, N: int) -> NDArray | None:
        if w is None:
            return None
        arr = np.asarray(w, dtype=float)
        if arr.shape != (N, self.q):
            raise ShapeError(f"w: expected shape ({N}, {self.q}) or None, got {arr.shape}")
        return arr

    @staticmethod
    def _command(k: int) -> tuple[float, float]:
        """``(V, γ)`` of the transition into step ``k``: ``u_{k−1}``."""
        if isinstance(k, bool) or not isinstance(k, int | np.integer):
            raise ValueError(f"k: expected an integer step, got {k!r}")
        if not 1 <= k <= N_STEPS:
            raise ValueError(f"k: the transition of step k needs 1 <= k <= {N_STEPS}, got {k}")
        V, g = COMMANDS[int(k) - 1]
        return float(V), float(g)

    # --- dynamics --------------------------------------------------------------
    def _arc(self, x: NDArray, k: int, w: NDArray | None):
        """Shared pieces of f and its Jacobians for the rows of ``x``."""
        V0, g0 = self._command(k)
        # noise-free (the Jacobians): V and γ are the command's, the same for every row,
        # so the arc terms are scalars that broadcast — N-fold less trigonometry
        V = np.asarray(V0) if w is None else V0 + w[:, 0]
        g = np.asarray(g0) if w is None else g0 + w[:, 1]
        tan_g = np.tan(g)
        eta = DT * V * tan_g / B_W
        s, c, ds, dc = sinc_terms(eta)
        sin_t, cos_t = np.sin(x[:, 2]), np.cos(x[:, 2])
        return V, g, tan_g, eta, s, c, ds, dc, sin_t, cos_t

    def f(self, x: NDArray, k: int, w: NDArray | None = None) -> NDArray:
        """``x_k = f(x_{k−1}, w_k)`` with command ``u_{k−1}``; ``x`` (N, 7), ``w`` (N, 5)."""
        x = self._check_x(x)
        w = self._check_w(w, x.shape[0])
        V, _, _, eta, s, c, _, _, sin_t, cos_t = self._arc(x, k, w)
        VD = V * DT
        out = x.copy()
        out[:, 0] += VD * (sin_t * c + cos_t * s)
        out[:, 1] += VD * (-cos_t * c + sin_t * s)
        out[:, 2] += eta
        out[:, 3:5] += DT * x[:, 5:7]
        if w is not None:
            out[:, 0] += DT * w[:, 2]
            out[:, 1] += DT * w[:, 3]
            out[:, 2] += DT * w[:, 4]
        return out

    def F(self, x: NDArray, k: int) -> NDArray:
        """``∂f/∂x`` at ``w = 0``, ``(N, 7, 7)``."""
        x = self._check_x(x)
        V, _, _, _, s, c, _, _, sin_t, cos_t = self._arc(x, k, None)
        VD = V * DT
        J = np.broadcast_to(np.eye(self.n), (x.shape[0], self.n, self.n)).copy()
        J[:, 0, 2] = VD * (cos_t * c - sin_t * s)
        J[:, 1, 2] = VD * (sin_t * c + cos_t * s)
        J[:, 3, 5] = DT
        J[:, 4, 6] = DT
        return J

    def Gamma(self, x: NDArray, k: int) -> NDArray:
        """``∂f/∂w`` at ``w = 0``, ``(N, 7, 5)``."""
        x = self._check_x(x)
        V, g, tan_g, _, s, c, ds, dc, sin_t, cos_t = self._arc(x, k, None)
        deta_dV = DT * tan_g / B_W
        deta_dg = DT * V / (B_W * np.cos(g) ** 2)
        VD = V * DT
        dX_deta = VD * (sin_t * dc + cos_t * ds)
        dY_deta = VD * (-cos_t * dc + sin_t * ds)
        G = np.zeros((x.shape[0], self.n, self.q))
        G[:, 0, 0] = DT * (sin_t * c + cos_t * s) + dX_deta * deta_dV
        G[:, 1, 0] = DT * (-cos_t * c + sin_t * s) + dY_deta * deta_dV
        G[:, 2, 0] = deta_dV
        G[:, 0, 1] = dX_deta * deta_dg
        G[:, 1, 1] = dY_deta * deta_dg
        G[:, 2, 1] = deta_dg
        G[:, 0, 2] = DT
        G[:, 1, 3] = DT
        G[:, 2, 4] = DT
        return G

    def Q(self, k: int) -> NDArray:
        """Process-noise covariance ``diag(Q_DIAG)`` (the same at every step)."""
        return np.diag(Q_DIAG)

    # --- measurement -----------------------------------------------------------
    def channels(self, k: int, context: object = None) -> NDArray:
        """``[0]`` at k = 1, 7, …, 277; ``[1]`` at k = 4, 10, …, 280; else empty."""
        k = int(k)
        if 1 <= k <= N_STEPS:
            for ch, first in enumerate(_FIRST_SHOUT):
                if k >= first and (k - first) % _SHOUT_PERIOD == 0:
                    return np.array([ch])
        return np.zeros(0, dtype=int)

    def _geometry(self, x: NDArray, k: int, context: object):
        x = self._check_x(x)
        ch = self.channels(k, context)
        cos_t, sin_t = np.cos(x[:, 2]), np.sin(x[:, 2])
        phi = x[:, 3 + ch]  # (N, m_k)
        rho = RADII[ch]
        cos_p, sin_p = np.cos(phi), np.sin(phi)
        dX = CENTERS[ch, 0] + rho * cos_p - (x[:, :1] + B_R * cos_t[:, None])
        dY = CENTERS[ch, 1] + rho * sin_p - (x[:, 1:2] + B_R * sin_t[:, None])
        return x, ch, cos_t, sin_t, rho, cos_p, sin_p, dX, dY

    def h(self, x: NDArray, k: int, context: object = None) -> NDArray:
        """Relative bearings of the channels measured at ``k``, ``(N, m_k)``, wrapped."""
        x, _, _, _, _, _, _, dX, dY = self._geometry(x, k, context)
        return wrap_angle(np.arctan2(dY, dX) - x[:, 2:3])

    def H(self, x: NDArray, k: int, context: object = None) -> NDArray:
        """``∂h/∂x``, ``(N, m_k, 7)``."""
        x, ch, cos_t, sin_t, rho, cos_p, sin_p, dX, dY = self._geometry(x, k, context)
        r2 = dX**2 + dY**2
        J = np.zeros((x.shape[0], ch.size, self.n))
        J[:, :, 0] = dY / r2
        J[:, :, 1] = -dX / r2
        J[:, :, 2] = -B_R * (dY * sin_t[:, None] + dX * cos_t[:, None]) / r2 - 1.0
        dphi = rho * (dX * cos_p + dY * sin_p) / r2  # (N, m_k)
        for j, c in enumerate(ch):  # at most one channel: a loop over channels, not rows
            J[:, j, 3 + c] = dphi[:, j]
        return J

    def R(self, k: int, z: NDArray | None = None, context: object = None) -> NDArray:
        """``diag(σ²)`` of the channels measured at ``k``, ``(m_k, m_k)``."""
        return np.diag(SIGMAS[self.channels(k, context)] ** 2)

    def residual(self, z: NDArray, zhat: NDArray) -> NDArray:
        """``wrap(z − ẑ)`` to ``(−π, π]`` (broadcasts)."""
        return wrap_angle(np.asarray(z, dtype=float) - np.asarray(zhat, dtype=float))

    # --- Monte Carlo helpers (the protocol of the paper's Table III) -----------
    def simulate(
        self, rng: np.random.Generator, noise: bool = True
    ) -> tuple[NDArray, list[NDArray | None]]:
        """One truth run from :data:`X0`.

        Returns ``states`` ``(283, 7)`` (``states[0] = X0``,
        ``states[k] = f(states[k−1], k, w_k)``, ``w_k ~ N(0, Q)``) and a list of
        283 measurements: ``None`` where nobody shouts, else a ``(1,)`` array, the
        true bearing plus ``N(0, σ²)`` noise, wrapped. With ``noise=False`` both
        noises are zero and ``rng`` is not drawn from. Per step ``k`` the draws
        are ``w_k`` (5 normals) then, if someone shouts, the bearing noise.
        """
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng: expected a numpy.random.Generator, got {rng!r}")
        sq = np.sqrt(Q_DIAG)
        x = X0[None].copy()
        states = np.empty((N_STEPS + 1, self.n))
        states[0] = X0
        zs: list[NDArray | None] = [None]
        for k in range(1, N_STEPS + 1):
            w = (sq * rng.standard_normal(self.q))[None] if noise else None
            x = self.f(x, k, w)
            states[k] = x[0]
            ch = self.channels(k)
            if ch.size == 0:
                zs.append(None)
                continue
            z = self.h(x, k)[0]
            if noise:
                z = wrap_angle(z + SIGMAS[ch] * rng.standard_normal(ch.size))
            zs.append(z)
        return states, zs

    def initial_mean(self, rng: np.random.Generator) -> NDArray:
        """The filters' initial mean ``x̂0 = x0 + chol(P0) · randn(7)``."""
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng: expected a numpy.random.Generator, got {rng!r}")
        return X0 + np.linalg.cholesky(P0) @ rng.standard_normal(self.n)
