"""Writing files safely, and the JSON conversions every writer shares.

One source of truth for how gmfloc puts a file on disk: :func:`atomic_path`
hands out a temporary name in the target's directory and renames it over the
target (:func:`os.replace`) only when the writing succeeded, so a reader sees
the old file or the new one, never half of one; ``durable=True`` also fsyncs
the file and its directory (checkpoints that must survive a power cut).
:func:`atomic_write` and :func:`atomic_bytes` are the two ways to fill it.

:func:`finite_or_none` and :func:`floats` turn numbers into JSON: non-finite
values become ``null``, which JSON can represent, rather than ``NaN``, which it
cannot.
"""

from __future__ import annotations

import contextlib
import math
import os
import secrets
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import BinaryIO

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["atomic_bytes", "atomic_path", "atomic_write", "finite_or_none", "floats"]


def _fsync_dir(d: Path) -> None:
    with contextlib.suppress(OSError):  # not possible on every platform / file system
        fd = os.open(d, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@contextlib.contextmanager
def atomic_path(
    path: str | os.PathLike, suffix: str = ".tmp", durable: bool = False
) -> Iterator[Path]:
    """Yield a fresh temporary path beside ``path``; on success it replaces ``path``.

    The temporary file is removed when the block raises (the target is then
    untouched). ``suffix`` is the temporary name's extension, for writers that
    pick their format from it (``.gif``).
    """
    path = Path(path)
    tmp = path.parent / f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}{suffix}"
    try:
        yield tmp
        if durable:
            with open(tmp, "rb+") as fh:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    if durable:
        _fsync_dir(path.parent)


def atomic_write(
    path: str | os.PathLike, write: Callable[[BinaryIO], object], durable: bool = False
) -> Path:
    """Create or replace ``path`` atomically: ``write(fh)`` fills a new temporary file
    in the same directory, which then replaces ``path``. Returns ``path``."""
    with atomic_path(path, durable=durable) as tmp, open(tmp, "xb") as fh:
        write(fh)
    return Path(path)


def atomic_bytes(path: str | os.PathLike, data: bytes, durable: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically (fsynced unless ``durable=False``)."""
    return atomic_write(path, lambda fh: fh.write(data), durable=durable)


def finite_or_none(x: float) -> float | None:
    """``float(x)``, or ``None`` (JSON ``null``) when not finite."""
    return float(x) if math.isfinite(x) else None


def floats(a: ArrayLike) -> list[float | None]:
    """A JSON-able list of floats, non-finite values as ``None``."""
    return [finite_or_none(v) for v in np.asarray(a, dtype=float).tolist()]
