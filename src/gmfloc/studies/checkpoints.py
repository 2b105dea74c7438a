"""Checkpoint directories of crash-safe studies: a manifest, a secret, one file per run.

:func:`gmfloc.studies.montecarlo.run_study` with a ``checkpoint_dir`` takes the
directory's lock, then writes the manifest ``checkpoint_dir/study.json``
(:data:`MANIFEST`: ``format``, ``n_runs``, ``master_seed``, the caller's JSON-able
``fingerprint`` describing the study, and ``meta``, free data that is kept but not
compared), a random secret ``.secret`` (32 bytes, hex, mode 0600; a new one with each
new manifest), and then every *successful* run as soon as it arrives.

Run files: ``run-000007.json``, data only, two lines of JSON::

    {"format": "gmfloc-run/2", "mac": "<hex HMAC-SHA256 of line 2 with the secret>"}
    {"result": {...}, "run": 7, "seed": {"entropy": 42, "spawn_key": [7]}, "study": "<key>"}

``study`` is the study key, a hash of the manifest's compared fields. ``result`` is
the run's dict in the data-only encoding of :mod:`gmfloc.studies.records` (JSON
values as they are, tagged objects for numpy arrays and scalars, non-finite floats,
tuples, dicts with other keys and the known dataclasses), which accepts nothing else;
arrays, floats, NaN, infinities and dtypes round-trip bit for bit. No file is
ever unpickled.

Each file is written to a temporary file in the same directory, fsynced and renamed
into place (:func:`gmfloc.files.atomic_bytes`), so a crash (even ``SIGKILL`` or a
power cut) leaves complete run files only. A path that is not a regular file is never
read (opened with ``O_NOFOLLOW | O_NONBLOCK`` and checked with ``fstat``: a FIFO, a
device or a symbolic link is refused without blocking) nor replaced; a run file over
:data:`MAX_RECORD_BYTES` or a manifest over :data:`MAX_MANIFEST_BYTES` is not read.

What opening the same directory again (:class:`Checkpoint`) checks:

- the lock (``.lock``, ``flock``) is taken before anything is read or written; a
  directory in use by another study is :class:`CheckpointBusy` and nothing is touched.
  The lock is re-entrant within a process (:func:`locked`), so a command can hold it
  from its start-up to its end around :func:`run_study`'s own;
- run files of an older gmfloc (``run-*.pkl``, pickles) are refused with a
  :class:`GmflocError` (they are not read, and no compatibility is kept);
- a manifest whose ``format``, ``n_runs``, ``master_seed`` or ``fingerprint`` differ
  is a :class:`GmflocError` naming what differs (before any run);
- each run file must have the format line, a MAC that verifies with the secret, the
  study key, its own run index and its run's seed, and a result that decodes to a dict.
  A file that fails any check (truncated, relabelled from another run, copied from
  another study or from before a new manifest, built without the secret) is re-run
  and replaced (``StudyResult.extra["discarded_run_files"]``).

What this guarantees: a resumed study's results are those of an uninterrupted study
(bit for bit, except measured times) built from records that this study's code wrote
(or someone who could read ``.secret``), each under its own run index and seed; and
resuming never runs code from the directory. What it does not: a person who can read
``.secret`` and write the directory can still forge results (the HMAC is against
mix-ups and blind forgery, not against the directory's owner); and a rewritten
manifest with a matching fingerprint is a study of its own.

A failed run is not written, so ``--resume`` retries it (a ``MemoryError`` or another
transient failure is not final). A run file that cannot be written (a full disk) is
a :class:`CheckpointWriteError`: the study stops, and the finished runs are kept.
Stale temporary files are removed under the lock. The directory is left in place when
the study ends: the caller removes it when it no longer needs it (the ``gmfloc``
commands do after writing their results).
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import hmac
import json
import os
import secrets
import stat
import threading
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gmfloc.errors import GmflocError, one_line
from gmfloc.files import atomic_bytes, atomic_path
from gmfloc.studies.records import decode, encode

__all__ = [
    "MANIFEST",
    "MANIFEST_FORMAT",
    "MAX_MANIFEST_BYTES",
    "MAX_RECORD_BYTES",
    "RECORD_FORMAT",
    "Checkpoint",
    "CheckpointBusy",
    "CheckpointWriteError",
    "claim_manifest",
    "completed_runs",
    "has_pickled_runs",
    "locked",
    "read_manifest",
    "read_regular",
    "run_file",
]

#: the manifest's file name inside a checkpoint directory
MANIFEST = "study.json"
#: the format line of a run file
RECORD_FORMAT = "gmfloc-run/2"
#: the largest run file that is read (256 MiB)
MAX_RECORD_BYTES = 256 << 20
#: the largest manifest that is read (16 MiB)
MAX_MANIFEST_BYTES = 16 << 20

#: the manifest's ``format``
MANIFEST_FORMAT = "gmfloc-study-checkpoint/2"
_COMPARED = ("format", "n_runs", "master_seed", "fingerprint")
_LOCK = ".lock"
_SECRET = ".secret"


class CheckpointBusy(GmflocError):
    """The checkpoint directory is locked by another running study."""


class CheckpointWriteError(GmflocError):
    """A run could not be written (e.g. a full disk); the runs already written are kept.
    ``run``: its index; ``errno``: the OS error number (``None`` if not an OS error)."""

    def __init__(self, message: str, run: int, errno_: int | None = None) -> None:
        super().__init__(message)
        self.run = run
        self.errno = errno_


class _TooLarge(GmflocError):
    """A file over the size limit (a bad run file: re-run, not an error)."""


class _NotRegular(GmflocError):
    """A path that is not a regular file (refused: the study stops before any run)."""


def run_file(checkpoint_dir: str | os.PathLike, run_index: int) -> Path:
    """The path of run ``run_index``'s file in ``checkpoint_dir``: ``run-000007.json``."""
    return Path(checkpoint_dir) / f"run-{int(run_index):06d}.json"


