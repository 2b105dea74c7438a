"""Radio propagation for the simulator: multi-wall log-distance path loss, correlated
shadowing, Rician / Rayleigh fading, whole-dB readings and a noise floor.

This is the *ground truth* the filters are tested against, and it is deliberately richer
than the filters' bimodal log-linear model (``ẑ = p1 · log10 d + p2`` per LOS/NLOS branch).
For a source at ``s`` and a robot at ``p_k`` (metres) the SNR in dB is::

    d_k     = max(‖p_k − s‖, d_min)
    SNR_k   = SNR_1m − 10 n log10 d_k − Σ_w L_w · crossed_w(p_k → s) − X_k + G_k

* ``SNR_1m`` (dB) is the SNR at 1 m and ``n`` the path-loss exponent (2 in free space,
  2–3 inside buildings).
* ``Σ L_w`` is the multi-wall (Motley–Keenan) term: the loss of every wall the straight
  path crosses (:meth:`gmfloc.radio.sim.FloorPlan.wall_losses`). It depends on the geometry, not
  on ``d``, so the NLOS readings are *not* a log-linear function of distance.
* ``X_k`` is log-normal shadowing: a zero-mean Gaussian field of standard deviation
  ``σ_X = shadowing_db`` with exponential spatial correlation (Gudmundson's model),
  sampled along the robot's path as an AR(1) process in the travelled distance ``s_k``::

      X_0 = σ_X e_0,   X_k = ρ_k X_{k−1} + σ_X √(1 − ρ_k²) e_k,   ρ_k = exp(−(s_k − s_{k−1}) / L)

  with ``e_k ~ N(0, 1)`` and correlation length ``L = shadowing_corr_m``, so that
  ``corr(X_j, X_k) = exp(−|s_k − s_j| / L)`` (a standing robot sees a constant ``X``).
  Unrolled, ``X_k = Σ_{j≤k} exp(−(s_k − s_j)/L) u_j`` with ``u_j = σ_X b_j e_j``; this
  is evaluated with cumulative sums (in blocks short enough that ``exp(s/L)`` cannot
  overflow) instead of a Python loop over samples.
* ``G_k = 10 log10 |g_k|²`` is small-scale fading with ``E|g|² = 1``: Rician with
  K-factor ``K = 10^(rician_k_db / 10)`` when the path is line of sight, Rayleigh (``K = 0``)
  otherwise::

      g = √(K / (K + 1)) + √(1 / (K + 1)) · (a + i b) / √2,   a, b ~ N(0, 1)

  (the phase of the specular term is irrelevant to ``|g|``). Samples 1 m apart at 5 GHz
  (λ = 6 cm) are independent, so ``G_k`` is drawn i.i.d. Its dB mean is ≈ −2.5 dB for
  Rayleigh and its spread ≈ 5.6 dB (≈ 3.3 dB for K = 6 dB).

The reading is ``round(SNR_k)`` in whole dB; a rounded value below ``noise_floor_db`` is
no reading at all (NaN), not a zero.

Defaults (:class:`PropagationParams`): ``SNR_1m = 60 dB``, ``n = 2.2``, ``d_min = 0.5 m``,
``σ_X = 4 dB``, ``L = 3 m``, ``K = 6 dB``, noise floor 3 dB: a 5 GHz access point indoors
reads ≈ 60 dB at 1 m, ≈ 25 dB at 40 m in line of sight, and reaches the floor at ≈ 40–70 m
through two to four 6–8 dB walls.

Every random number comes from the ``numpy.random.Generator`` passed in, drawn in a fixed
order (``K`` normals for shadowing, then ``2K`` for fading) whatever the parameters, so
switching one effect off leaves the realisation of the others unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import GmflocError, ShapeError, check_array
from gmfloc.radio.sim.floorplan import FloorPlan

__all__ = ["PropagationParams", "fading_db", "shadowing_along_path", "snr_db"]

# Largest travelled distance, in correlation lengths, covered by one cumulative-sum block:
# exp(±_MAX_SPAN) stays far inside float64 range.
_MAX_SPAN = 200.0


@dataclass(frozen=True)
class PropagationParams:
    """Parameters of :func:`snr_db` (see the module docstring for the equations).

    snr_1m_db : SNR at 1 m, dB.
    exponent : path-loss exponent ``n``.
    d_min_m : distances are clipped below at this, metres.
    shadowing_db : shadowing standard deviation ``σ_X``, dB (0 = off).
    shadowing_corr_m : shadowing correlation length ``L`` along the path, metres
        (0 = independent per sample).
    rician_k_db : Rician K-factor of the LOS fading, dB.
    fading : False switches small-scale fading off (``G = 0``).
    noise_floor_db : rounded readings below this are missing (NaN), dB.
    """

    snr_1m_db: float = 60.0
    exponent: float = 2.2
    d_min_m: float = 0.5
    shadowing_db: float = 4.0
    shadowing_corr_m: float = 3.0
    rician_k_db: float = 6.0
    fading: bool = True
    noise_floor_db: float = 3.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "fading":
                if not isinstance(v, bool | np.bool_):
                    raise GmflocError(f"propagation.fading: expected true/false, got {v!r}")
                continue
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise GmflocError(f"propagation.{f.name}: expected a finite number, got {v!r}")
            object.__setattr__(self, f.name, float(v))
        if self.d_min_m <= 0:
            raise GmflocError(f"propagation.d_min_m: expected > 0, got {self.d_min_m}")
        for name in ("shadowing_db", "shadowing_corr_m", "exponent"):
            if getattr(self, name) < 0:
                raise GmflocError(f"propagation.{name}: expected >= 0, got {getattr(self, name)}")

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None, where: str = "propagation"
                  ) -> PropagationParams:
        """Build from a mapping, rejecting unknown keys (``where`` names the source)."""
        if d is None:
            return cls()
        if not isinstance(d, Mapping):
            raise GmflocError(f"{where}: expected a mapping of propagation parameters")
        known = {f.name for f in fields(cls)}
        for key in d:
            if key not in known:
                raise GmflocError(f"{where}: unknown key '{key}' (known: "
                                  f"{', '.join(sorted(known))})")
        try:
            return cls(**dict(d))
        except GmflocError as exc:
            raise GmflocError(f"{where}: {exc}") from None

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict of the parameters."""
        return asdict(self)


