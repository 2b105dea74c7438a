"""gmfloc.files: atomic writes replace only regular files and keep their mode."""

from __future__ import annotations

import os
import socket
import stat

import pytest
from tests.support import run_cli

from gmfloc.errors import GmflocError
from gmfloc.files import UnsafeTargetError, atomic_bytes, atomic_path, atomic_write, check_target


def _fifo(p):
    os.mkfifo(p)
    return p


def _symlink_to_file(p):
    (p.parent / "real.txt").write_text("kept")
    p.symlink_to(p.parent / "real.txt")
    return p


def _dangling_symlink(p):
    p.symlink_to(p.parent / "nowhere.txt")
    return p


def _directory(p):
    p.mkdir()
    return p


def _socket(p):
    if len(str(p)) > 100:
        pytest.skip("path too long for a Unix socket")
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(p))
    s.close()
    return p


def _char_device(p):  # a /dev/null-like node inside tmp_path; the real /dev/null is not touched
    try:
        os.mknod(p, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    except (PermissionError, OSError) as exc:
        pytest.skip(f"cannot create a device node here: {exc}")
    return p


NOT_REGULAR = {
    "fifo": (_fifo, "FIFO"),
    "symlink": (_symlink_to_file, "symbolic link"),
    "dangling symlink": (_dangling_symlink, "symbolic link"),
    "directory": (_directory, "directory"),
    "socket": (_socket, "socket"),
    "char device": (_char_device, "character device"),
}


def _snapshot(p):
    st = os.lstat(p)
    return (st.st_mode, st.st_ino, os.readlink(p) if stat.S_ISLNK(st.st_mode) else None)


@pytest.mark.parametrize("kind", list(NOT_REGULAR))
@pytest.mark.parametrize("writer", ["atomic_write", "atomic_bytes", "atomic_path"])
def test_only_a_regular_file_is_replaced(tmp_path, kind, writer):
    make, what = NOT_REGULAR[kind]
    target = make(tmp_path / "out.csv")
    before = _snapshot(target)
    with pytest.raises(UnsafeTargetError, match=what) as info:
        if writer == "atomic_write":
            atomic_write(target, lambda fh: fh.write(b"new"))
        elif writer == "atomic_bytes":
            atomic_bytes(target, b"new")
        else:
            with atomic_path(target) as tmp:
                tmp.write_bytes(b"new")
    msg = str(info.value)
    assert str(target) in msg and "refusing to replace" in msg
    assert isinstance(info.value, GmflocError) and isinstance(info.value, OSError)
    assert _snapshot(target) == before  # untouched
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left
    if kind == "symlink":
        assert (tmp_path / "real.txt").read_text() == "kept"


def test_target_that_becomes_a_fifo_while_writing_is_not_replaced(tmp_path):
    target = tmp_path / "out.csv"
    with pytest.raises(UnsafeTargetError, match="FIFO"), atomic_path(target) as tmp:
        tmp.write_bytes(b"new")
        os.mkfifo(target)
    assert stat.S_ISFIFO(os.lstat(target).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]


@pytest.mark.parametrize("mode", [0o600, 0o640, 0o444, 0o755])
def test_replacing_keeps_the_mode(tmp_path, mode):
    target = tmp_path / "out.json"
    target.write_text("old")
    os.chmod(target, mode)
    atomic_bytes(target, b"new")
    assert target.read_bytes() == b"new"
    assert stat.S_IMODE(os.stat(target).st_mode) == mode


def test_a_new_file_gets_the_umask_mode(tmp_path):
    old = os.umask(0o027)
    try:
        atomic_bytes(tmp_path / "new.json", b"x")
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(tmp_path / "new.json").st_mode) == 0o640


def test_check_target(tmp_path):
    assert check_target(tmp_path / "absent") is None
    (tmp_path / "f").write_text("x")
    os.chmod(tmp_path / "f", 0o600)
    assert check_target(tmp_path / "f") == 0o600
    with pytest.raises(UnsafeTargetError, match="directory"):
        check_target(tmp_path)


@pytest.mark.parametrize("kind", ["fifo", "symlink", "directory", "char device"])
def test_cli_out_refuses_a_non_regular_file(tmp_path, kind):
    """``gmfloc radio simulate/calibrate --out X`` with X not a regular file: one error
    line naming X, a non-zero status, X untouched."""
    make, what = NOT_REGULAR[kind]
    run = tmp_path / "run.csv"
    rc, _, err = run_cli(["radio", "simulate", "--scenario", "los", "--seed", "1", "--out", run])
    assert rc == 0, err
    target = make(tmp_path / "model.json")
    before = _snapshot(target)
    rc, _, err = run_cli(["radio", "calibrate", run, "--out", target])
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert err.startswith("gmfloc: error:") and str(target) in err and what in err
    assert _snapshot(target) == before
    # simulate: both the CSV and its side file are checked before anything is written
    csv_target = make(tmp_path / "sim.csv") if kind != "directory" else _directory(
        tmp_path / "sim.csv")
    before = _snapshot(csv_target)
    rc, _, err = run_cli(["radio", "simulate", "--scenario", "los", "--out", csv_target])
    assert rc == 2 and len(err.strip().splitlines()) == 1 and str(csv_target) in err, err
    assert _snapshot(csv_target) == before and not (tmp_path / "sim.json").exists()
