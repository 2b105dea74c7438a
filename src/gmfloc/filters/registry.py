"""The filter registry: names, option declarations, validation and option parsing.

Every filter declares its options once, as a frozen dataclass derived from
:class:`FilterOptions` (``GMFOptions``, ``PFOptions``, …, next to the filter).
A field's annotation is its type (``bool``, ``int``, ``float``, a
``typing.Literal`` of the allowed strings, optionally ``| None``), its default
the option's default, and :func:`option` adds a one-line description and, for
numbers, the allowed :class:`Range`. The dataclass validates itself in
``__post_init__``; everything else is derived from it:

- :func:`filter_options` — ``{option: default}`` of a filter;
- :func:`validate_options` — the checked option object, or an :class:`OptionError`
  naming the unknown option or the bad value (also what :func:`make_filter` and the
  filter classes do);
- :func:`parse_option` / :func:`parse_options` — ``"FILTER.KEY=VALUE"`` strings
  (the CLI's ``--option``), the value typed by the declaration;
- :func:`options_table` — the markdown table of every filter's options (the
  "Options" section of ``docs/filters.md``).

Deterministic filters (EKF, UKF: ``Filter.stochastic`` false) accept any
``n_particles`` and ``rng`` and ignore them (``N = 1``, no generator), so a caller
builds every filter the same way; :func:`is_deterministic` says which they are.
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Literal, Self, TypeAlias, TypeVar

import numpy as np

from gmfloc.errors import OptionError
from gmfloc.filters.base import Filter
from gmfloc.models.protocol import Model

__all__ = [
    "FILTERS",
    "FilterOptions",
    "Range",
    "Scheme",
    "available_filters",
    "filter_options",
    "is_deterministic",
    "make_filter",
    "option",
    "options_table",
    "options_type",
    "parse_option",
    "parse_options",
    "register",
    "validate_options",
]

#: the resampling schemes of :mod:`gmfloc.numerics.resampling` as an option type (ruff's
#: RUF009 does not see through the alias: the ``scheme`` fields carry a ``noqa``)
Scheme: TypeAlias = Literal["systematic", "stratified", "residual", "multinomial"]


# --- declarations ------------------------------------------------------------------
@dataclass(frozen=True)
class Range:
    """The numbers a numeric option allows: ``lo`` / ``hi`` bounds (``None``: none),
    open or closed, and optionally finite only. NaN is never allowed."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    finite: bool = False

    def __contains__(self, v: float) -> bool:
        if math.isnan(v) or (self.finite and not math.isfinite(v)):
            return False
        if self.lo is not None and not (v > self.lo if self.lo_open else v >= self.lo):
            return False
        return self.hi is None or bool(v < self.hi if self.hi_open else v <= self.hi)

    def __str__(self) -> str:
        if self.lo is not None and self.hi is not None:
            text = (f"in {'(' if self.lo_open else '['}{self.lo:g}, "
                    f"{self.hi:g}{')' if self.hi_open else ']'}")
        elif self.lo is not None:
            text = f"{'>' if self.lo_open else '>='} {self.lo:g}"
        elif self.hi is not None:
            text = f"{'<' if self.hi_open else '<='} {self.hi:g}"
        else:
            return "finite" if self.finite else ""
        return text + (", finite" if self.finite else "")


def option(
    default: Any, doc: str, *, within: Range | None = None, allowed: str | None = None
) -> Any:
    """A field of a :class:`FilterOptions` declaration: its default, a one-line
    description (``doc``) and, for a number, the :class:`Range` it must lie in.
    ``allowed`` describes the values in words where :meth:`FilterOptions.check`
    decides them (the table shows it instead of the type)."""
    return dataclasses.field(default=default,
                             metadata={"doc": doc, "within": within, "allowed": allowed})


