"""Checkpoint directories of crash-safe studies: a manifest, one file per finished run.

:func:`gmfloc.studies.montecarlo.run_study` with a ``checkpoint_dir`` first writes
the manifest ``checkpoint_dir/study.json`` (:data:`MANIFEST`: ``n_runs``,
``master_seed``, the caller's JSON-able ``fingerprint`` describing the study, and
``meta``, free data that is kept but not compared), then every finished run as
soon as it arrives: ``run-000007.pkl`` (pickle protocol 5) holding run 7's result
dict, or its error when the run function raised. Each file is written to a
temporary file in the same directory, fsynced and renamed into place
(:func:`gmfloc.files.atomic_bytes`), so a crash (even ``SIGKILL`` or a power cut)
leaves complete run files only.

Opening the same directory again (:class:`Checkpoint`): a manifest whose
``n_runs``, ``master_seed`` or ``fingerprint`` differ is a
:class:`~gmfloc.errors.GmflocError` naming what differs (before any run);
otherwise the runs whose files are there are loaded, not re-run. As every run has
its own seed the study's result is that of an uninterrupted study (except for
measured times); files that cannot be read, or belong to another study, are
re-run. Stale temporary files are removed; a lock file (``.lock``, ``flock``)
keeps two studies from using one directory at once. The directory is left in
place when the study ends: the caller removes it when it no longer needs it (the
``gmfloc`` commands do after writing their results). The run files are pickles:
resume only from directories you trust.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import pickle
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gmfloc.errors import GmflocError, one_line
from gmfloc.files import atomic_bytes

__all__ = [
    "MANIFEST",
    "Checkpoint",
    "claim_manifest",
    "completed_runs",
    "read_manifest",
    "run_file",
]

#: the manifest's file name inside a checkpoint directory
MANIFEST = "study.json"

_FORMAT = "gmfloc-study-checkpoint/1"
_COMPARED = ("format", "n_runs", "master_seed", "fingerprint")
_LOCK = ".lock"


def run_file(checkpoint_dir: str | os.PathLike, run_index: int) -> Path:
    """The path of run ``run_index``'s file in ``checkpoint_dir``: ``run-000007.pkl``."""
    return Path(checkpoint_dir) / f"run-{int(run_index):06d}.pkl"


def completed_runs(checkpoint_dir: str | os.PathLike) -> list[int]:
    """The run indices that have a run file in ``checkpoint_dir`` (not checked further)."""
    d = Path(checkpoint_dir)
    if not d.is_dir():
        return []
    out = []
    for p in d.glob("run-*.pkl"):
        stem = p.stem[4:]
        if stem.isdigit():
            out.append(int(stem))
    return sorted(out)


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
    except (TypeError, ValueError) as exc:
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
    when the file cannot be read or is not a JSON object."""
    path = Path(path)
    if path.is_dir():
        path = path / MANIFEST
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise GmflocError(f"checkpoint: cannot read {str(path)!r}: {exc}") from None
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise GmflocError(f"checkpoint: {str(path)!r} is not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise GmflocError(f"checkpoint: {str(path)!r} is not a JSON object")
    return data


def claim_manifest(
    path: str | os.PathLike, manifest: dict[str, Any], compared: Sequence[str]
) -> dict[str, Any]:
    """Write ``manifest`` (JSON-able) to ``path`` atomically, or check the one there.

    When ``path`` exists, its values of the keys ``compared`` must equal
    ``manifest``'s (after a JSON round trip), else :class:`GmflocError` lists the
    differences; the stored manifest is returned (its other keys as first written).
    """
    path = Path(path)
    manifest = _canonical(manifest, "checkpoint manifest")
    stored = read_manifest(path)
    if stored is None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            atomic_bytes(path, (json.dumps(manifest, indent=2, sort_keys=True) + "\n").encode())
        except OSError as exc:
            raise GmflocError(f"checkpoint: cannot write {str(path)!r}: {exc}") from None
        return manifest
    diffs = []
    for key in compared:
        diffs += _differences(stored.get(key, _ABSENT), manifest.get(key, _ABSENT), key)
    if diffs:
        more = f" (and {len(diffs) - 4} more)" if len(diffs) > 4 else ""
        raise GmflocError(
            f"checkpoint: {str(path.parent)!r} holds a different study: "
            f"{'; '.join(diffs[:4])}{more}"
        )
    return stored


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
        try:
            directory.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise GmflocError(f"checkpoint: cannot create {str(directory)!r}: {exc}") from None
        self._lock = self._acquire()
        try:
            manifest = {
                "format": _FORMAT,
                "n_runs": n_runs,
                "master_seed": master_seed,
                "fingerprint": _canonical(fingerprint, "fingerprint"),
                "meta": _canonical(meta, "checkpoint meta"),
            }
            self.manifest = claim_manifest(directory / MANIFEST, manifest, _COMPARED)
            ident = json.dumps({k: manifest[k] for k in _COMPARED}, sort_keys=True)
            self.key = hashlib.sha256(ident.encode()).hexdigest()[:32]
            for tmp in directory.glob(".run-*.tmp"):  # a crash mid-write; we hold the lock
                with contextlib.suppress(OSError):
                    tmp.unlink()
        except BaseException:
            self.close()
            raise

    def _acquire(self):
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not on POSIX: no lock
            return None
        try:
            fh = open(self.dir / _LOCK, "a+b")  # held until close()
        except OSError as exc:
            raise GmflocError(f"checkpoint: cannot write in {str(self.dir)!r}: {exc}") from None
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            raise GmflocError(
                f"checkpoint: {str(self.dir)!r} is in use by another running study"
            ) from None
        return fh

    def close(self) -> None:
        if self._lock is not None:
            self._lock.close()  # releases the flock
            self._lock = None

    def load(self, indices: Sequence[int]) -> tuple[dict[int, tuple[str, Any]], list[int]]:
        """``({run: (status, payload)}, [runs whose file was unusable])``."""
        done: dict[int, tuple[str, Any]] = {}
        bad: list[int] = []
        for i in indices:
            path = run_file(self.dir, i)
            try:
                with open(path, "rb") as fh:
                    rec = pickle.load(fh)
            except FileNotFoundError:
                continue
            except Exception:  # truncated, garbage, an unknown class, ...: re-run it
                bad.append(i)
                continue
            if (
                isinstance(rec, dict)
                and rec.get("study") == self.key
                and rec.get("run") == i
                and (
                    (rec.get("status") == "ok" and isinstance(rec.get("payload"), dict))
                    or (rec.get("status") == "error" and isinstance(rec.get("payload"), str))
                )
            ):
                done[i] = (rec["status"], rec["payload"])
            else:
                bad.append(i)
        return done, bad

    def save(self, i: int, status: str, payload: Any) -> tuple[str, Any]:
        """Write run ``i``'s file; return ``(status, payload)`` as recorded (a result
        that cannot be pickled becomes that run's failure, as on a process pool)."""
        rec = {"study": self.key, "run": i, "status": status, "payload": payload}
        try:
            data = pickle.dumps(rec, protocol=5)
        except Exception as exc:
            status, payload = "error", f"result not picklable: {one_line(exc)}"
            rec.update(status=status, payload=payload)
            data = pickle.dumps(rec, protocol=5)
        try:
            atomic_bytes(run_file(self.dir, i), data)
        except OSError as exc:
            raise GmflocError(
                f"checkpoint: cannot write run {i} to {str(self.dir)!r}: {exc}"
            ) from None
        return status, payload
