"""DBSCAN ``auto`` against scikit-learn over the spread σ of Gaussian clouds.

    PYTHONPATH=src python scripts/dbscan_sweep.py [--quick]

Per case (2-D: N = 100, 300 and 3000, eps = 1, min_pts = 4, the radio PGM filters' clouds; 7-D:
N = 7000 / 3000, eps = 5, min_pts = 8, the tricyclist's, axes scaled as its state) and σ:
the variant ``auto`` chooses (:func:`gmfloc.numerics.dbscan.choose_method`), the best of
two wall times of ``auto`` (choice included) and of scikit-learn's, and their ratio.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from gmfloc.numerics.dbscan import choose_method, dbscan

SCALE_7D = np.array([1, 1, 0.3, 0.5, 0.5, 0.05, 0.05]) * 4


def best(f, reps: int = 2) -> float:
    out = np.inf
    for _ in range(reps):
        t0 = time.perf_counter()
        f()
        out = min(out, time.perf_counter() - t0)
    return out


def main() -> None:
    quick = "--quick" in sys.argv
    cases = [(2, 100, 1.0, 4, [0.2, 1, 4]),  # small clouds: the fixed per-call costs
             (2, 300, 1.0, 4, [0.2, 1, 4]),
             (2, 3000, 1.0, 4, [0.5, 1, 2, 4, 8, 16]),
             (7, 3000, 5.0, 8, [0.5, 1, 2, 3]),
             (7, 7000, 5.0, 8, [0.5, 0.75, 1, 1.5, 2, 3, 4])]
    if quick:
        cases = [(*c[:4], [c[4][0], c[4][-1]]) for c in cases[:2]]
    print("| d | N | σ | auto picks | auto (ms) | scikit-learn (ms) | auto / sklearn |")
    print("|---|---|---|---|---:|---:|---:|")
    for d, N, eps, mp, sigmas in cases:
        rng = np.random.default_rng(1)
        for s in sigmas:
            x = rng.normal(0.0, s, (N, d)) * (SCALE_7D if d == 7 else 1.0)
            pick = choose_method(x, eps)
            t_auto = best(lambda x=x, e=eps, m=mp: dbscan(x, e, m, "auto"))
            t_sk = best(lambda x=x, e=eps, m=mp: dbscan(x, e, m, "sklearn"))
            print(f"| {d} | {N} | {s:g} | {pick} | {1e3 * t_auto:.0f} | {1e3 * t_sk:.0f} "
                  f"| {t_auto / t_sk:.2f} |", flush=True)


if __name__ == "__main__":
    main()
