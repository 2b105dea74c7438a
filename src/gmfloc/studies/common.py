"""What every Monte Carlo benchmark shares: options, validation, seeds, tables.

- :func:`resolve_options` — a benchmark's per-filter defaults updated by the
  user's overrides, every name and value checked by the filter registry
  (:func:`gmfloc.filters.validate_options`);
- :func:`validate_setup` — also builds each filter once on the benchmark's model,
  so that anything wrong fails before any run starts;
- :func:`data_seed` / :func:`filter_seed` — the child seeds of one run: the data
  get ``spawn_key + (0,)``, filter ``name`` gets ``spawn_key + (1, crc32(name))``,
  so a filter's draws do not depend on which other filters run;
- :func:`markdown_table` — an aligned markdown table (first column left-aligned).
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from gmfloc.errors import GmflocError, OptionError
from gmfloc.files import finite_or_none, floats
from gmfloc.filters.registry import (
    available_filters,
    is_deterministic,
    make_filter,
    validate_options,
)
from gmfloc.models.protocol import Model

__all__ = [
    "check_positive_int",
    "data_seed",
    "filter_seed",
    "finite_or_none",
    "floats",
    "markdown_table",
    "resolve_options",
    "validate_setup",
]


def check_positive_int(name: str, value: Any) -> int:
    """``value`` as an int if it is a positive integer, else a :class:`GmflocError`."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise GmflocError(f"{name}: expected a positive integer, got {value!r}")
    return int(value)


def resolve_options(
    filters: Sequence[str],
    overrides: Mapping[str, Mapping[str, Any]] | None,
    defaults: Mapping[str, Mapping[str, Any]],
) -> dict[str, dict[str, Any]]:
    """The options each filter runs with: ``defaults`` updated by ``overrides``.

    Raises :class:`GmflocError` for an unknown filter, an override for a filter
    not in ``filters``, or an option the filter does not have or a bad value
    (:func:`gmfloc.filters.validate_options`). The values are returned as given.
    """
    filters = list(filters)
    known = available_filters()
    for name in filters:
        if name not in known:
            raise GmflocError(f"filters: unknown filter {name!r}; expected some of {known}")
    overrides = dict(overrides or {})
    for name in overrides:
        if name not in filters:
            raise GmflocError(
                f"option: filter {name!r} is not among the filters run ({','.join(filters)})"
            )
    out: dict[str, dict[str, Any]] = {}
    for name in filters:
        opts = {**defaults.get(name, {}), **dict(overrides.get(name, {}))}
        try:
            validate_options(name, opts)
        except OptionError as exc:
            raise GmflocError(f"option: {exc}") from None
        out[name] = opts
    return out


def validate_setup(
    filters: Sequence[str],
    n_particles: int,
    options: Mapping[str, Mapping[str, Any]] | None,
    defaults: Mapping[str, Mapping[str, Any]],
    model: Model,
) -> dict[str, dict[str, Any]]:
    """Check everything a run needs without running it; return the resolved options.

    Builds each filter once on ``model`` (no initialisation) so that whatever
    fails at construction fails here, not in every run.
    """
    filters = list(filters)
    if not filters:
        raise GmflocError("filters: expected at least one filter name")
    if len(set(filters)) != len(filters):
        raise GmflocError(f"filters: duplicate names in {filters}")
    n_particles = check_positive_int("particles", n_particles)
    resolved = resolve_options(filters, options, defaults)
    for name in filters:
        if not is_deterministic(name) and n_particles < 2:
            raise GmflocError(f"particles: {name} needs at least 2 particles, got {n_particles}")
        try:
            make_filter(name, model, n_particles=n_particles, rng=np.random.default_rng(0),
                        **resolved[name])
        except (TypeError, ValueError) as exc:
            msg = " ".join(str(exc).split())
            raise GmflocError(f"option: filter {name!r} rejects its options: {msg}") from None
    return resolved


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
