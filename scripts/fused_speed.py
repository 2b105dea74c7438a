"""The GMF step on the radio model with and without the compiled radio update, same process.

Run: ``PYTHONPATH=src python scripts/fused_speed.py [N] [REPEATS]`` (default 3000, 3).
For each repetition, the ``gmfloc bench speed`` radio sequence and options
(:mod:`gmfloc.studies.speed`) are run twice, interleaved — once with
:func:`gmfloc.filters.fused.radio_update` (the default) and once with the generic update
(the fused pass switched off) — and the median predict + update time of the measured steps
is printed, with the ratio and the memory floor (``× floor``, machine-independent).
"""

from __future__ import annotations

import sys

import numpy as np

from gmfloc.filters import fused, gmf
from gmfloc.numerics import kernels
from gmfloc.studies import speed


def main(N: int = 3000, repeats: int = 3) -> None:
    if not kernels.ENABLED:
        sys.exit("numba is not installed (pip install gmfloc[fast]): nothing to compare")
    kernels.warm_up()
    seq = speed._sequence("radio", 80, 1)
    opts = speed._options("radio", "gmf")
    times: dict[str, list[float]] = {"fused": [], "generic": []}
    try:
        for _ in range(repeats):
            for name in times:
                gmf.radio_update = fused.radio_update if name == "fused" else (
                    lambda *args: None)
                filt = speed._make("gmf", seq, N, 1, opts)
                times[name].append(float(np.median(speed._time_filter(filt, seq, 10, 60))))
    finally:
        gmf.radio_update = fused.radio_update
    floor = speed.floor_time(N, 2)
    for name, t in times.items():
        ms = " / ".join(f"{1e3 * v:.3f}" for v in t)
        print(f"GMF radio N={N} {name:8s}: {ms} ms ({np.median(t) / floor:.0f} × floor)")
    print(f"generic / fused: {np.median(times['generic']) / np.median(times['fused']):.2f}")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))
