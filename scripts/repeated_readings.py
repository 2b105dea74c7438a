"""Repeated-readings consistency check of a filter on a static radio source.

One simulated ``los`` run's readings are fed again and again (a static source observed
from the same places: readings that are not independent). Printed at the last step:
the position error (m), the estimate's sd ``√(tr P / 2)`` (m), the mean NEES over the
second half of the run and the fraction of those steps whose truth lies outside the
99 % ellipse (NEES > 9.21).

    PYTHONPATH=src python scripts/repeated_readings.py gmf 6000 --q-var 0.5 \\
        --option gmf.mi_bound_order=paper
"""

from __future__ import annotations

import argparse

import numpy as np

from gmfloc.filters import filter_step, make_filter, parse_options
from gmfloc.models.radio import RadioSNR
from gmfloc.radio.localize import DEFAULT_OPTIONS, position_prior
from gmfloc.radio.sim import load_scenario, simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("filter")
    ap.add_argument("steps", type=int)
    ap.add_argument("--q-var", type=float, default=0.5, help="RadioSNR q_var (m² per step)")
    ap.add_argument("--particles", type=int, default=500)
    ap.add_argument("--option", action="append", default=[], help="FILTER.KEY=VALUE")
    a = ap.parse_args()
    log = simulate(load_scenario("los"), np.random.default_rng(1)).log
    tr = log.track(log.robots()[0])
    src = tr.source_xy[:2]
    opts = {**DEFAULT_OPTIONS.get(a.filter, {}), **parse_options(a.option).get(a.filter, {})}
    filt = make_filter(a.filter, RadioSNR(q_var=a.q_var), n_particles=a.particles,
                       rng=np.random.default_rng(0), **opts)
    filt.initialize(*position_prior(tr.xy[0]))
    nees, errs = [], []
    for k in range(1, a.steps + 1):
        i = (k - 1) % len(tr)
        z = None if np.isnan(tr.snr[i]) else tr.snr[i]
        s = filter_step(filt, k, z, tr.xy[i])
        e = s.mean[:2] - src
        P = s.cov[:2, :2]
        if k > a.steps // 2:
            nees.append(float(e @ np.linalg.solve(P, e)))
            errs.append(float(np.linalg.norm(e)))
    nees_a = np.array(nees)
    print(f"{a.filter} {opts} q_var={a.q_var} steps={a.steps}: error {errs[-1]:.2f} m, "
          f"sd {np.sqrt(np.trace(P) / 2):.3f} m, mean NEES {nees_a.mean():.1f}, "
          f"out99 {np.mean(nees_a > 9.21):.2f}")


if __name__ == "__main__":
    main()