def completed_runs(checkpoint_dir: str | os.PathLike) -> list[int]:
    """The run indices that have a run file in ``checkpoint_dir`` (not checked further)."""
    d = Path(checkpoint_dir)
    if not d.is_dir():
        return []
    out = []
    for p in d.glob("run-*.json"):
        stem = p.stem[4:]
        if stem.isdigit():
            out.append(int(stem))
    return sorted(out)


def has_pickled_runs(checkpoint_dir: str | os.PathLike) -> bool:
    """Whether ``checkpoint_dir`` holds run files of an older gmfloc (``run-*.pkl``)."""
    d = Path(checkpoint_dir)
    return d.is_dir() and any(True for _ in d.glob("run-*.pkl"))


# --- reading untrusted files --------------------------------------------------------------
def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"),
                       (stat.S_ISLNK, "a symbolic link"), (stat.S_ISSOCK, "a socket"),
                       (stat.S_ISCHR, "a device"), (stat.S_ISBLK, "a device")):
        if test(mode):
            return name
    return "not a regular file"


def read_regular(path: str | os.PathLike, limit: int) -> bytes | None:
    """The bytes of the regular file ``path`` (``None`` when there is none).

    Never blocks and never follows a symbolic link: a path that is not a regular file
    (a FIFO, a device, a directory, a link) or a file over ``limit`` bytes is a
    :class:`GmflocError`, as is any other read failure.
    """
    path = Path(path)
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise GmflocError(f"checkpoint: cannot read {str(path)!r}: {exc}") from None
    if not stat.S_ISREG(st.st_mode):
        raise _NotRegular(f"checkpoint: {str(path)!r} is {_kind(st.st_mode)}, not a "
                          f"regular file; it is not read (remove it)")
    flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0)
    try:
        fd = os.open(path, flags | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise GmflocError(f"checkpoint: cannot read {str(path)!r}: {exc}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):  # swapped since the lstat
            raise _NotRegular(f"checkpoint: {str(path)!r} is {_kind(st.st_mode)}, not a "
                              f"regular file; it is not read (remove it)")
        if st.st_size > limit:
            raise _TooLarge(f"checkpoint: {str(path)!r} is larger than {limit} bytes")
        chunks, size = [], 0
        while True:
            chunk = os.read(fd, min(1 << 20, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
            if size > limit:
                raise _TooLarge(f"checkpoint: {str(path)!r} is larger than {limit} bytes")
        return b"".join(chunks)
    except OSError as exc:
        raise GmflocError(f"checkpoint: cannot read {str(path)!r}: {exc}") from None
    finally:
        os.close(fd)


def _refuse_non_regular(path: Path) -> None:
    """A write must not replace ``path`` unless it is a regular file (or absent)."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    if not stat.S_ISREG(st.st_mode):
        raise OSError(errno.EEXIST, f"{_kind(st.st_mode)} is in the way, not replaced")


def _expect(cond: bool, what: str) -> None:
    if not cond:
        raise ValueError(what)


# --- manifests ------------------------------------------------------------------------------
def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, tuple | set | frozenset):
        return list(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON-able")


def _canonical(obj: Any, what: str) -> Any:
    """``obj`` as it reads back from JSON (tuples as lists, numpy scalars as numbers)."""
    try:
        return json.loads(json.dumps(obj, sort_keys=True, allow_nan=False, default=_json_default))
    except (TypeError, ValueError, RecursionError) as exc:
        raise GmflocError(f"{what}: expected JSON-able data: {exc}") from None


_ABSENT = object()


def _short(value: Any, limit: int = 60) -> str:
    text = json.dumps(value, sort_keys=True) if value is not _ABSENT else "(absent)"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _differences(there: Any, here: Any, prefix: str = "") -> list[str]:
    """``"key.sub: X there, Y here"`` for each leaf where two JSON values differ."""
    if isinstance(there, dict) and isinstance(here, dict):
        out: list[str] = []
        for key in sorted(set(there) | set(here), key=str):
            path = f"{prefix}.{key}" if prefix else str(key)
            out += _differences(there.get(key, _ABSENT), here.get(key, _ABSENT), path)
        return out
    if there == here and type(there) is type(here):
        return []
    return [f"{prefix or 'value'}: {_short(there)} there, {_short(here)} here"]


def read_manifest(path: str | os.PathLike) -> dict[str, Any] | None:
    """The JSON manifest at ``path`` (a file, or a checkpoint directory: its
    :data:`MANIFEST`); ``None`` when there is none. Raises :class:`GmflocError`
    when the file cannot be read (or is not a regular file, or is over
    :data:`MAX_MANIFEST_BYTES`) or is not a JSON object."""
    path = Path(path)
    if path.is_dir():
        path = path / MANIFEST
    data = read_regular(path, MAX_MANIFEST_BYTES)
    if data is None:
        return None
    try:
        obj = json.loads(data.decode("utf-8"))
    except (ValueError, RecursionError) as exc:
        raise GmflocError(f"checkpoint: {str(path)!r} is not valid JSON: "
                          f"{' '.join(str(exc).split())[:200]}") from None
    if not isinstance(obj, dict):
        raise GmflocError(f"checkpoint: {str(path)!r} is not a JSON object")
    return obj


def _write_manifest(path: Path, manifest: dict[str, Any]) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        _refuse_non_regular(path)
        atomic_bytes(path, (json.dumps(manifest, indent=2, sort_keys=True) + "\n").encode())
    except OSError as exc:
        raise GmflocError(f"checkpoint: cannot write {str(path)!r}: {exc}") from None


def claim_manifest(
    path: str | os.PathLike, manifest: dict[str, Any], compared: Sequence[str]
) -> dict[str, Any]:
    """Write ``manifest`` (JSON-able) to ``path`` atomically, or check the one there.

    When ``path`` exists, its values of the keys ``compared`` must equal
    ``manifest``'s (after a JSON round trip), else :class:`GmflocError` lists the
    differences; the stored manifest is returned (its other keys as first written).
    The caller holds the directory's lock (:func:`locked`).
    """
    return _claim(Path(path), manifest, compared)[0]


def _claim(path: Path, manifest: dict[str, Any], compared: Sequence[str]):
    """``(stored manifest, whether it was written now)``."""
    manifest = _canonical(manifest, "checkpoint manifest")
    stored = read_manifest(path)
    if stored is None:
        _write_manifest(path, manifest)
        return manifest, True
    diffs = []
    for key in compared:
        diffs += _differences(stored.get(key, _ABSENT), manifest.get(key, _ABSENT), key)
    if diffs:
        more = f" (and {len(diffs) - 4} more)" if len(diffs) > 4 else ""
        raise GmflocError(
            f"checkpoint: {str(path.parent)!r} holds a different study: "
            f"{'; '.join(diffs[:4])}{more}"
        )
    return stored, False


# --- the lock ---------------------------------------------------------------------------------
_HELD: dict[tuple[int, int], list] = {}  # (st_dev, st_ino) of a held lock file -> [fd, count]
_HELD_GUARD = threading.Lock()


def _acquire(directory: Path, create: bool) -> tuple[int, int] | None:
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not on POSIX: no lock
        return None
    path = directory / _LOCK
    flags = (os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | os.O_NONBLOCK
             | getattr(os, "O_CLOEXEC", 0))
    for _ in range(5):
        try:
            if create:
                directory.mkdir(parents=True, exist_ok=True)
            fd = os.open(path, flags, 0o644)
        except OSError as exc:
            raise GmflocError(f"checkpoint: cannot write in {str(directory)!r}: {exc}") from None
        st = os.fstat(fd)
        key = (st.st_dev, st.st_ino)
        with _HELD_GUARD:
            if not stat.S_ISREG(st.st_mode):
                os.close(fd)
                raise GmflocError(f"checkpoint: {str(path)!r} is not a regular file")
            if key in _HELD:  # this process holds it already
                os.close(fd)
                _HELD[key][1] += 1
                return key
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                raise CheckpointBusy(
                    f"checkpoint: {str(directory)!r} is in use by another running study"
                ) from None
            try:
                now = os.stat(path, follow_symlinks=False)
                same = (now.st_dev, now.st_ino) == key
            except OSError:
                same = False
            if same:
                _HELD[key] = [fd, 1]
                return key
            os.close(fd)  # the study that held it removed the directory: start again
        if not create:
            break
    raise CheckpointBusy(f"checkpoint: {str(directory)!r} is in use by another running study")


def _release(key: tuple[int, int] | None) -> None:
    if key is None:
        return
    with _HELD_GUARD:
        held = _HELD.get(key)
        if held is None:
            return
        held[1] -= 1
        if held[1] == 0:
            del _HELD[key]
            os.close(held[0])  # releases the flock


@contextlib.contextmanager
def locked(directory: str | os.PathLike, create: bool = True) -> Iterator[Path]:
    """Hold ``directory``'s lock (``.lock``, ``flock``; ``create``: make the directory
    first) for the block. Re-entrant within a process; another process holding it is
    :class:`CheckpointBusy`, raised before anything else is written."""
    directory = Path(directory)
    key = _acquire(directory, create)
    try:
        yield directory
    finally:
        _release(key)


# --- a checkpoint --------------------------------------------------------------------------
def _new_secret(path: Path) -> bytes:
    secret = secrets.token_bytes(32)
    _refuse_non_regular(path)
    with atomic_path(path, durable=True) as tmp:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0),
                     0o600)
        with os.fdopen(fd, "wb") as fh:
            fh.write(secret.hex().encode("ascii") + b"\n")
    return secret


def _read_secret(path: Path) -> bytes | None:
    try:
        data = read_regular(path, 256)
        return None if data is None else bytes.fromhex(data.decode("ascii").strip())
    except (GmflocError, ValueError):
        return None


class Checkpoint:
    """A checkpoint directory held (locked) by one study."""

    def __init__(
        self,
        directory: Path,
        n_runs: int,
        master_seed: int,
        fingerprint: Any,
        meta: Any,
    ) -> None:
        self.dir = directory
        self._lock = _acquire(directory, create=True)
        try:
            if has_pickled_runs(directory):
                raise GmflocError(
                    f"checkpoint {directory} holds run files of an older gmfloc (pickle); "
                    f"they are not read — delete {directory} and start again"
                )
            manifest = {
                "format": MANIFEST_FORMAT,
                "n_runs": n_runs,
                "master_seed": master_seed,
                "fingerprint": _canonical(fingerprint, "fingerprint"),
                "meta": _canonical(meta, "checkpoint meta"),
            }
            self.manifest, new = _claim(directory / MANIFEST, manifest, _COMPARED)
            ident = json.dumps({k: manifest[k] for k in _COMPARED}, sort_keys=True)
            self.key = hashlib.sha256(ident.encode()).hexdigest()[:32]
            secret = None if new else _read_secret(directory / _SECRET)
            if secret is None or len(secret) < 16:
                try:
                    secret = _new_secret(directory / _SECRET)
                except OSError as exc:
                    raise GmflocError(f"checkpoint: cannot write in {str(directory)!r}: "
                                      f"{exc}") from None
            self._secret = secret
            for tmp in directory.glob(".*.tmp"):  # a crash mid-write; we hold the lock
                with contextlib.suppress(OSError):
                    if stat.S_ISREG(os.lstat(tmp).st_mode):
                        tmp.unlink()
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        if self._lock is not None:
            _release(self._lock)
            self._lock = None

    def _mac(self, body: bytes) -> str:
        return hmac.new(self._secret, body, hashlib.sha256).hexdigest()

    def _read(self, i: int, seed: Mapping[str, Any]) -> dict:
        """Run ``i``'s result from its file; ``ValueError`` when unusable, ``None`` when
        there is no file; ``_NotRegular`` when the path is not a regular file."""
        path = run_file(self.dir, i)
        try:
            data = read_regular(path, MAX_RECORD_BYTES)
        except _TooLarge as exc:
            raise ValueError(str(exc)) from None
        if data is None:
            return None
        head, sep, body = data.partition(b"\n")
        header = json.loads(head)
        _expect(bool(sep) and isinstance(header, dict)
                and set(header) == {"format", "mac"}, "no header")
        _expect(header["format"] == RECORD_FORMAT, "another format")
        _expect(isinstance(header["mac"], str)
                and hmac.compare_digest(header["mac"], self._mac(body)), "bad MAC")
        rec = json.loads(body)
        _expect(isinstance(rec, dict) and set(rec) == {"study", "run", "seed", "result"},
                "bad record keys")
        _expect(rec["study"] == self.key, "another study")
        _expect(type(rec["run"]) is int and rec["run"] == i, "another run")
        _expect(rec["seed"] == dict(seed), "another seed")
        result = decode(rec["result"])
        _expect(isinstance(result, dict), "not a dict")
        return result

    def load(
        self, seeds: Mapping[int, Mapping[str, Any]]
    ) -> tuple[dict[int, dict], list[int]]:
        """``({run: result}, [runs whose file was unusable])`` for the runs ``seeds``
        names (run index → its :func:`~gmfloc.studies.montecarlo.seed_record`). A run
        path that is not a regular file is a :class:`GmflocError` (before any run)."""
        done: dict[int, dict] = {}
        bad: list[int] = []
        for i in sorted(seeds):
            try:
                result = self._read(i, seeds[i])
            except _NotRegular:
                raise
            except (ValueError, TypeError, KeyError, RecursionError, OverflowError):
                bad.append(i)  # truncated, relabelled, forged, another study's: re-run it
                continue
            if result is not None:
                done[i] = result
        return done, bad

    def save(self, i: int, seed: Mapping[str, Any], result: dict) -> str | None:
        """Write run ``i``'s file; ``None``, or why ``result`` cannot be saved (then that
        run's failure, not written). Raises :class:`CheckpointWriteError` when the file
        cannot be written."""
        try:
            rec = {"study": self.key, "run": int(i), "seed": dict(seed),
                   "result": encode(result)}
            body = json.dumps(rec, separators=(",", ":"),  # key order kept
                              allow_nan=False).encode("ascii")
        except (TypeError, ValueError, RecursionError) as exc:
            return f"result cannot be saved: {one_line(exc)}"
        header = json.dumps({"format": RECORD_FORMAT, "mac": self._mac(body)})
        path = run_file(self.dir, i)
        try:
            _refuse_non_regular(path)
            atomic_bytes(path, header.encode("ascii") + b"\n" + body)
        except OSError as exc:
            raise CheckpointWriteError(
                f"cannot write run {i} to {str(self.dir)!r}: {exc.strerror or exc}", i,
                exc.errno,
            ) from None
        return None
