"""The filter registry: names, validation and option parsing.

Every filter declares its options once, as a frozen dataclass derived from
:class:`~gmfloc.filters.options.FilterOptions` (``GMFOptions``, ``PFOptions``, …,
next to the filter; see :mod:`gmfloc.filters.options`). Everything else is derived
from that declaration:

- :func:`filter_options` — ``{option: default}`` of a filter;
- :func:`validate_options` — the checked option object, or an :class:`OptionError`
  naming the unknown option or the bad value (also what :func:`make_filter` and the
  filter classes do);
- :func:`parse_option` / :func:`parse_options` — ``"FILTER.KEY=VALUE"`` strings
  (the CLI's ``--option``), the value typed by the declaration;
- :func:`resolve_options` / :func:`check_setup` — an application's per-filter
  presets updated by a user's overrides, checked (and, with :func:`check_setup`,
  every filter built once on the model) before anything runs;
- :func:`options_table` — the markdown table of every filter's options (the
  "Options" section of ``docs/filters.md``).

Deterministic filters (EKF, UKF: ``Filter.stochastic`` false) accept any
``n_particles`` and ``rng`` and ignore them (``N = 1``, no generator), so a caller
builds every filter the same way; :func:`is_deterministic` says which they are.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, TypeVar

import numpy as np

from gmfloc.errors import GmflocError, OptionError, check_positive_int
from gmfloc.filters.base import Filter
from gmfloc.filters.options import (
    FilterOptions,
    check_value,
    describe_kinds,
    field_kinds,
    show_value,
)
from gmfloc.models.protocol import Model

__all__ = [
    "FILTERS",
    "available_filters",
    "check_setup",
    "filter_options",
    "is_deterministic",
    "make_filter",
    "options_table",
    "options_type",
    "parse_option",
    "parse_options",
    "register",
    "resolve_options",
    "validate_options",
]

# --- the registry ----------------------------------------------------------------------
FILTERS: dict[str, type[Filter]] = {}

F = TypeVar("F", bound=type[Filter])


def register(name: str) -> Callable[[F], F]:
    """Class decorator: make a filter available to :func:`make_filter` under ``name``.

    The class's own ``Options`` (a :class:`FilterOptions` subclass, empty for a
    filter without options) is its option declaration.
    """

    def deco(cls: F) -> F:
        opts = cls.__dict__.get("Options")
        if not (isinstance(opts, type) and issubclass(opts, FilterOptions)) or (
            opts is FilterOptions
        ):
            raise TypeError(f"{cls.__name__}.Options: expected a FilterOptions subclass")
        if opts.filter_name and opts.filter_name != name:
            raise TypeError(f"{opts.__name__} already declares filter {opts.filter_name!r}")
        opts.filter_name = name
        cls.name = name
        opts()  # the defaults must pass their own declaration
        FILTERS[name] = cls
        return cls

    return deco


def available_filters() -> list[str]:
    """Names accepted by :func:`make_filter`."""
    return sorted(FILTERS)


def _lookup(name: str) -> type[Filter]:
    try:
        return FILTERS[name]
    except (KeyError, TypeError):
        raise OptionError(
            f"name: unknown filter {name!r}; expected one of {available_filters()}"
        ) from None


def options_type(name: str) -> type[FilterOptions]:
    """The option declaration (a :class:`FilterOptions` dataclass) of filter ``name``."""
    return _lookup(name).Options


def filter_options(name: str) -> dict[str, Any]:
    """The options of filter ``name`` with their defaults."""
    return {f.name: f.default for f in dataclasses.fields(options_type(name))}


def validate_options(name: str, options: Mapping[str, Any]) -> FilterOptions:
    """``options`` of filter ``name`` checked against its declaration; an unknown
    filter, an unknown option or a bad value is an :class:`OptionError` naming it."""
    return options_type(name).from_mapping(options)


def is_deterministic(name: str) -> bool:
    """Whether filter ``name`` draws no random numbers (EKF, UKF): it then runs with
    ``N = 1`` and no generator whatever :func:`make_filter` is given."""
    return not _lookup(name).stochastic


def make_filter(
    name: str,
    model: Model,
    n_particles: int = 1000,
    rng: np.random.Generator | int | None = None,
    **options: Any,
) -> Filter:
    """Build the filter registered as ``name`` (see :func:`available_filters`).

    ``options`` are the filter's options (see :func:`filter_options`); an unknown one
    or a bad value is an :class:`OptionError` naming it. A stochastic filter needs
    ``n_particles >= 2`` and ``rng`` (a generator or an int seed); a deterministic
    one (:func:`is_deterministic`) accepts any positive ``n_particles`` and any
    ``rng``, and ignores both.
    """
    return _lookup(name)(model, n_particles=n_particles, rng=rng, **options)


def resolve_options(
    filters: Sequence[str],
    overrides: Mapping[str, Mapping[str, Any]] | None,
    defaults: Mapping[str, Mapping[str, Any]],
) -> dict[str, dict[str, Any]]:
    """The options each filter runs with: ``defaults`` (an application's presets)
    updated by ``overrides``, the values returned as given.

    Raises :class:`GmflocError` for an unknown filter, an override for a filter not in
    ``filters``, or an option the filter does not have or a bad value
    (:func:`validate_options`; the message starts with ``option:``).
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


def check_setup(
    filters: Sequence[str],
    n_particles: int,
    options: Mapping[str, Mapping[str, Any]] | None,
    defaults: Mapping[str, Mapping[str, Any]],
    model: Model,
) -> dict[str, dict[str, Any]]:
    """Check everything a run of ``filters`` needs without running it; return the
    resolved options (:func:`resolve_options`).

    Also refuses no or duplicate filter names and a particle count below what a
    filter needs, and builds each filter once on ``model`` (no initialisation), so
    that whatever fails at construction fails here, not in every run.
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


# --- FILTER.KEY=VALUE --------------------------------------------------------------------
def parse_option(spec: str, default_filter: str | None = None) -> tuple[str, str, Any]:
    """``"gmf.mi_bound=project"`` → ``("gmf", "mi_bound", "project")``.

    ``VALUE`` is parsed as JSON when it is valid JSON (numbers, ``true``, ``false``,
    ``null``, …), else taken as the string; where the option's declaration allows it,
    the strings ``True``/``False`` (any case) are the booleans and ``None`` is
    ``None``. A bare ``KEY=VALUE`` is for ``default_filter`` (an error without one).
    The filter and option must exist and the value must pass the declaration;
    otherwise an :class:`OptionError` that names the spec. The value is returned as
    parsed (not normalised: ``1`` stays an ``int``).
    """
    if not isinstance(spec, str):
        raise OptionError(f"option: expected a FILTER.KEY=VALUE string, got {spec!r}")
    lhs, eq, text = spec.partition("=")
    if "." in lhs:
        name, _, key = lhs.partition(".")
    else:
        name, key = default_filter or "", lhs
    name, key = name.strip(), key.strip()
    if not eq or not name or not key:
        form = "FILTER.KEY=VALUE" + (" or KEY=VALUE" if default_filter else "")
        raise OptionError(f"option {spec!r}: expected {form}")
    cls = options_type(name)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    if key not in fields:
        valid = sorted(fields)
        have = f"valid: {valid}" if valid else f"{name} has no options"
        raise OptionError(f"option {spec!r}: {name} has no option {key!r}; {have}")
    kinds = field_kinds(cls, key)
    try:
        value: Any = json.loads(text)
    except ValueError:
        value = text
        allowed = {v for k in kinds if isinstance(k, tuple) for v in k}
        word = text.strip()
        if word not in allowed:
            if bool in kinds and word.lower() in ("true", "false"):
                value = word.lower() == "true"
            elif None in kinds and word == "None":
                value = None
    check_value(f"option {spec!r}: {name}.{key}", value, kinds, fields[key].metadata["within"])
    return name, key, value


def parse_options(
    items: Iterable[str], default_filter: str | None = None
) -> dict[str, dict[str, Any]]:
    """``["gmf.mi_bound=project", "pf.ess_threshold=0.5"]`` →
    ``{"gmf": {"mi_bound": "project"}, "pf": {"ess_threshold": 0.5}}``
    (each item by :func:`parse_option`; a later item overrides an earlier one)."""
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        name, key, value = parse_option(item, default_filter)
        out.setdefault(name, {})[key] = value
    return out


# --- documentation -----------------------------------------------------------------------
def options_table() -> str:
    """The markdown table of every registered filter's options: filter, option,
    default, allowed values and meaning (``docs/filters.md``, "Options")."""

    def cell(text: str) -> str:
        return text.replace("|", "\\|")

    rows = ["| filter | option | default | allowed | meaning |", "|---|---|---|---|---|"]
    for name in available_filters():
        cls = options_type(name)
        fields = dataclasses.fields(cls)
        if not fields:
            rows.append(f"| `{name}` | — | | | no options |")
        for f in fields:
            allowed = f.metadata.get("allowed") or describe_kinds(
                field_kinds(cls, f.name), f.metadata.get("within"))
            rows.append(f"| `{name}` | `{f.name}` | `{show_value(f.default)}` | {cell(allowed)} "
                        f"| {cell(f.metadata.get('doc', ''))} |")
    return "\n".join(rows) + "\n"
