"""DBSCAN ``auto`` against scikit-learn over the spread σ of Gaussian clouds.

    PYTHONPATH=src python scripts/dbscan_sweep.py [--quick] [--fit]

Per case (2-D: N = 30, 300 and 3000, eps = 1, min_pts = 4, the radio PGM filters' clouds;
3-D: the same with an offset axis of 0.4 σ, the offset-estimating radio filters'; 7-D:
N = 3000 / 7000, eps = 5, min_pts = 8, the tricyclist's, axes scaled as its state) and σ:
the variant ``auto`` runs first (the cost model and its prior margins,
:func:`gmfloc.numerics.dbscan.choose_method`) and after :data:`REPEATS` calls (the measured
costs of :class:`gmfloc.numerics.dbscan.CostMeter`, as a filter calling it every step sees),
the wall time of that first call and the median of the repeated ones (choice included), the
median of scikit-learn's (called between them, every other call, so that the machine's
drift hits both alike), and their ratios. ``--fit`` times the three variants on every
case and prints the least-squares constants of :data:`gmfloc.numerics.dbscan.COSTS`.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from scipy.optimize import nnls

from gmfloc.numerics import dbscan as D
from gmfloc.numerics import kernels

SCALE_7D = np.array([1, 1, 0.3, 0.5, 0.5, 0.05, 0.05]) * 4
REPEATS = 30
CASES = [(2, 30, 1.0, 4, [0.2, 1, 4]),  # small clouds: the fixed per-call costs
         (2, 300, 1.0, 4, [0.2, 1, 4]),
         (2, 3000, 1.0, 4, [0.25, 0.5, 1, 2, 4, 8, 16]),
         (3, 3000, 1.0, 4, [0.5, 1, 2, 4, 8]),
         (7, 3000, 5.0, 8, [0.5, 1, 2, 3]),
         (7, 7000, 5.0, 8, [0.5, 0.75, 1, 1.5, 2, 3, 4])]


def cloud(d: int, N: int, sigma: float) -> np.ndarray:
    x = np.random.default_rng(1).normal(0.0, sigma, (N, d))
    if d == 7:
        x *= SCALE_7D
    elif d == 3:
        x[:, 2] *= 0.4
    return x


def timed(f, *args, reps: int = 1) -> float:
    """The best of ``reps`` wall times of ``f(*args)`` (seconds)."""
    out = np.inf
    for _ in range(reps):
        t0 = time.perf_counter()
        f(*args)
        out = min(out, time.perf_counter() - t0)
    return out


def sweep(cases) -> None:
    print("| d | N | σ | auto picks (1st → later) | auto 1st (ms) | auto (ms) | scikit-learn (ms) "
          "| 1st / sklearn | auto / sklearn |")
    print("|---|---|---|---|---:|---:|---:|---:|---:|")
    worst = 0.0
    for d, N, eps, mp, sigmas in cases:
        for s in sigmas:
            x = cloud(d, N, s)
            D.METER.__init__()  # a fresh process's meter
            first_pick = D.choose_method(x, eps)
            t_first = timed(D.dbscan, x, eps, mp)
            reps = REPEATS if N * d <= 21_000 else REPEATS // 3
            times, sk = [], []
            for i in range(reps):  # interleaved: the machine's drift hits both alike
                times.append(timed(D.dbscan, x, eps, mp))
                if i % 2 == 0:
                    sk.append(timed(D.sklearn_dbscan, x, eps, mp))
            pick = D.choose_method(x, eps)
            t_sk = float(np.median(sk))
            t_auto = float(np.median(times))
            worst = max(worst, t_auto / t_sk)
            print(f"| {d} | {N} | {s:g} | {first_pick} → {pick} | {1e3 * t_first:.0f} "
                  f"| {1e3 * t_auto:.0f} | {1e3 * t_sk:.0f} | {t_first / t_sk:.2f} "
                  f"| {t_auto / t_sk:.2f} |", flush=True)
    print(f"\nworst auto / scikit-learn (median of the repeated calls): {worst:.2f}")


def fit(cases) -> None:
    feats = {"pairs": lambda r: [1, r["P"], r["d"] * r["P"], r["N"]],
             "sklearn": lambda r: [1, (1 + (r["d"] - 2) / 2.5) * r["P"], r["d"] / 2 * r["N"]],
             "grid": lambda r: [1, r["Q"], r["N"], r["C"]]}
    rows = []
    for d, N, eps, mp, sigmas in cases:
        for s in sigmas:
            x = cloud(d, N, s)
            P = D.expected_pairs(x, eps)
            C, Q = D.neighbouring_cells(x, eps)
            r = {"d": d, "N": N, "P": P, "C": C, "Q": Q}
            r["sklearn"] = timed(D.sklearn_dbscan, x, eps, mp, reps=2)
            if P <= D.MAX_PAIRS:
                r["pairs"] = timed(D.pairs_dbscan, x, eps, mp, reps=2)
            if Q < 3e5:  # the grid's Python loop takes tens of seconds beyond
                r["grid"] = timed(D.grid_dbscan, x, eps, mp)
            rows.append(r)
            print(d, N, s, {k: f"{1e3 * v:.1f} ms" for k, v in r.items()
                            if k in feats}, flush=True)
    for name, f in feats.items():
        A = np.array([np.array(f(r)) / r[name] for r in rows if name in r])
        c, _ = nnls(A, np.ones(len(A)))
        ratio = A @ c
        print(f"{name}: {np.array2string(c, precision=2)}; predicted / measured "
              f"{ratio.min():.2f} … {ratio.max():.2f} (median {np.median(ratio):.2f})")


def main() -> None:
    cases = CASES
    if "--quick" in sys.argv:
        cases = [(*c[:4], [c[4][0], c[4][-1]]) for c in cases[:2]]
    kernels.warm_up()
    (fit if "--fit" in sys.argv else sweep)(cases)


if __name__ == "__main__":
    main()
