"""What every Monte Carlo study shares: seeds and tables.

(Options and their checks are the filter registry's:
:func:`gmfloc.filters.resolve_options`, :func:`gmfloc.filters.check_setup`.)

- :func:`data_seed` / :func:`filter_seed` — the child seeds of one run: the data
  get ``spawn_key + (0,)``, filter ``name`` gets ``spawn_key + (1, crc32(name))``,
  so a filter's draws do not depend on which other filters run;
- :func:`markdown_table` — an aligned markdown table (first column left-aligned).
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence

import numpy as np

__all__ = ["data_seed", "filter_seed", "markdown_table"]


def filter_seed(seed_seq: np.random.SeedSequence, name: str) -> np.random.SeedSequence:
    """The seed of filter ``name`` within a run: ``spawn_key + (1, crc32(name))``."""
    key = (*seed_seq.spawn_key, 1, zlib.crc32(name.encode()))
    return np.random.SeedSequence(seed_seq.entropy, spawn_key=key)


def data_seed(seed_seq: np.random.SeedSequence) -> np.random.SeedSequence:
    """The seed of a run's simulated data: ``spawn_key + (0,)``."""
    return np.random.SeedSequence(seed_seq.entropy, spawn_key=(*seed_seq.spawn_key, 0))


def markdown_table(rows: Sequence[Sequence[str]]) -> str:
    """``rows[0]`` is the header; the first column is left-aligned, the rest right."""
    ncol = len(rows[0])
    widths = [max(len(r[j]) for r in rows) for j in range(ncol)]

    def line(cells: Sequence[str]) -> str:
        parts = [
            c.ljust(w) if j == 0 else c.rjust(w)
            for j, (c, w) in enumerate(zip(cells, widths, strict=True))
        ]
        return "| " + " | ".join(parts) + " |"

    sep = "|" + "|".join(
        ("-" * (w + 2)) if j == 0 else ("-" * (w + 1) + ":") for j, w in enumerate(widths)
    ) + "|"
    return "\n".join([line(rows[0]), sep, *(line(r) for r in rows[1:])])
