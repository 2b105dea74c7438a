"""Radio logs: the one format that simulated and real signal-strength data share.

A log is a CSV file with the header ``t,robot,x,y,snr`` — one row per reading
attempt — and an optional JSON *side file* next to it (``run.csv`` →
``run.json``) with what is known about the run::

    t,robot,x,y,snr
    0.0,r1,2.10,3.05,41        # t in s, robot id, robot position (m, SLAM frame), SNR (dB)
    0.0,r2,2.52,2.11,
    1.0,r1,3.08,3.01,39        # an empty snr means "no reading" (below the noise floor)

    {"sources": {"s1": [41.0, 12.5], "s2": [8.0, 33.0]},    # truth, when known (m)
     "assignment": {"r1": "s1", "r2": "s2"},                 # robot r localises this source
     "scenario": {...}, "seed": 1}                           # anything else: kept as is

Rows of one robot must not go back in time. A missing side file, or one without
``sources``, means the truth is unknown (errors are then not computed).

:func:`read_log` is strict: a malformed row (wrong column count, a non-numeric
field, a NaN or infinite pose, a robot's time going backwards) is a
:class:`LogFormatError` naming the file, the line and the problem — never a
partly read log. :func:`write_log` writes both files atomically.

The *estimates CSV* of ``gmfloc radio localize`` (:func:`write_estimates`,
:func:`read_estimates`) is the log's rows with a filter's output appended
(:data:`ESTIMATE_COLUMNS`): the estimate, its covariance, the mixture size, the
iteration time and, when the truth is known, the error (m).
"""

from __future__ import annotations

import csv
import io as _io
import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gmfloc.errors import GmflocError
from gmfloc.files import atomic_write

__all__ = [
    "COLUMNS",
    "ESTIMATE_COLUMNS",
    "SNR_RANGE",
    "LogFormatError",
    "RadioLog",
    "Track",
    "drop_invalid_readings",
    "read_estimates",
    "read_log",
    "read_meta",
    "side_file",
    "write_estimates",
    "write_log",
]

#: the CSV header, in this order
COLUMNS = ("t", "robot", "x", "y", "snr")


class LogFormatError(GmflocError):
    """A log or side file that cannot be read; the message names the file and line."""


@dataclass(frozen=True)
class Track:
    """The rows of one robot: times ``t`` (K,) s, positions ``xy`` (K, 2) m, ``snr``
    (K,) dB with NaN for no reading, and its source's true position (2,) m or ``None``."""

    robot: str
    t: NDArray
    xy: NDArray
    snr: NDArray
    source_xy: NDArray | None = None

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def n_readings(self) -> int:
        """Number of rows with a reading."""
        return int(np.isfinite(self.snr).sum())


@dataclass(frozen=True)
class RadioLog:
    """A radio log in memory (see the module docstring).

    ``t`` (K,) s, ``robot`` (K,) str, ``xy`` (K, 2) m, ``snr`` (K,) dB with NaN
    for no reading, ``meta`` the side file's content (``sources``,
    ``assignment``, anything else).
    """

    t: NDArray
    robot: NDArray
    xy: NDArray
    snr: NDArray
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float).reshape(-1)
        K = t.shape[0]
        robot = np.asarray(self.robot, dtype=str).reshape(-1)
        xy = np.asarray(self.xy, dtype=float)
        snr = np.asarray(self.snr, dtype=float).reshape(-1)
        if robot.shape != (K,) or xy.shape != (K, 2) or snr.shape != (K,):
            raise GmflocError(
                f"RadioLog: expected t (K,), robot (K,), xy (K, 2), snr (K,); got "
                f"{t.shape}, {robot.shape}, {xy.shape}, {snr.shape}"
            )
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(xy))):
            raise GmflocError("RadioLog: t and xy must be finite (snr NaN = no reading)")
        for name, value in (("t", t), ("robot", robot), ("xy", xy), ("snr", snr)):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "meta", dict(self.meta))

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def robots(self) -> list[str]:
        """Robot ids in order of first appearance."""
        _, first = np.unique(self.robot, return_index=True)
        return [str(self.robot[i]) for i in np.sort(first)]

    def source_of(self, robot: str) -> NDArray | None:
        """True position (2,) of the source ``robot`` localises, or ``None`` if unknown."""
        sources = self.meta.get("sources") or {}
        assignment = self.meta.get("assignment") or {}
        sid = assignment.get(robot)
        if sid is None and len(sources) == 1:
            sid = next(iter(sources))
        if sid is None or sid not in sources:
            return None
        return np.asarray(sources[sid], dtype=float)[:2]

    def track(self, robot: str) -> Track:
        """The rows of ``robot`` (a :class:`Track`)."""
        sel = self.robot == robot
        if not sel.any():
            raise GmflocError(f"robot: no rows for robot {robot!r}; robots: {self.robots()}")
        return Track(robot, self.t[sel], self.xy[sel], self.snr[sel], self.source_of(robot))


