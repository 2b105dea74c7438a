"""Filter options, declared once: :class:`FilterOptions` and :func:`option`.

Every filter declares its options as one frozen dataclass derived from
:class:`FilterOptions` (``GMFOptions``, ``PFOptions``, …, next to the filter). A
field's annotation is its type (``bool``, ``int``, ``float``, a ``typing.Literal``
of the allowed strings, optionally ``| None``), its default the option's default,
and :func:`option` adds a one-line description and, for numbers, the allowed
:class:`Range`. The dataclass validates itself in ``__post_init__``
(:func:`check_value` per field, then the declaration's own :meth:`~FilterOptions.check`
for rules that tie several options together); the registry
(:mod:`gmfloc.filters.registry`) derives everything else from it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Literal, TypeAlias

import numpy as np

from gmfloc.errors import OptionError

if TYPE_CHECKING:  # typing.Self is Python 3.11+; annotations only (postponed)
    from typing import Self

__all__ = [
    "FilterOptions",
    "Kind",
    "Range",
    "Scheme",
    "check_value",
    "describe_kinds",
    "field_kinds",
    "option",
    "show_value",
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
            kinds = field_kinds(type(self), f.name)
            value = check_value(self._label(f.name), getattr(self, f.name), kinds,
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
Kind = type | tuple[str, ...] | None
KIND_CACHE: dict[tuple[type, str], tuple[Kind, ...]] = {}


def field_kinds(cls: type, name: str) -> tuple[Kind, ...]:
    key = (cls, name)
    if key not in KIND_CACHE:
        hint = typing.get_type_hints(cls)[name]
        parts = typing.get_args(hint) if typing.get_origin(hint) in (
            typing.Union, types.UnionType) else (hint,)
        kinds: list[Kind] = []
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
        KIND_CACHE[key] = tuple(kinds)
    return KIND_CACHE[key]


def describe_kinds(kinds: tuple[Kind, ...], within: Range | None) -> str:
    """What the kinds allow, in words (error messages and the options table)."""
    words = []
    rng = f" {within}" if within is not None and str(within) else ""
    for k in kinds:
        if isinstance(k, tuple):
            words.extend(show_value(v) for v in k)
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


def show_value(v: Any) -> str:
    """A value as written in Python: strings in double quotes (as JSON has them)."""
    return json.dumps(v) if isinstance(v, str) else repr(v)


def is_int(v: Any) -> bool:
    return isinstance(v, int | np.integer) and not isinstance(v, bool | np.bool_)


def is_real(v: Any) -> bool:
    return isinstance(v, int | float | np.integer | np.floating) and not isinstance(
        v, bool | np.bool_)


def check_value(label: str, value: Any, kinds: tuple[Kind, ...], within: Range | None) -> Any:
    """``value`` normalised if one of ``kinds`` (within ``within``) allows it, else an
    :class:`OptionError` ``"LABEL: expected …, got …"``."""
    for k in kinds:
        if k is None and value is None:
            return None
        if isinstance(k, tuple) and isinstance(value, str) and value in k:
            return str(value)
        if k is bool and isinstance(value, bool | np.bool_):
            return bool(value)
        if (k is int and is_int(value)) or (k is float and is_real(value)):
            v = k(value)
            if within is None or float(v) in within:
                return v
    raise OptionError(f"{label}: expected {describe_kinds(kinds, within)}, got {value!r}")
