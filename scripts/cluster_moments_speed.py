"""The PGM filters' cluster statistics: the compiled pass against the NumPy reference.

Run: ``PYTHONPATH=src python scripts/cluster_moments_speed.py``. For N = 3000 rows of
d = 3 and 4 columns, labels drawn uniformly from −1 … C−1 (C = 1, 3, 10, 50), the mean time
of 300 calls of :func:`gmfloc.numerics.kernels.cluster_moments` and of the NumPy reference
:func:`gmfloc.numerics.gaussian._cluster_moments_numpy`, in the same process.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from gmfloc.numerics import kernels
from gmfloc.numerics.gaussian import _cluster_moments_numpy


def _mean_ms(fn, *args, repeats: int = 300) -> float:
    fn(*args)
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn(*args)
    return (time.perf_counter() - t0) / repeats * 1e3


def main() -> None:
    if not kernels.ENABLED:
        sys.exit("numba is not installed (pip install gmfloc[fast]): nothing to compare")
    rng = np.random.default_rng(0)
    print("d   C   numpy ms  compiled ms")
    for d in (3, 4):
        for C in (1, 3, 10, 50):
            y, labels = rng.normal(size=(3000, d)), rng.integers(-1, C, 3000)
            ref = _mean_ms(_cluster_moments_numpy, y, labels, C)
            fast = _mean_ms(kernels.cluster_moments, y, labels, C)
            print(f"{d}  {C:2d}   {ref:8.3f}  {fast:11.3f}")


if __name__ == "__main__":
    main()
