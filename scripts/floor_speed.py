"""The GMF step on the radio model with the 2×2 eigenvalue floor in closed form and by
LAPACK's eigen-decomposition, same process.

Run: ``PYTHONPATH=src python scripts/floor_speed.py [REPEATS]`` (default 5).
The MI bound's ``h² Ĉ`` (paper eq. 8) is floored every step
(:func:`gmfloc.numerics.gaussian.floor_eigenvalues`); for the radio model's 2×2 it is a
closed form (:func:`gmfloc.numerics.gaussian._floor_2x2`), the general path
``_floor_by_eigh`` the reference. For each repetition the ``gmfloc bench speed`` radio
sequence and options (:mod:`gmfloc.studies.speed`) are run with each floor, interleaved,
for the full GMF (N = 3000) and the reduced one (``reduce = 50``), and the median and mean
predict + update times of the measured steps (median over the repetitions) are printed.
"""

from __future__ import annotations

import sys

import numpy as np

from gmfloc.numerics import gaussian, kernels
from gmfloc.studies import speed


def main(repeats: int = 5) -> None:
    kernels.warm_up()
    seq = speed._sequence("radio", 220, 1)
    opts = speed._options("radio", "gmf")
    closed = gaussian._floor_2x2
    rows: dict[tuple[str, str], list[tuple[float, float]]] = {}
    try:
        for _ in range(repeats):
            for label, K in (("full", None), ("reduce=50", 50)):
                for floor in ("closed form", "eigh"):
                    gaussian._floor_2x2 = closed if floor == "closed form" else (
                        gaussian._floor_by_eigh)
                    filt = speed._make("gmf", seq, 3000, 1, {**opts, "reduce": K} if K else opts)
                    t = speed._time_filter(filt, seq, 20, 200)
                    rows.setdefault((label, floor), []).append((float(np.median(t)),
                                                               float(np.mean(t))))
    finally:
        gaussian._floor_2x2 = closed
    print("| GMF (radio, N = 3000) | floor | median ms | mean ms |")
    print("|---|---|---:|---:|")
    for (label, floor), v in rows.items():
        med, mean = np.median(np.array(v), axis=0) * 1e3
        print(f"| {label} | {floor} | {med:.3f} | {mean:.3f} |")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:2]))
