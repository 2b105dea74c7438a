"""Repeated-readings consistency check of a filter on a static radio source.

One simulated ``los`` run's readings are fed again and again (a static source observed
from the same places: readings that are not independent). Printed at the last step:
the position error (m), the estimate's sd ``√(tr P / 2)`` (m), the mean NEES over the
second half of the run and the fraction of those steps whose truth lies outside the
99 % ellipse (NEES > 9.21).

    PYTHONPATH=src python scripts/repeated_readings.py gmf 6000 --q-var 0.5 \\
        --option gmf.mi_bound_order=paper

``--temper RHO`` inflates each reading's ``R`` by ``1/α_j``, ``α_j = I_n − I_{n−1}``,
``I_n = 1/(ρ + (1 − ρ)/n)`` for the ``n``-th reading in the same 2 m cell (a cell is
worth at most ``1/ρ`` independent readings; the spatial part of rate-independent
updates).
"""

from __future__ import annotations

import argparse

import numpy as np

from gmfloc.filters import filter_step, make_filter, parse_options
from gmfloc.models.radio import RadioSNR
from gmfloc.radio.localize import DEFAULT_OPTIONS, position_prior
from gmfloc.radio.sim import load_scenario, simulate


class _Tempered(RadioSNR):
    """RadioSNR whose context is ``(position, r_scale)``: ``R`` multiplied by ``r_scale``."""

    def _robot(self, context):
        return super()._robot(context[0])

    def R(self, k, z, context=None):
        return super().R(k, z, context) * context[1]


def cell_scales(xy: np.ndarray, rho: float, cell: float = 2.0) -> np.ndarray:
    """``1/α_j`` per reading (module docstring)."""
    counts: dict[tuple[int, int], int] = {}
    out = np.empty(len(xy))

    def info(m: int) -> float:
        return 0.0 if m == 0 else 1.0 / (rho + (1.0 - rho) / m)

    for i, p in enumerate(xy):
        c = (int(np.floor(p[0] / cell)), int(np.floor(p[1] / cell)))
        n = counts.get(c, 0) + 1
        counts[c] = n
        out[i] = 1.0 / max(info(n) - info(n - 1), 1e-6)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("filter")
    ap.add_argument("steps", type=int)
    ap.add_argument("--q-var", type=float, default=0.5, help="RadioSNR q_var (m² per step)")
    ap.add_argument("--particles", type=int, default=500)
    ap.add_argument("--option", action="append", default=[], help="FILTER.KEY=VALUE")
    ap.add_argument("--temper", type=float, default=None, metavar="RHO")
    a = ap.parse_args()
    log = simulate(load_scenario("los"), np.random.default_rng(1)).log
    tr = log.track(log.robots()[0])
    src = tr.source_xy[:2]
    opts = {**DEFAULT_OPTIONS.get(a.filter, {}), **parse_options(a.option).get(a.filter, {})}
    model = RadioSNR(q_var=a.q_var) if a.temper is None else _Tempered(q_var=a.q_var)
    xy_all = np.concatenate([tr.xy] * (a.steps // len(tr) + 1))[: a.steps]
    scales = None if a.temper is None else cell_scales(xy_all, a.temper)
    filt = make_filter(a.filter, model, n_particles=a.particles,
                       rng=np.random.default_rng(0), **opts)
    filt.initialize(*position_prior(tr.xy[0]))
    nees, errs = [], []
    for k in range(1, a.steps + 1):
        i = (k - 1) % len(tr)
        z = None if np.isnan(tr.snr[i]) else tr.snr[i]
        ctx = tr.xy[i] if scales is None else (tr.xy[i], scales[k - 1])
        s = filter_step(filt, k, z, ctx)
        e = s.mean[:2] - src
        P = s.cov[:2, :2]
        if k > a.steps // 2:
            nees.append(float(e @ np.linalg.solve(P, e)))
            errs.append(float(np.linalg.norm(e)))
    nees_a = np.array(nees)
    print(f"{a.filter} {opts} q_var={a.q_var} temper={a.temper} steps={a.steps}: "
          f"error {errs[-1]:.2f} m, sd {np.sqrt(np.trace(P) / 2):.3f} m, "
          f"mean NEES {nees_a.mean():.1f}, out99 {np.mean(nees_a > 9.21):.2f}")


if __name__ == "__main__":
    main()
