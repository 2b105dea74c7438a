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

**Several sources.** A log whose robots hear several radios names the one each row
read in a ``source`` column after ``robot`` (``t,robot,source,x,y,snr``, or with
``z``): one robot has one row per source at a time. Its side file holds the truth
(``sources``) and, optionally, a prior per source (``"priors": {"s1": {"mean": [x, y],
"cov": [[..], [..]]}, ...}``; a source without one uses ``prior``). ``assignment``
still names the source each robot localises on its own; :meth:`RadioLog.track` takes
a ``source`` to pick any other, :meth:`RadioLog.tracks_of` gives every robot's track of
one source (what joint fusion, :mod:`gmfloc.radio.fusion`, runs on).

A log may carry the receiver's height: the header ``t,robot,x,y,z,snr`` (``z`` in
metres, e.g. a drone's altitude; the model's ``source_height`` is measured in the same
frame), and the distances are then 3-D (:class:`gmfloc.models.radio.RadioSNR`). A
log without the column is a log at one height, the source's (2-D distances).

Rows of one robot must not go back in time. A missing side file, or one without
``sources``, means the truth is unknown (errors are then not computed).

:func:`read_log` is strict (the rules are stated in :mod:`gmfloc.radio.log_format`):
a malformed row (wrong column count, a field that is not an ASCII decimal number,
a NaN, infinite or absurd (``> 1e7`` m) pose, a bad robot id, a robot's time going
backwards), a last line without its line break (a truncated file: a log ends with
a newline), or a malformed side file is a :class:`LogFormatError` naming the file,
the line and the problem — never a partly read log. A UTF-8 byte-order mark is
accepted. Logs are read in chunks into NumPy columns, so memory is about 40 bytes
a row (10⁷ rows in well under 1 GB).

:func:`write_log` writes the pair so that a reader never takes one file's new
version with the other's old one: both are written in full to temporary files
first (a full disk leaves the old pair as it was), the side file carries the
SHA-256 of its CSV (``csv_sha256``), the side file is renamed into place before
the CSV, and :func:`read_log` refuses a side file whose hash does not match its
CSV, naming both (a side file without ``csv_sha256`` — written by hand — is
accepted; the key is not part of the returned ``meta``).