def shadowing_along_path(
    travelled_m: ArrayLike, sigma_db: float, corr_m: float, rng: np.random.Generator
) -> NDArray[np.float64]:
    """Exponentially correlated Gaussian shadowing ``X_k`` (dB) along a path with
    cumulative travelled distance ``travelled_m`` (K,) (module docstring: AR(1) in
    distance). Draws exactly ``K`` standard normals from ``rng``."""
    s = np.asarray(travelled_m, dtype=float).reshape(-1)
    K = s.size
    e = rng.standard_normal(K)
    if K == 0 or sigma_db == 0:
        return np.zeros(K)
    if corr_m <= 0:
        return sigma_db * e
    ds = np.diff(s)
    if np.any(ds < -1e-9):
        raise GmflocError("travelled_m: must be non-decreasing (cumulative distance)")
    z = s / corr_m  # distance in correlation lengths
    b = np.ones(K)
    b[1:] = np.sqrt(-np.expm1(-2.0 * np.maximum(ds, 0.0) / corr_m))  # √(1 − ρ²)
    u = sigma_db * b * e
    out = np.empty(K)
    carry, z_prev = 0.0, z[0]
    k0 = 0
    while k0 < K:
        k1 = int(np.searchsorted(z, z[k0] + _MAX_SPAN, side="right"))
        k1 = max(k1, k0 + 1)
        zb = z[k0:k1] - z[k0]
        acc = np.cumsum(np.exp(zb) * u[k0:k1])
        out[k0:k1] = np.exp(-zb) * acc + np.exp(-(z[k0:k1] - z_prev)) * carry
        carry, z_prev = out[k1 - 1], z[k1 - 1]
        k0 = k1
    return out


def fading_db(los: ArrayLike, rician_k_db: float, rng: np.random.Generator
              ) -> NDArray[np.float64]:
    """Small-scale fading gain ``10 log10 |g|²`` (dB), Rician (K-factor ``rician_k_db``)
    where ``los`` and Rayleigh elsewhere, ``E|g|² = 1``. Draws ``2K`` standard normals."""
    los = np.asarray(los, dtype=bool).reshape(-1)
    ab = rng.standard_normal((los.size, 2))
    kf = np.where(los, 10.0 ** (rician_k_db / 10.0), 0.0)
    re = np.sqrt(kf / (kf + 1.0)) + np.sqrt(0.5 / (kf + 1.0)) * ab[:, 0]
    im = np.sqrt(0.5 / (kf + 1.0)) * ab[:, 1]
    power = np.maximum(re * re + im * im, 1e-30)  # |g|² = 0 has probability zero
    return 10.0 * np.log10(power)


def snr_db(
    floorplan: FloorPlan,
    source_xy: ArrayLike,
    positions: ArrayLike,
    travelled_m: ArrayLike,
    rng: np.random.Generator,
    params: PropagationParams | Mapping[str, Any] | None = None,
    height_m: float = 0.0,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Simulated SNR of a source at ``source_xy`` (2,) seen from ``positions`` (K, 2).

    ``height_m`` is the receiver's height above the source (m, e.g. a drone over a
    ground transmitter): the distance is then ``√(‖p − s‖² + height_m²)``; the walls
    are full height (a path that crosses one in plan crosses it).

    ``travelled_m`` (K,) is the distance travelled along the path (for the shadowing
    correlation). Returns ``(snr, clean, los)``: ``snr`` (K,) whole-dB readings with NaN
    where below the noise floor, ``clean`` (K,) the SNR before rounding and flooring,
    ``los`` (K,) True where no wall blocks the straight path. See the module docstring.
    """
    if not isinstance(rng, np.random.Generator):
        raise GmflocError(f"rng: expected a numpy.random.Generator, got {type(rng).__name__}")
    if not isinstance(params, PropagationParams):
        params = PropagationParams.from_dict(params)
    src = check_array("source_xy", source_xy, (2,))
    pos = np.asarray(positions, dtype=float)
    if pos.ndim != 2 or pos.shape[1] != 2:
        raise ShapeError(f"positions: expected shape (K, 2), got {pos.shape}")
    K = pos.shape[0]
    pos = check_array("positions", pos, (K, 2))
    trav = check_array("travelled_m", np.asarray(travelled_m, dtype=float).reshape(-1), (K,))
    crossed = floorplan.crossings(pos, src)
    los = ~crossed.any(axis=1)
    walls = crossed.astype(float) @ floorplan.wall_loss_db
    d = np.hypot(pos[:, 0] - src[0], pos[:, 1] - src[1])
    if height_m:
        d = np.hypot(d, float(height_m))
    d = np.maximum(d, params.d_min_m)
    shadow = shadowing_along_path(trav, params.shadowing_db, params.shadowing_corr_m, rng)
    fade = fading_db(los, params.rician_k_db, rng)
    if not params.fading:
        fade = np.zeros(K)
    clean = params.snr_1m_db - 10.0 * params.exponent * np.log10(d) - walls - shadow + fade
    reading = np.rint(clean)
    snr = np.where(reading < params.noise_floor_db, np.nan, reading)
    return snr, clean, los