def side_file(path: str | os.PathLike) -> Path:
    """The JSON side file of a CSV log: same name, suffix ``.json``."""
    return Path(path).with_suffix(".json")


def _fmt(v: float) -> str:
    return "" if not math.isfinite(v) else repr(float(v)) if v != int(v) else str(int(v))


def write_log(path: str | os.PathLike, log: RadioLog) -> tuple[Path, Path]:
    """Write ``log`` as CSV at ``path`` and its ``meta`` as the side file; both atomic."""
    path = Path(path)
    buf = _io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for t, r, (x, y), s in zip(log.t, log.robot, log.xy, log.snr, strict=True):
        w.writerow((_fmt(t), r, repr(float(x)), repr(float(y)), _fmt(s)))
    data = buf.getvalue().encode()
    try:
        meta = (json.dumps(log.meta, indent=1, default=_json_default) + "\n").encode()
    except (TypeError, ValueError) as exc:
        raise GmflocError(f"meta: cannot be written as JSON: {exc}") from None
    atomic_write(path, lambda fh: fh.write(data))
    atomic_write(side_file(path), lambda fh: fh.write(meta))
    return path, side_file(path)


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")


def _number(text: str, name: str, where: str, allow_empty: bool = False) -> float:
    text = text.strip()
    if text == "" and allow_empty:
        return math.nan
    try:
        v = float(text)
    except ValueError:
        raise LogFormatError(f"{where}: {name} is not a number: {text!r}") from None
    if not math.isfinite(v):
        if allow_empty and math.isnan(v):
            return math.nan
        raise LogFormatError(f"{where}: {name} must be finite, got {text!r}")
    return v


#: plausible readings (dB or dBm): a reading outside is dropped (counted), never used
SNR_RANGE = (-200.0, 200.0)


def drop_invalid_readings(
    snr: NDArray, sentinels: Sequence[float] = ()
) -> tuple[NDArray, dict[str, int]]:
    """``snr`` with the invalid readings set to NaN (no reading), and their counts by
    reason: each value of ``sentinels`` (e.g. ``−101``, a logger's "no reading"), and
    readings outside :data:`SNR_RANGE`."""
    snr = np.array(snr, dtype=float)
    dropped: dict[str, int] = {}
    for v in sentinels:
        hit = snr == float(v)
        if hit.any():
            dropped[f"sentinel {float(v):g}"] = int(hit.sum())
            snr[hit] = np.nan
    out = np.isfinite(snr) & ((snr < SNR_RANGE[0]) | (snr > SNR_RANGE[1]))
    if out.any():
        dropped["out of range"] = int(out.sum())
        snr[out] = np.nan
    return snr, dropped


