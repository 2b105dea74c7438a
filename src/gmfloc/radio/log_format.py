"""The strict parts of the radio log format: numbers, robot ids, rows in chunks, side files.

:mod:`gmfloc.radio.logs` reads and writes logs with these; they are kept here so
that the format's rules are stated once:

- **Numbers** (:func:`parse_number`) are ASCII decimals, ``[+-]digits[.digits][e[+-]digits]``
  with optional spaces or tabs around — not what :func:`float` accepts
  (``3_0``, ``١٢``, ``infinity``). ``nan`` / ``inf`` are recognised to say "must be
  finite" (``nan`` is "no reading" for the SNR).
- **Columns**: ``t,robot,x,y,snr`` (:data:`COLUMNS`), or with the receiver's height
  ``t,robot,x,y,z,snr`` (:data:`COLUMNS_Z`; ``z`` in metres, in the frame the source
  height is measured in — a drone's altitude over the floor).
- **Sources** (optional): ``t,robot,source,x,y,snr`` (:data:`COLUMNS_SOURCE`) or
  ``t,robot,source,x,y,z,snr`` (:data:`COLUMNS_SOURCE_Z`): each row names the source
  (radio) it read; source ids follow the robot ids' rules. A log without the column is a
  log of one source per robot (the side file's ``assignment``).
- **Positions** must satisfy ``|x|, |y|, |z| <=`` :data:`MAX_ABS_POSITION_M` (the bound
  of :class:`gmfloc.radio.tracking.Tracker`); a source or prior mean too.
- **Robot ids** (:func:`check_robot_id`) are printable, at most
  :data:`MAX_ROBOT_ID_CHARS` characters, without surrounding whitespace, and do not
  begin with ``= + - @``: a spreadsheet would run such a cell as a formula, and the
  estimates CSV copies the ids (it escapes them too, see
  :func:`gmfloc.radio.logs.write_estimates`).
- **Rows** are parsed in chunks of :data:`CHUNK_ROWS` into NumPy columns
  (:func:`parse_rows`): memory is about 33 bytes a row plus one chunk, whatever
  the file's length; every row is checked as before (line numbers in messages,
  time never going backwards for one robot).
- **Side files** (:func:`check_meta`): ``sources``, ``assignment``, ``prior``
  (``{"mean": [x, y], "cov": 2×2 symmetric positive definite}``), ``dropped``
  (reason → count), ``priors`` (source id → a prior as ``prior``: one per source) and
  ``csv_sha256`` (the hash of the CSV the side file was written
  with) are checked; integers of more than :data:`MAX_INT_DIGITS` digits are refused.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gmfloc.errors import GmflocError

__all__ = [
    "CHUNK_ROWS",
    "COLUMNS",
    "COLUMNS_SOURCE",
    "COLUMNS_SOURCE_Z",
    "COLUMNS_Z",
    "HEADERS",
    "MAX_ABS_POSITION_M",
    "MAX_INT_DIGITS",
    "MAX_ROBOT_ID_CHARS",
    "Columns",
    "LogFormatError",
    "check_meta",
    "check_robot_id",
    "loads_json",
    "parse_number",
    "parse_rows",
]

#: the CSV header, in this order
COLUMNS = ("t", "robot", "x", "y", "snr")
#: the CSV header of a log with the receiver's height ``z`` (m)
COLUMNS_Z = ("t", "robot", "x", "y", "z", "snr")
#: the CSV header of a log naming the source each row read
COLUMNS_SOURCE = ("t", "robot", "source", "x", "y", "snr")
#: … with the receiver's height ``z`` (m)
COLUMNS_SOURCE_Z = ("t", "robot", "source", "x", "y", "z", "snr")
#: every header a log may have
HEADERS = (COLUMNS, COLUMNS_Z, COLUMNS_SOURCE, COLUMNS_SOURCE_Z)

#: ``|x|, |y|`` bound (m) of positions in a log, its sources and its prior (as the tracker)
MAX_ABS_POSITION_M = 1e7

#: longest robot id (characters)
MAX_ROBOT_ID_CHARS = 100

#: longest integer (digits) accepted in a side file
MAX_INT_DIGITS = 100

#: rows parsed at a time
CHUNK_ROWS = 1 << 14

_NUMBER = re.compile(r"[ \t]*[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?[ \t]*")
_NONFINITE = re.compile(r"[ \t]*[+-]?(?:nan|inf|infinity)[ \t]*", re.IGNORECASE)
_NOT_NUMERIC = re.compile(r"[^0-9eE.+\- ,]")  # outside the fast path's alphabet (, joins)
_FORMULA = ("=", "+", "-", "@")


class LogFormatError(GmflocError):
    """A log or side file that cannot be read; the message names the file and line."""


class _RowError(Exception):
    """A bad row: its index in the chunk and the problem (the caller adds FILE:LINE)."""

    def __init__(self, index: int, problem: str) -> None:
        super().__init__(problem)
        self.index, self.problem = index, problem


def parse_number(text: str, name: str, allow_empty: bool = False) -> float:
    """``text`` as a finite float by the strict grammar (module docstring); for
    ``allow_empty``, ``""`` and ``nan`` are NaN. Raises ``ValueError("NAME is not a
    number: 'TEXT'")`` or ``ValueError("NAME must be finite, got 'TEXT'")``."""
    if _NUMBER.fullmatch(text):
        v = float(text)
        if math.isfinite(v):
            return v
        raise ValueError(f"{name} must be finite, got {_short(text.strip())}")
    stripped = text.strip(" \t")
    if allow_empty and stripped == "":
        return math.nan
    if _NONFINITE.fullmatch(text):
        if allow_empty and "nan" in stripped.lower():
            return math.nan
        raise ValueError(f"{name} must be finite, got {_short(stripped)}")
    raise ValueError(f"{name} is not a number: {_short(stripped)}")


def check_robot_id(robot: str) -> str:
    """``robot`` if it is a valid robot id (module docstring), else ``ValueError`` saying why."""
    if not robot:
        raise ValueError("empty robot id")
    if not robot.isprintable():
        raise ValueError(f"robot id {robot!r} contains control characters")
    if robot != robot.strip():
        raise ValueError(f"robot id {robot!r} has surrounding whitespace")
    if len(robot) > MAX_ROBOT_ID_CHARS:
        raise ValueError(f"robot id of {len(robot)} characters (at most {MAX_ROBOT_ID_CHARS})")
    if robot.startswith(_FORMULA):
        raise ValueError(f"robot id {robot!r} begins with {robot[0]!r} (a robot id may not "
                         "begin with = + - @, which spreadsheets run as formulas)")
    return robot


def _bounded(v: float, name: str) -> None:
    if abs(v) > MAX_ABS_POSITION_M:
        raise ValueError(f"{name} must be within ±{MAX_ABS_POSITION_M:g} m, got {v:g}")


@dataclass
class Columns:
    """What :func:`parse_rows` returns: per row ``t``, ``robot`` (code into ``ids``),
    ``xy``, ``snr`` (NaN = no reading), ``z`` (or ``None`` for a log without the
    column); ``last_line`` the file's last line number; ``source`` the source of each
    row (code into ``source_ids``) or ``None`` for a log without the column."""

    t: NDArray
    code: NDArray
    xy: NDArray
    snr: NDArray
    ids: list[str]
    last_line: int = 0
    z: NDArray | None = None
    source: NDArray | None = None
    source_ids: list[str] = field(default_factory=list)


@dataclass
class _State:
    ids: dict[str, int] = field(default_factory=dict)  # robot id -> code
    raw: dict[str, int] = field(default_factory=dict)  # raw (unstripped) cell -> code
    last_t: list[float] = field(default_factory=list)  # per code

    def code_of(self, cell: str) -> int:
        c = self.raw.get(cell)
        if c is None:
            r = cell.strip()
            if not r:
                raise ValueError("empty robot id")
            check_robot_id(r)
            c = self.ids.setdefault(r, len(self.ids))
            if c == len(self.last_t):
                self.last_t.append(-math.inf)
            self.raw[cell] = c
        return c


def _fast_floats(col: tuple[str, ...], empty_is_nan: bool) -> NDArray | None:
    """The column as floats when every cell is plainly a number (or empty, for the SNR);
    ``None`` when a cell needs :func:`parse_number` (which then decides)."""
    if _NOT_NUMERIC.search(",".join(col)):
        return None
    try:
        if empty_is_nan:
            return np.fromiter((float(v) if v else math.nan for v in col), float, len(col))
        return np.fromiter(map(float, col), float, len(col))
    except ValueError:
        return None


def _chunk_fast(
    rows: list[list[str]], st: _State, ncols: int = 5
) -> tuple[NDArray, ...] | None:
    """Columns of a chunk of clean rows, or ``None`` if any row needs the careful path
    (``ncols`` 6: with the ``z`` column, returned last)."""
    if set(map(len, rows)) != {ncols}:
        return None
    cols = list(zip(*rows, strict=True))
    tc, rc, xc, yc, sc = cols[0], cols[1], cols[2], cols[3], cols[-1]
    t, x, y = _fast_floats(tc, False), _fast_floats(xc, False), _fast_floats(yc, False)
    s = _fast_floats(sc, True)
    z = _fast_floats(cols[4], False) if ncols == 6 else np.zeros(0)
    if t is None or x is None or y is None or s is None or z is None:
        return None
    if not (np.all(np.isfinite(t)) and np.all(np.abs(x) <= MAX_ABS_POSITION_M)
            and np.all(np.abs(y) <= MAX_ABS_POSITION_M) and not np.any(np.isinf(s))
            and np.all(np.abs(z) <= MAX_ABS_POSITION_M)):
        return None  # NaN x/y/z fail the bound test too
    try:
        for cell in dict.fromkeys(rc):  # each distinct cell once, in order of appearance
            st.code_of(cell)
    except ValueError:
        return None
    code = np.fromiter(map(st.raw.__getitem__, rc), np.int64, len(rc))
    # time order per robot: each row against the previous row of its robot
    order = np.argsort(code, kind="stable")
    cs, ts = code[order], t[order]
    prev = np.empty_like(ts)
    prev[1:] = ts[:-1]
    first = np.ones(len(cs), dtype=bool)
    first[1:] = cs[1:] != cs[:-1]
    last_t = np.asarray(st.last_t)
    prev[first] = last_t[cs[first]]
    if np.any(ts < prev):
        return None
    last = np.ones(len(cs), dtype=bool)
    last[:-1] = first[1:]
    for c, v in zip(cs[last].tolist(), ts[last].tolist(), strict=True):
        st.last_t[c] = v
    return t, code, np.column_stack([x, y]), s, z


def _chunk_careful(rows: list[list[str]], st: _State, ncols: int = 5) -> tuple[NDArray, ...]:
    """Row by row, as the format's reference: the first bad row raises :class:`_RowError`."""
    names = COLUMNS if ncols == 5 else COLUMNS_Z
    t, code, xy, snr, zs = [], [], [], [], []
    for i, row in enumerate(rows):
        if not row or (len(row) == 1 and not row[0].strip()):
            continue  # blank line
        if len(row) != ncols:
            raise _RowError(i, f"expected {ncols} columns ({','.join(names)}), "
                               f"got {len(row)}")
        try:
            ti = parse_number(row[0], "t")
            c = st.code_of(row[1])
            x = parse_number(row[2], "x")
            y = parse_number(row[3], "y")
            _bounded(x, "x")
            _bounded(y, "y")
            if ncols == 6:
                zi = parse_number(row[4], "z")
                _bounded(zi, "z")
                zs.append(zi)
            s = parse_number(row[-1], "snr", allow_empty=True)
        except ValueError as exc:
            raise _RowError(i, str(exc)) from None
        if ti < st.last_t[c]:
            r = next(k for k, v in st.ids.items() if v == c)
            raise _RowError(i, f"time goes backwards for robot {r!r} ({ti} after {st.last_t[c]})")
        st.last_t[c] = ti
        t.append(ti)
        code.append(c)
        xy.append((x, y))
        snr.append(s)
    return (np.array(t, dtype=float), np.array(code, dtype=np.int64),
            np.array(xy, dtype=float).reshape(-1, 2), np.array(snr, dtype=float),
            np.array(zs, dtype=float))


def parse_rows(
    lines: Iterable[str], where: str, line_of: Callable[[int], int], first_line: int = 2,
    with_z: bool = False, with_source: bool = False,
) -> Columns:
    """Parse the data rows of a log (``lines``: the text after the header, as a file
    opened with ``newline=""`` yields it, starting on line ``first_line``) in chunks.

    ``where`` (the file name) and ``line_of(k)`` (the physical line on which data row
    ``k`` ends, counted from 0, blank rows included; called only to word an error, and
    only when rows span several lines) make the messages ``"FILE:LINE: problem"``.
    ``with_z``: the rows are ``t,robot,x,y,z,snr`` (:data:`COLUMNS_Z`). Raises
    :class:`LogFormatError`; ``UnicodeDecodeError`` from ``lines`` is passed on.
    """
    reader = csv.reader(lines)
    st = _State()
    sources = _State()  # source ids: the robot ids' rules; its last times unused
    src_parts: list[NDArray] = []
    parts: list[tuple[NDArray, ...]] = []
    done = 0  # rows (blank ones included) before this chunk
    while True:
        before = reader.line_num
        try:
            rows = list(itertools.islice(reader, CHUNK_ROWS))
        except csv.Error as exc:
            line = first_line - 1 + reader.line_num
            raise LogFormatError(f"{where}:{line}: malformed CSV: {exc}") from None
        if not rows:
            break
        one_line_each = reader.line_num - before == len(rows)
        try:
            # the fast path changes the robots' last times only when it succeeds
            ncols = 6 if with_z else 5
            if with_source:
                rows, codes = _split_source(rows, ncols, sources, with_z)
                src_parts.append(codes)
            got = _chunk_fast(rows, st, ncols) or _chunk_careful(rows, st, ncols)
        except _RowError as exc:
            line = (first_line + before + exc.index if one_line_each
                    else line_of(done + exc.index))
            raise LogFormatError(f"{where}:{line}: {exc.problem}") from None
        parts.append(got)
        done += len(rows)
    cols = Columns(
        t=_cat([p[0] for p in parts], float), code=_cat([p[1] for p in parts], np.int64),
        xy=_cat([p[2] for p in parts], float).reshape(-1, 2),
        snr=_cat([p[3] for p in parts], float), ids=list(st.ids),
        last_line=first_line - 1 + reader.line_num,
        z=_cat([p[4] for p in parts], float) if with_z else None,
        source=_cat(src_parts, np.int64) if with_source else None,
        source_ids=list(sources.ids),
    )
    return cols


def _split_source(
    rows: list[list[str]], ncols: int, sources: _State, with_z: bool
) -> tuple[list[list[str]], NDArray]:
    """The rows without their ``source`` cell (the third), and the sources' codes of the
    rows that are not blank; :class:`_RowError` for a row of the wrong length or a bad
    source id."""
    names = COLUMNS_SOURCE_Z if with_z else COLUMNS_SOURCE
    out, codes = [], []
    for i, row in enumerate(rows):
        if not row or (len(row) == 1 and not row[0].strip()):
            out.append(row)  # blank line: skipped by the parsers
            continue
        if len(row) != ncols + 1:
            raise _RowError(i, f"expected {ncols + 1} columns ({','.join(names)}), "
                               f"got {len(row)}")
        try:
            codes.append(sources.code_of(row[2]))
        except ValueError as exc:
            raise _RowError(i, f"source: {exc}".replace("robot id", "source id")) from None
        out.append(row[:2] + row[3:])
    return out, np.array(codes, dtype=np.int64)


def _cat(arrays: list[NDArray], dtype: Any) -> NDArray:
    if not arrays:
        return np.zeros(0, dtype=dtype)
    out = np.concatenate(arrays).astype(dtype, copy=False)
    arrays.clear()
    return out


# --- side files ---------------------------------------------------------------------------
class _TooLong(Exception):
    pass


def _int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise _TooLong(f"an integer of {len(text.lstrip('-'))} digits "
                       f"(at most {MAX_INT_DIGITS})")
    return int(text)


def loads_json(text: str) -> Any:
    """``json.loads`` refusing integers longer than :data:`MAX_INT_DIGITS` digits;
    ``ValueError`` (or ``RecursionError``) for what is not valid JSON."""
    try:
        return json.loads(text, parse_int=_int)
    except _TooLong as exc:
        raise ValueError(str(exc)) from None


def _real(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _position(v: Any, sizes: tuple[int, ...] = (2,)) -> bool:
    return (isinstance(v, list) and len(v) in sizes and all(_real(c) for c in v)
            and all(abs(c) <= MAX_ABS_POSITION_M for c in v))


def _check_prior(prior: Any) -> str | None:
    """The problem with a side file's ``prior``, or ``None``."""
    form = "expected {\"mean\": [x, y], \"cov\": [[a, b], [b, c]]}"
    if not isinstance(prior, dict) or "mean" not in prior or "cov" not in prior:
        return f"{form}, got {_short(prior)}"
    mean, cov = prior["mean"], prior["cov"]
    if not _position(mean):
        return (f"'mean': expected [x, y], finite numbers within ±{MAX_ABS_POSITION_M:g} m, "
                f"got {_short(mean)}")
    if not (isinstance(cov, list) and len(cov) == 2 and all(
            isinstance(r, list) and len(r) == 2 and all(_real(c) for c in r) for r in cov)):
        return f"'cov': expected a 2x2 list of finite numbers, got {_short(cov)}"
    c = np.array(cov, dtype=float)
    if not np.all(np.abs(c) <= MAX_ABS_POSITION_M**2):
        return f"'cov': entries must be within ±{MAX_ABS_POSITION_M**2:g} m², got {cov}"
    if abs(c[0, 1] - c[1, 0]) > 1e-9 * np.max(np.abs(c)):
        return f"'cov': must be symmetric, got {cov}"
    if not (c[0, 0] > 0 and c[1, 1] > 0 and np.all(np.linalg.eigvalsh(c) > 0)):
        return f"'cov': must be positive definite, got {cov}"
    return None


def _short(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 80 else text[:77] + "..."


def check_meta(meta: Any) -> str | None:
    """The first problem with a side file's content (a JSON value), or ``None``."""
    if not isinstance(meta, dict):
        return "expected a JSON object at the top level"
    sources = meta.get("sources")
    if sources is not None:
        if not isinstance(sources, dict):
            return "'sources' must map source ids to [x, y]"
        for sid, xy in sources.items():
            if not _position(xy, (2, 3)):
                return (f"source {sid!r}: expected [x, y] numbers within "
                        f"±{MAX_ABS_POSITION_M:g} m, got {_short(xy)}")
    assignment = meta.get("assignment")
    if assignment is not None and not (
        isinstance(assignment, dict) and all(isinstance(v, str) for v in assignment.values())
    ):
        return "'assignment' must map robot ids to source ids (strings)"
    if "prior" in meta and meta["prior"] is not None:
        problem = _check_prior(meta["prior"])
        if problem:
            return f"'prior': {problem}"
    priors = meta.get("priors")
    if priors is not None:
        if not isinstance(priors, dict):
            return "'priors' must map source ids to priors {\"mean\": [x, y], \"cov\": ...}"
        for sid, prior in priors.items():
            problem = _check_prior(prior)
            if problem:
                return f"'priors': source {sid!r}: {problem}"
    dropped = meta.get("dropped")
    if dropped is not None and not (isinstance(dropped, dict) and all(
            isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in dropped.values())):
        return f"'dropped' must map reasons to counts of readings, got {_short(dropped)}"
    digest = meta.get("csv_sha256")
    if digest is not None and not (isinstance(digest, str)
                                   and re.fullmatch(r"[0-9a-f]{64}", digest)):
        return f"'csv_sha256' must be 64 hexadecimal digits, got {_short(digest)}"
    return None
