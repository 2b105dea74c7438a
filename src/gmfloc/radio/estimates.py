"""The estimates CSV of ``gmfloc radio localize``: the log's rows with a filter's output.

:func:`write_estimates` writes, :func:`read_estimates` reads it (both re-exported by
:mod:`gmfloc.radio.logs`, whose module docstring describes the format): the columns
:data:`ESTIMATE_COLUMNS` (:data:`ESTIMATE_COLUMNS_SOURCE` with the ``source`` column of
``localize --fuse``), the text cells escaped against formula injection
(:func:`spreadsheet_text`).
"""

from __future__ import annotations

import csv
import io as _io
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gmfloc.files import atomic_write
from gmfloc.radio.log_format import LogFormatError, parse_number

__all__ = ["ESTIMATE_COLUMNS", "ESTIMATE_COLUMNS_SOURCE", "read_estimates",
           "spreadsheet_text", "write_estimates"]


def _number(text: str, name: str, where: str, allow_empty: bool = False) -> float:
    try:
        return parse_number(text, name, allow_empty)
    except ValueError as exc:
        raise LogFormatError(f"{where}: {exc}") from None


#: the estimates CSV's header, in this order
ESTIMATE_COLUMNS = ("t", "robot", "x", "y", "snr", "est_x", "est_y", "cov_xx", "cov_xy",
                    "cov_yy", "n_components", "iteration_time_s", "error_m")


#: … of ``gmfloc radio localize --fuse``: the ``source`` column after ``robot``
ESTIMATE_COLUMNS_SOURCE = (*ESTIMATE_COLUMNS[:2], "source", *ESTIMATE_COLUMNS[2:])

#: first characters that make a spreadsheet read a cell as a formula (and ``'``, the escape)
_SPREADSHEET_ACTIVE = ("=", "+", "-", "@", "\t", "\r", "'")


def spreadsheet_text(text: str) -> str:
    """A text cell of a CSV meant for spreadsheets, safe from formula injection:
    ``text`` with a ``'`` in front when it begins with ``= + - @``, a tab, a carriage
    return or ``'`` itself (so that the escape can be undone exactly); else as is. Only
    for text cells: numbers (``-3.5``) are written as numbers."""
    return "'" + text if text.startswith(_SPREADSHEET_ACTIVE) else text


def _unescape(text: str) -> str:
    return text[1:] if text.startswith("'") and text[1:].startswith(_SPREADSHEET_ACTIVE) else text


def write_estimates(
    path: str | os.PathLike, results: Iterable[tuple[Any, Mapping[str, Any]]],
    with_source: bool = False,
) -> Path:
    """Write the estimates CSV at ``path`` (atomically): for each ``(track, result)``,
    ``track`` a :class:`gmfloc.radio.logs.Track`, ``result`` as
    :func:`gmfloc.radio.localize.localize_track` returns it (``"mean"``
    (K, 2), ``"cov"`` (K, 2, 2), ``"n_components"`` (K,), ``"iter_s"`` (K,),
    ``"error"`` (K,) or ``None``), one row per step of ``track``.

    The log's columns unrounded (``repr``; the SNR ``%g``, empty for no reading), the
    filter's columns ``%.6g``, the error empty when the truth is unknown; the robot id,
    the one text column, through :func:`spreadsheet_text`. ``with_source``: the
    ``source`` column too (:data:`ESTIMATE_COLUMNS_SOURCE`, each track's ``source``;
    escaped likewise). Returns ``path``.
    """
    path = Path(path)
    buf = _io.StringIO()
    rows = csv.writer(buf, lineterminator="\n")
    rows.writerow(ESTIMATE_COLUMNS_SOURCE if with_source else ESTIMATE_COLUMNS)
    for tr, res in results:
        err = res["error"]
        robot = spreadsheet_text(tr.robot)
        if with_source:
            robot = [robot, spreadsheet_text(str(tr.source))]
        for k in range(len(tr)):
            c = res["cov"][k]
            rows.writerow([
                repr(float(tr.t[k])), *([robot] if not with_source else robot),
                repr(float(tr.xy[k, 0])), repr(float(tr.xy[k, 1])),
                "" if not np.isfinite(tr.snr[k]) else f"{tr.snr[k]:g}",
                f"{res['mean'][k, 0]:.6g}", f"{res['mean'][k, 1]:.6g}",
                f"{c[0, 0]:.6g}", f"{c[0, 1]:.6g}", f"{c[1, 1]:.6g}",
                str(int(res["n_components"][k])), f"{res['iter_s'][k]:.6g}",
                "" if err is None else f"{err[k]:.6g}",
            ])
    data = buf.getvalue().encode("utf-8")
    atomic_write(path, lambda fh: fh.write(data))
    return path


def read_estimates(path: str | os.PathLike) -> dict[Any, dict[str, NDArray | None]]:
    """Read an estimates CSV: per robot (in file order; per ``(source, robot)`` for a file
    with the ``source`` column) ``{"t" (K,), "xy" (K, 2), "snr"
    (K,) NaN for no reading, "mean" (K, 2), "cov" (K, 2, 2), "n_components" (K,),
    "iteration_time_s" (K,), "error_m" (K,) or None}`` (robot ids unescaped, see
    :func:`spreadsheet_text`); :class:`LogFormatError` for a file of another header or
    a malformed row."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise LogFormatError(f"{path}: cannot read: {exc}") from None
    reader = csv.reader(_io.StringIO(text))
    header = next(reader, None)
    if header is None or tuple(header) not in (ESTIMATE_COLUMNS, ESTIMATE_COLUMNS_SOURCE):
        raise LogFormatError(f"{path}: line 1: expected the header {','.join(ESTIMATE_COLUMNS)}")
    names = tuple(header)
    cols: dict[Any, list[list[float]]] = {}
    for lineno, row in enumerate(reader, start=2):
        if len(row) != len(names):
            raise LogFormatError(f"{path}: line {lineno}: expected {len(names)} "
                                 f"fields, got {len(row)}")
        where = f"{path}: line {lineno}"
        vals = [_number(v, name, where, allow_empty=name not in ("t", "x", "y", "n_components"))
                for name, v in zip(names, row, strict=True) if name not in ("robot", "source")]
        key = (_unescape(row[1]) if len(names) == len(ESTIMATE_COLUMNS)
               else (_unescape(row[2]), _unescape(row[1])))
        cols.setdefault(key, []).append(vals)
    out: dict[Any, dict[str, NDArray | None]] = {}
    for robot, vals in cols.items():
        a = np.array(vals, dtype=float)
        err = a[:, 11]
        out[robot] = {
            "t": a[:, 0], "xy": a[:, 1:3], "snr": a[:, 3], "mean": a[:, 4:6],
            "cov": np.stack([a[:, 6], a[:, 7], a[:, 7], a[:, 8]], axis=1).reshape(-1, 2, 2),
            "n_components": a[:, 9].astype(np.int64), "iteration_time_s": a[:, 10],
            "error_m": None if np.all(np.isnan(err)) else err,
        }
    return out
