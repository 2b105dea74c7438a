"""Writing files safely, and the JSON conversions every writer shares.

One source of truth for how gmfloc puts a file on disk: :func:`atomic_path`
hands out a temporary name in the target's directory and renames it over the
target (:func:`os.replace`) only when the writing succeeded, so a reader sees
the old file or the new one, never half of one; ``durable=True`` also fsyncs
the file and its directory (checkpoints that must survive a power cut).
:func:`atomic_write` and :func:`atomic_bytes` are the two ways to fill it.

Only a regular file is ever replaced: a target that is a symbolic link, a
directory, a FIFO, a socket or a device node (``--out /dev/null``) is refused
with an :class:`UnsafeTargetError` before anything is written — renaming over
it would turn ``/dev/null`` into a regular file or a link into a copy. A
replaced file keeps its permission bits (a ``0600`` file stays ``0600``); a new
one gets the usual ``0666 & ~umask``.

:func:`finite_or_none` and :func:`floats` turn numbers into JSON: non-finite
values become ``null``, which JSON can represent, rather than ``NaN``, which it
cannot.
"""

from __future__ import annotations

import contextlib
import math
import os
import secrets
import stat
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import BinaryIO

import numpy as np
from numpy.typing import ArrayLike

from gmfloc.errors import GmflocError

__all__ = [
    "UnsafeTargetError",
    "atomic_bytes",
    "atomic_path",
    "atomic_write",
    "check_target",
    "finite_or_none",
    "floats",
]


class UnsafeTargetError(GmflocError, OSError):
    """The path to write exists and is not a regular file (a link, a directory, a FIFO,
    a device...): it is not replaced. Both a :class:`GmflocError` (bad input) and an
    :class:`OSError` (a file that cannot be written), so either handler catches it; the
    message names the path and what it is."""


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISLNK, "a symbolic link"), (stat.S_ISDIR, "a directory"),
                       (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISSOCK, "a socket"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device")):
        if test(mode):
            return name
    return "not a regular file"


def check_target(path: str | os.PathLike) -> int | None:
    """The permission bits of ``path`` if it is a regular file, ``None`` if nothing is
    there; :class:`UnsafeTargetError` if it is anything else (a symbolic link is refused,
    whatever it points to)."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return None
    if not stat.S_ISREG(st.st_mode):
        raise UnsafeTargetError(
            f"{os.fspath(path)}: refusing to replace {_kind(st.st_mode)} "
            "(only a regular file is replaced; remove it or choose another path)"
        )
    return stat.S_IMODE(st.st_mode)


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
    pick their format from it (``.gif``). A ``path`` that exists and is not a
    regular file is refused (:func:`check_target`) before the block runs and
    again before the rename; a replaced file's permission bits are kept.
    """
    path = Path(path)
    check_target(path)
    tmp = path.parent / f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}{suffix}"
    try:
        yield tmp
        if durable:
            with open(tmp, "rb+") as fh:
                os.fsync(fh.fileno())
        mode = check_target(path)  # again: it may have changed while writing
        if mode is not None:
            os.chmod(tmp, mode)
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
