"""Time one blind-tricyclist run per filter (N = 7000), with or without the speed-ups.

Before/after figures for ``docs/filters.md`` and ``gmfloc.runtime``: the grid DBSCAN
(``--dbscan-method sklearn`` is scikit-learn's) and the allocator tuning
(``--no-tune-allocator``). One process, the filter loop only::

    python scripts/tricyclist_timing.py --filters gmf,pgm-du --seed 0
    python scripts/tricyclist_timing.py --filters pgm-du --dbscan-method sklearn
    python scripts/tricyclist_timing.py --filters gmf --no-tune-allocator
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import gmfloc
from gmfloc.models.tricyclist import N_STEPS, P0, Tricyclist
from gmfloc.runtime import tune_allocator


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--filters", default="gmf,pf,pgm-ds,pgm-du")
    ap.add_argument("--particles", type=int, default=7000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--dbscan-method", default="auto", choices=["auto", "grid", "sklearn"])
    ap.add_argument("--no-tune-allocator", action="store_true")
    args = ap.parse_args()
    if not args.no_tune_allocator:
        tune_allocator()
    model = Tricyclist()
    rng = np.random.default_rng(args.seed)
    truth, zs = model.simulate(rng)
    m0 = model.initial_mean(rng)
    for name in args.filters.split(","):
        opts = {"dbscan_method": args.dbscan_method} if name.startswith("pgm") else {}
        if name == "pf":
            opts["ess_threshold"] = 5 / 7
        f = gmfloc.make_filter(name, model, n_particles=args.particles,
                               rng=np.random.default_rng(1000 + args.seed), **opts)
        f.initialize(m0, P0)
        t0 = time.perf_counter()
        for k in range(1, N_STEPS + 1):
            f.predict(k)
            f.update(k, zs[k])
            f.estimate()
        dt = time.perf_counter() - t0
        err = np.linalg.norm(f.estimate()[0][:2] - truth[-1, :2])
        print(f"{name:7s} N={args.particles} time/run {dt:6.2f} s  terminal error {err:.2f} m")


if __name__ == "__main__":
    main()