def read_log(
    path: str | os.PathLike,
    truth: str | os.PathLike | None = None,
    sentinels: Sequence[float] = (),
) -> RadioLog:
    """Read a CSV log (and its side file, or the JSON file ``truth`` instead).

    Raises :class:`LogFormatError` (``"FILE:LINE: problem"``) for a missing or
    unreadable file, a wrong header, a row with the wrong number of columns, a
    non-numeric or non-finite ``t``, ``x``, ``y``, a non-numeric ``snr``, an
    empty robot id, or a robot whose time goes backwards. Invalid readings —
    the ``sentinels`` values, and readings outside :data:`SNR_RANGE` — become "no
    reading" and are counted in ``meta["dropped"]`` (:func:`drop_invalid_readings`).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise LogFormatError(f"{path}: cannot read the log: {exc}") from None
    reader = csv.reader(_io.StringIO(text))
    try:
        header = [c.strip() for c in next(reader)]
    except StopIteration:
        raise LogFormatError(
            f"{path}: empty file (expected the header {','.join(COLUMNS)})"
        ) from None
    except csv.Error as exc:
        raise LogFormatError(f"{path}:1: malformed CSV: {exc}") from None
    if header != list(COLUMNS):
        raise LogFormatError(
            f"{path}:1: expected the header {','.join(COLUMNS)}, got {','.join(header)}"
        )
    t, robot, xy, snr = [], [], [], []
    last_t: dict[str, float] = {}
    while True:
        try:
            row = next(reader)
        except StopIteration:
            break
        except csv.Error as exc:
            raise LogFormatError(f"{path}:{reader.line_num}: malformed CSV: {exc}") from None
        lineno = reader.line_num
        if not row or (len(row) == 1 and not row[0].strip()):
            continue  # blank line
        where = f"{path}:{lineno}"
        if len(row) != len(COLUMNS):
            raise LogFormatError(
                f"{where}: expected {len(COLUMNS)} columns ({','.join(COLUMNS)}), got {len(row)}"
            )
        ti = _number(row[0], "t", where)
        r = row[1].strip()
        if not r:
            raise LogFormatError(f"{where}: empty robot id")
        if not r.isprintable():
            raise LogFormatError(f"{where}: robot id {r!r} contains control characters")
        x = _number(row[2], "x", where)
        y = _number(row[3], "y", where)
        s = _number(row[4], "snr", where, allow_empty=True)
        if r in last_t and ti < last_t[r]:
            raise LogFormatError(
                f"{where}: time goes backwards for robot {r!r} ({ti} after {last_t[r]})"
            )
        last_t[r] = ti
        t.append(ti)
        robot.append(r)
        xy.append((x, y))
        snr.append(s)
    if not t:
        raise LogFormatError(f"{path}: no data rows after the header")
    meta_path = Path(truth) if truth is not None else side_file(path)
    meta: dict[str, Any] = {}
    if truth is not None or meta_path.exists():
        meta = read_meta(meta_path)
    snr_arr, dropped = drop_invalid_readings(np.array(snr, dtype=float), sentinels)
    if dropped:
        meta = {**meta, "dropped": dropped}
    return RadioLog(
        t=np.array(t), robot=np.array(robot), xy=np.array(xy), snr=snr_arr, meta=meta
    )


def read_meta(path: str | os.PathLike) -> dict[str, Any]:
    """Read and check a side file (JSON object; ``sources`` ids → ``[x, y]`` or
    ``[x, y, z]`` finite numbers, ``assignment`` robot ids → source ids); a
    :class:`LogFormatError` naming the file otherwise."""
    path = Path(path)
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise LogFormatError(f"{path}: cannot read the truth file: {exc}") from None
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise LogFormatError(f"{path}: not valid JSON: {exc}") from None
    if not isinstance(meta, dict):
        raise LogFormatError(f"{path}: expected a JSON object at the top level")
    sources = meta.get("sources")
    if sources is not None:
        if not isinstance(sources, dict):
            raise LogFormatError(f"{path}: 'sources' must map source ids to [x, y]")
        for sid, xy in sources.items():
            ok = isinstance(xy, list) and len(xy) in (2, 3)
            ok = ok and all(
                isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                for v in xy
            )
            if not ok:
                raise LogFormatError(f"{path}: source {sid!r}: expected [x, y] numbers, got {xy!r}")
    assignment = meta.get("assignment")
    if assignment is not None and not (
        isinstance(assignment, dict)
        and all(isinstance(v, str) for v in assignment.values())
    ):
        raise LogFormatError(f"{path}: 'assignment' must map robot ids to source ids (strings)")
    return meta


#: the estimates CSV's header, in this order
ESTIMATE_COLUMNS = ("t", "robot", "x", "y", "snr", "est_x", "est_y", "cov_xx", "cov_xy",
                    "cov_yy", "n_components", "iteration_time_s", "error_m")


def write_estimates(
    path: str | os.PathLike, results: Iterable[tuple[Track, Mapping[str, Any]]]
) -> Path:
    """Write the estimates CSV at ``path`` (atomically): for each ``(track, result)``,
    ``result`` as :func:`gmfloc.radio.localize.localize_track` returns it (``"mean"``
    (K, 2), ``"cov"`` (K, 2, 2), ``"n_components"`` (K,), ``"iter_s"`` (K,),
    ``"error"`` (K,) or ``None``), one row per step of ``track``.

    The log's columns unrounded (``repr``; the SNR ``%g``, empty for no reading), the
    filter's columns ``%.6g``, the error empty when the truth is unknown. Returns ``path``.
    """
    path = Path(path)
    buf = _io.StringIO()
    rows = csv.writer(buf, lineterminator="\n")
    rows.writerow(ESTIMATE_COLUMNS)
    for tr, res in results:
        err = res["error"]
        for k in range(len(tr)):
            c = res["cov"][k]
            rows.writerow([
                repr(float(tr.t[k])), tr.robot, repr(float(tr.xy[k, 0])), repr(float(tr.xy[k, 1])),
                "" if not np.isfinite(tr.snr[k]) else f"{tr.snr[k]:g}",
                f"{res['mean'][k, 0]:.6g}", f"{res['mean'][k, 1]:.6g}",
                f"{c[0, 0]:.6g}", f"{c[0, 1]:.6g}", f"{c[1, 1]:.6g}",
                str(int(res["n_components"][k])), f"{res['iter_s'][k]:.6g}",
                "" if err is None else f"{err[k]:.6g}",
            ])
    data = buf.getvalue().encode("utf-8")
    atomic_write(path, lambda fh: fh.write(data))
    return path


def read_estimates(path: str | os.PathLike) -> dict[str, dict[str, NDArray | None]]:
    """Read an estimates CSV: per robot (in file order) ``{"t" (K,), "xy" (K, 2), "snr"
    (K,) NaN for no reading, "mean" (K, 2), "cov" (K, 2, 2), "n_components" (K,),
    "iteration_time_s" (K,), "error_m" (K,) or None}``; :class:`LogFormatError` for a
    file of another header or a malformed row."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise LogFormatError(f"{path}: cannot read: {exc}") from None
    reader = csv.reader(_io.StringIO(text))
    header = next(reader, None)
    if header is None or tuple(header) != ESTIMATE_COLUMNS:
        raise LogFormatError(f"{path}: line 1: expected the header {','.join(ESTIMATE_COLUMNS)}")
    cols: dict[str, list[list[float]]] = {}
    for lineno, row in enumerate(reader, start=2):
        if len(row) != len(ESTIMATE_COLUMNS):
            raise LogFormatError(f"{path}: line {lineno}: expected {len(ESTIMATE_COLUMNS)} "
                                 f"fields, got {len(row)}")
        where = f"{path}: line {lineno}"
        vals = [_number(v, name, where, allow_empty=name not in ("t", "x", "y", "n_components"))
                for name, v in zip(ESTIMATE_COLUMNS, row, strict=True) if name != "robot"]
        cols.setdefault(row[1], []).append(vals)
    out: dict[str, dict[str, NDArray | None]] = {}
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