@dataclass(frozen=True)
class FilterOptions:
    """Base of the per-filter option declarations (a filter with no options uses it as is).

    Subclasses are frozen dataclasses whose fields are the options (see the module
    docstring); constructing one checks every value against its declaration and
    stores it normalised (``int`` → ``float`` for a number, NumPy scalars → Python),
    raising :class:`OptionError` naming ``FILTER.OPTION``. Override :meth:`check` for
    constraints that span several options.
    """

    #: the registered filter name (set by :func:`register`)
    filter_name: ClassVar[str] = ""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            kinds = _kinds(type(self), f.name)
            value = _check_value(self._label(f.name), getattr(self, f.name), kinds,
                                 f.metadata.get("within"))
            object.__setattr__(self, f.name, value)
        try:
            self.check()
        except OptionError:
            raise
        except ValueError as exc:
            raise OptionError(f"{self.filter_name or type(self).__name__}: {exc}") from None

    def check(self) -> None:
        """Constraints between options; raise ``ValueError`` naming them (none here)."""

    @classmethod
    def from_mapping(cls, options: Mapping[str, Any]) -> Self:
        """The declaration built from ``{option: value}``; an unknown name is an
        :class:`OptionError` that lists the valid ones."""
        valid = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(options) - set(valid))
        if unknown:
            who = cls.filter_name or cls.__name__
            have = f"valid: {valid}" if valid else f"{who} has no options"
            raise OptionError(f"{who}: unknown option(s) {unknown}; {have}")
        return cls(**dict(options))

    def as_dict(self) -> dict[str, Any]:
        """``{option: value}`` (the normalised values)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @classmethod
    def _label(cls, name: str) -> str:
        return f"{cls.filter_name}.{name}" if cls.filter_name else name


# --- the kinds of values an annotation allows ---------------------------------------
# a field's annotation as a tuple of alternatives: None (the value None), bool, int,
# float, or a tuple of allowed strings (a Literal)
_Kind = type | tuple[str, ...] | None
_KINDS: dict[tuple[type, str], tuple[_Kind, ...]] = {}


def _kinds(cls: type, name: str) -> tuple[_Kind, ...]:
    key = (cls, name)
    if key not in _KINDS:
        hint = typing.get_type_hints(cls)[name]
        parts = typing.get_args(hint) if typing.get_origin(hint) in (
            typing.Union, types.UnionType) else (hint,)
        kinds: list[_Kind] = []
        for p in parts:
            if p is type(None):
                kinds.append(None)
            elif p in (bool, int, float):
                kinds.append(p)
            elif typing.get_origin(p) is Literal and all(
                isinstance(a, str) for a in typing.get_args(p)
            ):
                kinds.append(tuple(typing.get_args(p)))
            else:
                raise TypeError(f"{cls.__name__}.{name}: unsupported option type {p!r}")
        _KINDS[key] = tuple(kinds)
    return _KINDS[key]


def _describe(kinds: tuple[_Kind, ...], within: Range | None) -> str:
    """What the kinds allow, in words (error messages and the options table)."""
    words = []
    rng = f" {within}" if within is not None and str(within) else ""
    for k in kinds:
        if isinstance(k, tuple):
            words.extend(_show(v) for v in k)
        elif k is bool:
            words.extend(["True", "False"])
        elif k is int:
            words.append(f"an integer{rng}")
        elif k is float:
            words.append(f"a number{rng}")
    if None in kinds:
        words.append("None")
    if len(words) == 1:
        return words[0]
    if all(isinstance(k, tuple) or k is bool or k is None for k in kinds):
        return "one of " + ", ".join(words)
    return ", ".join(words[:-1]) + " or " + words[-1]


def _show(v: Any) -> str:
    """A value as written in Python: strings in double quotes (as JSON has them)."""
    return json.dumps(v) if isinstance(v, str) else repr(v)


def _is_int(v: Any) -> bool:
    return isinstance(v, int | np.integer) and not isinstance(v, bool | np.bool_)


def _is_real(v: Any) -> bool:
    return isinstance(v, int | float | np.integer | np.floating) and not isinstance(
        v, bool | np.bool_)


def _check_value(label: str, value: Any, kinds: tuple[_Kind, ...], within: Range | None) -> Any:
    """``value`` normalised if one of ``kinds`` (within ``within``) allows it, else an
    :class:`OptionError` ``"LABEL: expected …, got …"``."""
    for k in kinds:
        if k is None and value is None:
            return None
        if isinstance(k, tuple) and isinstance(value, str) and value in k:
            return str(value)
        if k is bool and isinstance(value, bool | np.bool_):
            return bool(value)
        if (k is int and _is_int(value)) or (k is float and _is_real(value)):
            v = k(value)
            if within is None or float(v) in within:
                return v
    raise OptionError(f"{label}: expected {_describe(kinds, within)}, got {value!r}")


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
    kinds = _kinds(cls, key)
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
    _check_value(f"option {spec!r}: {name}.{key}", value, kinds, fields[key].metadata["within"])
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
            allowed = f.metadata.get("allowed") or _describe(
                _kinds(cls, f.name), f.metadata.get("within"))
            rows.append(f"| `{name}` | `{f.name}` | `{_show(f.default)}` | {cell(allowed)} "
                        f"| {cell(f.metadata.get('doc', ''))} |")
    return "\n".join(rows) + "\n"