The *estimates CSV* of ``gmfloc radio localize`` (:func:`write_estimates`,
:func:`read_estimates`) is the log's rows with a filter's output appended
(:data:`ESTIMATE_COLUMNS`): the estimate, its covariance, the mixture size, the
iteration time and, when the truth is known, the error (m). It is meant for
spreadsheets, so its one text column, the robot id, is escaped against formula
injection (:func:`spreadsheet_text`: a leading ``= + - @ '``, tab or CR gets a
``'`` in front; :func:`read_estimates` removes it). The log itself is a machine
format: instead of escaping, its robot ids are validated (no leading ``= + - @``),
so it round-trips exactly.
"""

from __future__ import annotations

import csv
import hashlib
import io as _io
import json
import math
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gmfloc.errors import GmflocError
from gmfloc.files import atomic_path, check_target
from gmfloc.models.radio import SNR_RANGE
from gmfloc.radio.estimates import (
    ESTIMATE_COLUMNS,
    ESTIMATE_COLUMNS_SOURCE,
    read_estimates,
    spreadsheet_text,
    write_estimates,
)
from gmfloc.radio.log_format import (
    COLUMNS,
    COLUMNS_SOURCE,
    COLUMNS_SOURCE_Z,
    COLUMNS_Z,
    HEADERS,
    MAX_ABS_POSITION_M,
    LogFormatError,
    check_meta,
    check_robot_id,
    loads_json,
    parse_rows,
)

__all__ = [
    "COLUMNS",
    "COLUMNS_SOURCE",
    "COLUMNS_SOURCE_Z",
    "COLUMNS_Z",
    "ESTIMATE_COLUMNS",
    "ESTIMATE_COLUMNS_SOURCE",
    "MAX_ABS_POSITION_M",
    "SNR_RANGE",
    "LogFormatError",
    "RadioLog",
    "Track",
    "drop_invalid_readings",
    "read_estimates",
    "read_log",
    "read_meta",
    "side_file",
    "spreadsheet_text",
    "write_estimates",
    "write_log",
]

#: the side-file key holding the SHA-256 (hex) of its CSV
HASH_KEY = "csv_sha256"


@dataclass(frozen=True)
class Track:
    """The rows of one robot: times ``t`` (K,) s, positions ``xy`` (K, 2) m, ``snr``
    (K,) dB with NaN for no reading, its source's true position (2,) m or ``None``, and
    the receiver's height ``z`` (K,) m or ``None`` (a log without the ``z`` column),
    and the id of the source it read (``None``: the robot's one source)."""

    robot: str
    t: NDArray
    xy: NDArray
    snr: NDArray
    source_xy: NDArray | None = None
    z: NDArray | None = None
    source: str | None = None

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def positions(self) -> NDArray:
        """The receiver positions: ``xy`` (K, 2), or ``(x, y, z)`` (K, 3) with a height —
        what the radio model takes as the context of each reading."""
        if self.z is None:
            return self.xy
        return np.column_stack([self.xy, self.z])

    @property
    def n_readings(self) -> int:
        """Number of rows with a reading."""
        return int(np.isfinite(self.snr).sum())


@dataclass(frozen=True)
class RadioLog:
    """A radio log in memory (see the module docstring).

    ``t`` (K,) s, ``robot`` (K,) str, ``xy`` (K, 2) m, ``snr`` (K,) dB with NaN
    for no reading, ``meta`` the side file's content (``sources``,
    ``assignment``, anything else), ``z`` (K,) m the receivers' heights or ``None``
    (written as the ``z`` column), ``source`` (K,) str the source each row read or
    ``None`` (no ``source`` column: one source per robot).
    """

    t: NDArray
    robot: NDArray
    xy: NDArray
    snr: NDArray
    meta: dict[str, Any] = field(default_factory=dict)
    z: NDArray | None = None
    source: NDArray | None = None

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
        z = self.z
        if z is not None:
            z = np.asarray(z, dtype=float).reshape(-1)
            if z.shape != (K,) or not np.all(np.isfinite(z)):
                raise GmflocError(f"RadioLog: expected z (K,) = ({K},) finite heights or None, "
                                  f"got {z.shape}")
        source = self.source
        if source is not None:
            source = np.asarray(source, dtype=str).reshape(-1)
            if source.shape != (K,):
                raise GmflocError(f"RadioLog: expected source (K,) = ({K},) or None, got "
                                  f"{source.shape}")
        for name, value in (("t", t), ("robot", robot), ("xy", xy), ("snr", snr), ("z", z),
                            ("source", source)):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "meta", dict(self.meta))

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def robots(self) -> list[str]:
        """Robot ids in order of first appearance."""
        _, first = np.unique(self.robot, return_index=True)
        return [str(self.robot[i]) for i in np.sort(first)]

    def source_ids(self) -> list[str]:
        """The sources the rows read, in order of first appearance (the ``source``
        column), else the side file's assigned sources of the robots."""
        if self.source is not None:
            _, first = np.unique(self.source, return_index=True)
            return [str(self.source[i]) for i in np.sort(first)]
        assignment = self.meta.get("assignment") or {}
        out = [assignment[r] for r in self.robots() if r in assignment]
        if not out and len(self.meta.get("sources") or {}) == 1:
            out = list(self.meta["sources"])
        return list(dict.fromkeys(out))

    def assigned_source(self, robot: str) -> str | None:
        """The id of the source ``robot`` localises alone: its ``assignment``, else the
        log's only source, else (a ``source`` column) the only source it heard."""
        sources = self.meta.get("sources") or {}
        sid = (self.meta.get("assignment") or {}).get(robot)
        if sid is None and len(sources) == 1:
            sid = next(iter(sources))
        if sid is None and self.source is not None:
            heard = np.unique(self.source[self.robot == robot])
            sid = str(heard[0]) if heard.size == 1 else None
        return sid

    def source_xy(self, sid: str | None) -> NDArray | None:
        """True position (2,) of source ``sid``, or ``None`` if unknown."""
        sources = self.meta.get("sources") or {}
        if sid is None or sid not in sources:
            return None
        return np.asarray(sources[sid], dtype=float)[:2]

    def source_of(self, robot: str) -> NDArray | None:
        """True position (2,) of the source ``robot`` localises, or ``None`` if unknown."""
        return self.source_xy(self.assigned_source(robot))

    def track(self, robot: str, source: str | None = None) -> Track:
        """The rows of ``robot`` (a :class:`Track`) reading ``source`` — by default the
        source it localises (:meth:`assigned_source`; a log without a ``source`` column:
        all its rows)."""
        sel = self.robot == robot
        if not sel.any():
            raise GmflocError(f"robot: no rows for robot {robot!r}; robots: {self.robots()}")
        sid = source if source is not None else self.assigned_source(robot)
        if self.source is not None:
            if sid is None:
                raise GmflocError(f"robot {robot!r} hears several sources and has none "
                                  "assigned: name the source")
            sel &= self.source == sid
            if not sel.any():
                raise GmflocError(f"robot {robot!r} has no rows of source {sid!r}")
        elif source is not None and source != self.assigned_source(robot):
            raise GmflocError(f"robot {robot!r} has no rows of source {source!r} (the log "
                              "has no source column)")
        return Track(robot, self.t[sel], self.xy[sel], self.snr[sel], self.source_xy(sid),
                     None if self.z is None else self.z[sel], sid)

    def tracks_of(self, source: str) -> list[Track]:
        """Every robot's track of ``source`` (robots in order of first appearance; those
        without a row of it are left out)."""
        out = []
        for r in self.robots():
            if self.source is not None:
                if np.any((self.robot == r) & (self.source == source)):
                    out.append(self.track(r, source))
            elif self.assigned_source(r) == source:
                out.append(self.track(r))
        if not out:
            raise GmflocError(f"source: no rows of source {source!r}; sources: "
                              f"{self.source_ids()}")
        return out


def side_file(path: str | os.PathLike) -> Path:
    """The JSON side file of a CSV log: same name, suffix ``.json``."""
    return Path(path).with_suffix(".json")


def _fmt(v: float) -> str:
    return "" if not math.isfinite(v) else repr(float(v)) if v != int(v) else str(int(v))


#: rows formatted at a time by :func:`write_log`
_WRITE_CHUNK = 1 << 15


def _csv_chunks(log: RadioLog) -> Iterator[bytes]:
    buf = _io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(_header(log))
    for a in range(0, len(log), _WRITE_CHUNK):
        sl = slice(a, a + _WRITE_CHUNK)
        if log.source is not None:
            h = (log.z[sl].tolist() if log.z is not None else [None] * len(log.t[sl]))
            for t, r, sid, x, y, hz, s in zip(
                    log.t[sl].tolist(), log.robot[sl].tolist(), log.source[sl].tolist(),
                    log.xy[sl, 0].tolist(), log.xy[sl, 1].tolist(), h, log.snr[sl].tolist(),
                    strict=True):
                w.writerow((_fmt(t), r, sid, repr(x), repr(y),
                            *(() if hz is None else (repr(hz),)), _fmt(s)))
        elif log.z is not None:
            for t, r, x, y, h, s in zip(log.t[sl].tolist(), log.robot[sl].tolist(),
                                        log.xy[sl, 0].tolist(), log.xy[sl, 1].tolist(),
                                        log.z[sl].tolist(), log.snr[sl].tolist(), strict=True):
                w.writerow((_fmt(t), r, repr(x), repr(y), repr(h), _fmt(s)))
        else:
            for t, r, x, y, s in zip(log.t[sl].tolist(), log.robot[sl].tolist(),
                                     log.xy[sl, 0].tolist(), log.xy[sl, 1].tolist(),
                                     log.snr[sl].tolist(), strict=True):
                w.writerow((_fmt(t), r, repr(x), repr(y), _fmt(s)))
        yield buf.getvalue().encode("utf-8")
        buf.seek(0)
        buf.truncate()
    if buf.tell():
        yield buf.getvalue().encode("utf-8")


def _header(log: RadioLog) -> tuple[str, ...]:
    if log.source is not None:
        return COLUMNS_SOURCE if log.z is None else COLUMNS_SOURCE_Z
    return COLUMNS if log.z is None else COLUMNS_Z


def write_log(path: str | os.PathLike, log: RadioLog) -> tuple[Path, Path]:
    """Write ``log`` as CSV at ``path`` and its ``meta`` (plus ``csv_sha256``, the CSV's
    hash) as the side file, as a pair (module docstring): both files are written in
    full before either replaces anything, the side file first.

    Raises :class:`GmflocError` before writing anything for a ``meta`` that is not
    JSON, a robot id the format refuses, or a path that is not a regular file
    (:class:`gmfloc.files.UnsafeTargetError`); ``OSError`` (a full disk) leaves the
    old files as they were.
    """
    path = Path(path)
    meta_path = side_file(path)
    ids = np.unique(log.robot).tolist()
    ids += [] if log.source is None else np.unique(log.source).tolist()
    for r in ids:
        try:
            check_robot_id(r)
        except ValueError as exc:
            raise GmflocError(f"{path}: cannot write the log: {exc}") from None
    meta = {k: v for k, v in log.meta.items() if k != HASH_KEY}
    try:
        json.dumps(meta, default=_json_default)
    except (TypeError, ValueError) as exc:
        raise GmflocError(f"meta: cannot be written as JSON: {exc}") from None
    check_target(path)  # both refused before either is written
    check_target(meta_path)
    with atomic_path(path) as tmp_csv:
        digest = hashlib.sha256()
        with open(tmp_csv, "xb") as fh:
            for data in _csv_chunks(log):
                digest.update(data)
                fh.write(data)
        text = json.dumps({**meta, HASH_KEY: digest.hexdigest()}, indent=1,
                          default=_json_default) + "\n"
        with atomic_path(meta_path) as tmp_json:
            with open(tmp_json, "xb") as fh:
                fh.write(text.encode("utf-8"))
            check_target(path)  # the CSV could still be refused: refuse before renaming
        # the side file is in place; a failure from here leaves a pair read_log refuses
    return path, meta_path


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")



def drop_invalid_readings(
    snr: NDArray, sentinels: Sequence[float] = ()
) -> tuple[NDArray, dict[str, int]]:
    """``snr`` with the invalid readings set to NaN (no reading), and their counts by
    reason: each value of ``sentinels`` (e.g. ``−101``, a logger's "no reading"), and
    readings outside :data:`SNR_RANGE` (:data:`gmfloc.models.radio.SNR_RANGE`, the one
    valid range the tracker and the radio model's outlier component use too)."""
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


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(1 << 20):
            h.update(block)
    return h.hexdigest()


def _unterminated_tail(path: Path) -> bool:
    """Whether the file's last line has text but no line break (a truncated file)."""
    with open(path, "rb") as fh:
        size = fh.seek(0, os.SEEK_END)
        fh.seek(max(0, size - 65536))
        tail = fh.read()
    if not tail or tail.endswith((b"\n", b"\r")):
        return False
    return bool(tail[max(tail.rfind(b"\n"), tail.rfind(b"\r")) + 1:].strip())


def _line_after_row(path: Path, k: int) -> int:
    """The physical line on which data row ``k`` (0-based, blank rows counted) ends."""
    with open(path, encoding="utf-8-sig", newline="") as fh:
        reader = csv.reader(fh)
        for i, _ in enumerate(reader):
            if i == k + 1:  # row 0 is the header
                break
        return reader.line_num


def read_log(
    path: str | os.PathLike,
    truth: str | os.PathLike | None = None,
    sentinels: Sequence[float] = (),
) -> RadioLog:
    """Read a CSV log (and its side file, or the JSON file ``truth`` instead).

    Raises :class:`LogFormatError` (``"FILE:LINE: problem"``) for a missing or
    unreadable file, a wrong header, a row with the wrong number of columns, a
    ``t``, ``x``, ``y`` that is not a finite ASCII decimal number (``|x|, |y| <=
    1e7`` m), an ``snr`` that is not one or empty, a bad robot id, a robot whose
    time goes backwards, a last line without its line break (the file looks
    truncated), a bad side file (:func:`read_meta`), or a side file whose
    ``csv_sha256`` is not the CSV's hash (only the side file found beside the log is
    checked, not a ``truth`` file). Invalid readings — the ``sentinels`` values,
    and readings outside :data:`SNR_RANGE` — become "no reading" and are counted
    in ``meta["dropped"]`` (:func:`drop_invalid_readings`).
    """
    path = Path(path)
    try:
        fh = open(path, encoding="utf-8-sig", newline="")  # closed by the with below
    except OSError as exc:
        raise LogFormatError(f"{path}: cannot read the log: {exc}") from None
    with fh:
        try:
            cols = _read_rows(path, fh)
        except (OSError, UnicodeDecodeError) as exc:
            raise LogFormatError(f"{path}: cannot read the log: {exc}") from None
    if cols.t.shape[0] == 0:
        raise LogFormatError(f"{path}: no data rows after the header")
    if _unterminated_tail(path):
        raise LogFormatError(
            f"{path}:{cols.last_line}: the last line does not end with a line break: the file "
            "looks truncated (a log ends with a newline; add one if the line is complete)"
        )
    meta_path = Path(truth) if truth is not None else side_file(path)
    meta: dict[str, Any] = {}
    if truth is not None or meta_path.exists():
        meta = read_meta(meta_path)
    digest = meta.pop(HASH_KEY, None)
    if digest is not None and truth is None and digest != _sha256(path):
        raise LogFormatError(
            f"{meta_path} does not belong to {path}: it was written with another version of "
            f"the log ({HASH_KEY} differs; an interrupted write?) — write the pair again, or "
            f"remove '{HASH_KEY}' from {meta_path.name} if it does describe this log"
        )
    snr_arr, dropped = drop_invalid_readings(cols.snr, sentinels)
    if dropped:
        meta = {**meta, "dropped": dropped}
    robot = np.array(cols.ids, dtype=str)[cols.code]
    source = None if cols.source is None else np.array(cols.source_ids, dtype=str)[cols.source]
    return RadioLog(t=cols.t, robot=robot, xy=cols.xy, snr=snr_arr, meta=meta, z=cols.z,
                    source=source)


def _read_rows(path: Path, fh: Any):
    first = fh.readline()
    header_reader = csv.reader([first] if first else [])
    try:
        header = [c.strip() for c in next(header_reader)]
    except StopIteration:
        raise LogFormatError(
            f"{path}: empty file (expected the header {','.join(COLUMNS)})"
        ) from None
    except csv.Error as exc:
        raise LogFormatError(f"{path}:1: malformed CSV: {exc}") from None
    if tuple(header) not in HEADERS:
        raise LogFormatError(
            f"{path}:1: expected the header {','.join(COLUMNS)} (or "
            f"{' or '.join(','.join(h) for h in HEADERS[1:])}), got {','.join(header)}"
        )
    return parse_rows(fh, str(path), lambda k: _line_after_row(path, k), first_line=2,
                      with_z="z" in header, with_source="source" in header)


def read_meta(path: str | os.PathLike) -> dict[str, Any]:
    """Read and check a side file (a JSON object, a UTF-8 byte-order mark accepted):
    ``sources`` ids → ``[x, y]`` or ``[x, y, z]`` finite numbers within ±1e7 m,
    ``assignment`` robot ids → source ids, ``prior`` ``{"mean": [x, y], "cov": [[a, b],
    [b, c]]}`` (symmetric positive definite), ``dropped`` reasons → counts,
    ``csv_sha256`` 64 hex digits; no integer longer than 100 digits. A
    :class:`LogFormatError` naming the file and the problem otherwise."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise LogFormatError(f"{path}: cannot read the truth file: {exc}") from None
    try:
        meta = loads_json(raw.decode("utf-8-sig"))
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise LogFormatError(f"{path}: not valid JSON: {exc}") from None
    problem = check_meta(meta)
    if problem:
        raise LogFormatError(f"{path}: {problem}")
    return meta
