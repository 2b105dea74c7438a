"""Process-level tuning for the processes gmfloc's commands own.

The filters work on arrays of a few MB (``(N, n, n)`` covariances) and make
several temporaries per step. glibc's ``malloc`` serves each allocation above
its *mmap threshold* with a fresh ``mmap`` and returns it on ``free``, so every
temporary pays hundreds of page faults when first written. Raising the mmap
and trim thresholds lets the heap keep and reuse that memory: on one
tricyclist run at N = 7000 the GMF run time drops from 5.7 s to 4.1 s
(``python scripts/tricyclist_timing.py --filters gmf [--no-tune-allocator]``).
The benchmark commands and Monte Carlo
workers call :func:`tune_allocator`; library users may call it too. It is a
no-op where glibc's ``mallopt`` is not available.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools

__all__ = ["tune_allocator"]

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3


@functools.cache
def tune_allocator(mmap_threshold: int = 256 * 2**20, trim_threshold: int = 1024 * 2**20) -> bool:
    """Raise glibc's mmap/trim thresholds for this process; ``True`` if applied."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    ok_mmap = mallopt(_M_MMAP_THRESHOLD, int(mmap_threshold)) == 1
    ok_trim = mallopt(_M_TRIM_THRESHOLD, int(trim_threshold)) == 1
    return ok_mmap and ok_trim
