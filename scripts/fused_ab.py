"""The compiled radio kernels of an older ``fused.py`` against the current ones, same process.

    git show COMMIT:src/gmfloc/filters/fused.py > /tmp/fused_old.py
    PYTHONPATH=src python scripts/fused_ab.py /tmp/fused_old.py

Captures the arguments of the GMF's measurement update and of the particle filter's
likelihood (:func:`gmfloc.filters.fused.radio_update`, N = 3000) on the ``gmfloc bench
speed`` radio sequence, checks that both versions give the same numbers to the bit, and
prints their median times over 40 interleaved rounds of 10 calls.
"""

from __future__ import annotations

import importlib.util
import sys
import time

import numpy as np

from gmfloc.filters import fused
from gmfloc.numerics import kernels
from gmfloc.radio.localize import DEFAULT_OPTIONS
from gmfloc.studies.speed import _make, _sequence, _time_filter


def main(old_path: str) -> None:
    kernels.warm_up()  # before the old module registers its own warm-up
    spec = importlib.util.spec_from_file_location("fused_old", old_path)
    old = importlib.util.module_from_spec(spec)
    sys.modules["fused_old"] = old  # numba's cache finds the module by name
    spec.loader.exec_module(old)
    ns = fused._compiled()
    f_new, f_old = ns.radio_update, old._compiled().radio_update
    seen = []

    def capture(*a):
        seen.append(tuple(x.copy() if isinstance(x, np.ndarray) else x for x in a))
        return f_new(*a)

    ns.radio_update = capture
    try:
        seq = _sequence("radio", 40, 1)
        for name in ("gmf", "pf"):
            filt = _make(name, seq, 3000, 1, dict(DEFAULT_OPTIONS.get(name, {})))
            _time_filter(filt, seq, 20, 10)
    finally:
        ns.radio_update = f_new
    cases = (("GMF update", next(a for a in seen if a[-1])),  # do_update
             ("PF likelihood", next(a for a in seen if not a[-1])))
    print("| kernel (radio, N = 3000) | old µs | new µs | speed-up |")
    print("|---|---:|---:|---:|")
    for label, a in cases:
        r_old, r_new = f_old(*a), f_new(*a)
        if not all(np.array_equal(x, y) for x, y in zip(r_old[:4], r_new[:4], strict=True)):
            sys.exit(f"{label}: the two versions differ")
        times: dict[str, list[float]] = {"old": [], "new": []}
        for _ in range(40):
            for key, f in (("old", f_old), ("new", f_new)):
                t0 = time.perf_counter()
                for _ in range(10):
                    f(*a)
                times[key].append((time.perf_counter() - t0) / 10)
        o, n = (1e6 * float(np.median(times[k])) for k in ("old", "new"))
        print(f"| {label} | {o:.0f} | {n:.0f} | {o / n:.2f}× |")


if __name__ == "__main__":
    main(sys.argv[1])
