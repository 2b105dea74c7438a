"""Checkpoints that cannot run code, be forged blindly, hang a resume or lose finished runs:
the data-only record format, crafted and forged run files, non-regular paths, write
failures, retried failures and the lock (library level; the commands are in
``test_checkpoint_commands.py``)."""

from __future__ import annotations

import base64
import errno
import functools
import hashlib
import hmac
import json
import os
import pickle
import signal
from pathlib import Path

import numpy as np
import pytest

import gmfloc.studies.checkpoints as checkpoints
from gmfloc.errors import GmflocError
from gmfloc.filters import Mixture
from gmfloc.studies.checkpoints import (
    MAX_RECORD_BYTES,
    CheckpointBusy,
    CheckpointWriteError,
    completed_runs,
    locked,
    read_regular,
    run_file,
)
from gmfloc.studies.montecarlo import MAX_RUNS, run_study
from gmfloc.studies.records import decode, encode

FP = {"benchmark": "toy", "particles": 10}
CALLS: list[int] = []


def _run(i: int, seed_seq: np.random.SeedSequence, flaky: str | None = None) -> dict:
    CALLS.append(i)
    if flaky is not None and i == 2 and not Path(flaky).exists():
        Path(flaky).touch()
        raise MemoryError("transient")
    rng = np.random.default_rng(seed_seq)
    return {"i": i, "x": rng.normal(size=3), "nan": float("nan"), "t": (i, -0.0)}


def _same(a, b) -> None:
    """Equal, with the same types, arrays bit for bit (NaN included)."""
    assert type(a) is type(b), (a, b)
    if isinstance(a, dict):
        assert list(a) == list(b)
        for k in a:
            _same(a[k], b[k])
    elif isinstance(a, list | tuple):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _same(x, y)
    elif isinstance(a, np.ndarray | np.generic):
        assert a.dtype == b.dtype and np.shape(a) == np.shape(b)
        assert np.asarray(a).tobytes() == np.asarray(b).tobytes()
    elif isinstance(a, Mixture):
        _same((a.log_w, a.means, a.covs), (b.log_w, b.means, b.covs))
    elif isinstance(a, float):
        assert a.hex() == b.hex() if a == a else b != b
    else:
        assert a == b


def _study(ck, **kw):
    return run_study(_run, 6, 3, workers=1, progress=False, checkpoint_dir=ck,
                     fingerprint=FP, **kw)


# --- the record format ----------------------------------------------------------------
def test_records_round_trip_bit_for_bit():
    value = {
        "f64": np.array([[np.nan, -0.0, np.inf], [-np.inf, 1e-308, 5e-324]]),
        "types": [np.array([0, 1, 2]).astype(t) for t in ("i1", "u2", "i4", "u8", "f2", "f4", "?")],
        "big_endian": np.arange(4, dtype=">f8"),
        "complex": np.array([1 + 2j, np.nan * 1j], dtype="c8"),
        "empty": np.zeros((0, 3)),
        "scalars": (np.float32(0.1), np.int64(-2), np.bool_(True), np.float64(np.nan)),
        "floats": [0.1, -0.0, float("nan"), float("inf"), -float("inf"), 1 / 3],
        "ints": [0, -1, 2**80, True, None, "s", "\u00e9\n"],
        7: {(1, 2): "tuple key", "__dunder__": 1},
        "mixture": Mixture(np.log([0.25, 0.75]), np.eye(2), np.stack([np.eye(2)] * 2)),
        "particles": Mixture(np.zeros(1), np.ones((1, 2))),
    }
    text = json.dumps(encode(value), allow_nan=False)
    back = decode(json.loads(text))
    value["big_endian"] = value["big_endian"].astype("<f8")  # read back in native order
    _same(back, value)


def _arr(dtype="<f8", shape=(1,), raw=b"\0" * 8, **extra):
    return {"__ndarray__": dtype, "shape": list(shape),
            "data": base64.b64encode(raw).decode(), **extra}


CRAFTED = [
    {"__reduce__": ["os.system", "true"]},                 # an unknown tag
    {"__ndarray__": "|O", "shape": [1], "data": ""},       # object arrays
    _arr(dtype="|V8"),                                     # structured / void
    _arr(dtype="<U2", raw=b"\0" * 8),                      # strings
    _arr(shape=(2,)),                                      # data of the wrong size
    _arr(shape=(-1,)),                                     # a negative dimension
    _arr(shape=(True,)),                                   # a boolean dimension
    {**_arr(), "data": "!!not base64!!"},
    {**_arr(), "extra": 1},
    _arr(scalar=False),
    {"__float__": "0.5"},
    {"__float__": "nan", "x": 1},
    {"__tuple__": "abc"},
    {"__dict__": [[[1], 2]]},                              # an unhashable key
    {"__dict__": [[1]]},
    {"__dataclass__": "Popen", "fields": {}},
    {"__dataclass__": "Mixture", "fields": {"log_w": 1}},
    {"__tuple__": [], "__float__": "nan"},                 # two tags
    float("nan"),                                          # a bare NaN (JSON NaN)
]


@pytest.mark.parametrize("crafted", CRAFTED, ids=range(len(CRAFTED)))
def test_decode_refuses_everything_encode_does_not_make(crafted):
    with pytest.raises((ValueError, TypeError)):
        decode({"ok": [1, {"nested": crafted}]})


@pytest.mark.parametrize("bad", [object(), {1, 2}, np.array([object()]), b"bytes",
                                 np.array(["str"])])
def test_what_cannot_be_saved_fails_that_run_and_is_not_written(tmp_path, bad):
    with pytest.raises(TypeError):
        encode({"x": bad})
    study = run_study(functools.partial(_returns, value=bad), 2, 1, workers=1, progress=False,
                      checkpoint_dir=tmp_path, fingerprint=FP)
    assert [f["run"] for f in study.failures] == [0, 1]
    assert "result cannot be saved" in study.failures[0]["error"]
    assert completed_runs(tmp_path) == []


def _returns(i, seed_seq, value):
    return {"x": value}


# --- S1: pickles are never loaded; non-regular paths are refused without blocking -------
class _Exploit:
    def __init__(self, call):
        self.call = call

    def __reduce__(self):
        return self.call


def _pickles(marker: Path):
    return {
        "system": _Exploit((os.system, (f"touch {marker}",))),
        "exit": _Exploit((os._exit, (0,))),
        "sleep": _Exploit((__import__("time").sleep, (3600,))),
    }


@pytest.mark.parametrize("kind", ["system", "exit", "sleep"])
def test_an_old_pickled_run_file_is_refused_not_loaded(tmp_path, kind):
    ck, marker = tmp_path / "ck", tmp_path / "PWNED"
    _study(ck, run_indices=[0, 1])
    (ck / "run-000005.pkl").write_bytes(pickle.dumps(_pickles(marker)[kind]))
    before = sorted(p.name for p in ck.iterdir())
    CALLS.clear()
    with pytest.raises(GmflocError, match=r"older gmfloc \(pickle\); they are not read"):
        _study(ck)
    assert CALLS == [] and not marker.exists()
    assert sorted(p.name for p in ck.iterdir()) == before  # nothing deleted or written


@pytest.fixture
def alarm():
    """Fail instead of hanging: SIGALRM after 20 s."""
    def boom(*_):
        raise TimeoutError("blocked")

    old = signal.signal(signal.SIGALRM, boom)
    signal.alarm(20)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


@pytest.mark.parametrize("name", ["run-000003.json", "run-000003.pkl", "study.json"])
@pytest.mark.parametrize("what", ["fifo", "symlink", "directory"])
def test_a_path_that_is_not_a_regular_file_is_refused_without_blocking(tmp_path, alarm,
                                                                       name, what):
    ck = tmp_path / "ck"
    _study(ck, run_indices=[0])
    target = ck / name
    target.unlink(missing_ok=True)
    if what == "fifo":
        os.mkfifo(target)
    elif what == "symlink":
        target.symlink_to(run_file(ck, 0))
    else:
        target.mkdir()
    CALLS.clear()
    with pytest.raises(GmflocError, match=r"not a regular file|older gmfloc|in the way"):
        _study(ck)
    assert CALLS == []
    assert (target.is_fifo() or target.is_symlink() or target.is_dir())  # left alone


def test_read_regular_limits(tmp_path, alarm):
    p = tmp_path / "f"
    assert read_regular(p, 10) is None
    p.write_bytes(b"x" * 11)
    with pytest.raises(GmflocError, match="larger than 10 bytes"):
        read_regular(p, 10)
    os.mkfifo(tmp_path / "fifo")
    with pytest.raises(GmflocError, match="a FIFO"):
        read_regular(tmp_path / "fifo", 10)
    with pytest.raises(GmflocError, match="a device"):
        read_regular("/dev/zero", 10)


def test_an_oversized_run_file_is_re_run(tmp_path, monkeypatch):
    ck = tmp_path / "ck"
    _study(ck, run_indices=[0, 1])
    assert MAX_RECORD_BYTES >= 64 << 20
    monkeypatch.setattr(checkpoints, "MAX_RECORD_BYTES", 100)
    study = _study(ck)
    assert study.extra["discarded_run_files"] == [0, 1]


# --- S2: forged records ------------------------------------------------------------------
def _forge(body: dict, secret: bytes | None) -> bytes:
    raw = json.dumps(body, sort_keys=True, separators=(",", ":")).encode()
    mac = hmac.new(secret, raw, hashlib.sha256).hexdigest() if secret else "0" * 64
    return json.dumps({"format": "gmfloc-run/2", "mac": mac}).encode() + b"\n" + raw


def _body(ck: Path, i: int) -> dict:
    return json.loads(run_file(ck, i).read_bytes().split(b"\n", 1)[1])


def test_forged_run_records_are_refused(tmp_path):
    ck, other = tmp_path / "ck", tmp_path / "other"
    reference = _study(ck)
    run_study(_run, 6, 99, workers=1, progress=False, checkpoint_dir=other, fingerprint=FP)
    secret = bytes.fromhex((ck / ".secret").read_text())
    assert (ck / ".secret").stat().st_mode & 0o777 == 0o600
    good = run_file(ck, 0).read_bytes()
    fake = {**_body(ck, 1), "result": encode({"i": 1, "x": np.zeros(3)})}
    run_file(ck, 4).write_bytes(good)                         # run 0 relabelled as run 4
    run_file(ck, 1).write_bytes(_forge(fake, None))           # built without the secret
    run_file(ck, 2).write_bytes(_forge(fake | {"run": 2}, b"guessed secret"))
    run_file(ck, 3).write_bytes(run_file(other, 3).read_bytes())  # another study's run 3
    relabelled = {**_body(ck, 0), "run": 5}                   # run 0, relabelled, re-signed:
    run_file(ck, 5).write_bytes(_forge(relabelled, secret))   # the seed gives it away
    CALLS.clear()
    study = _study(ck)
    assert study.extra["discarded_run_files"] == [1, 2, 3, 4, 5] and CALLS == [1, 2, 3, 4, 5]
    for a, b in zip(study.results, reference.results, strict=True):
        _same(a, b)

    # what is not guaranteed: whoever reads .secret can sign a record of their own
    forged = {**_body(ck, 1), "result": encode({"i": 1, "x": np.zeros(3)})}
    run_file(ck, 1).write_bytes(_forge(forged, secret))
    assert _study(ck).results[1]["x"].tolist() == [0, 0, 0]


def test_a_new_manifest_gets_a_new_secret(tmp_path):
    ck = tmp_path / "ck"
    _study(ck)
    secret = (ck / ".secret").read_text()
    (ck / "study.json").unlink()  # the same study started afresh: its old runs are not read
    CALLS.clear()
    assert _study(ck).extra["resumed_runs"] == 0 and CALLS == list(range(6))
    assert (ck / ".secret").read_text() != secret


# --- D1: a run that cannot be written stops the study, the finished runs stay -------------
def test_a_full_disk_keeps_the_finished_runs(tmp_path, monkeypatch):
    ck = tmp_path / "ck"
    real, writes = checkpoints.atomic_bytes, []

    def full_after_three(path, data, durable=True):
        if Path(path).name.startswith("run-"):
            writes.append(path)
            if len(writes) > 3:
                raise OSError(errno.ENOSPC, "No space left on device")
        return real(path, data, durable)

    monkeypatch.setattr(checkpoints, "atomic_bytes", full_after_three)
    with pytest.raises(CheckpointWriteError, match=r"cannot write run 3.*No space left") as info:
        _study(ck)
    assert info.value.run == 3 and info.value.errno == errno.ENOSPC
    assert completed_runs(ck) == [0, 1, 2]
    assert not [p for p in ck.iterdir() if p.name.endswith(".tmp")]
    monkeypatch.setattr(checkpoints, "atomic_bytes", real)
    CALLS.clear()
    study = _study(ck)
    assert study.extra["resumed_runs"] == 3 and CALLS == [3, 4, 5]
    for a, b in zip(study.results, _study(tmp_path / "ref").results, strict=True):
        _same(a, b)


# --- D4: failed runs are retried -----------------------------------------------------------
@pytest.mark.parametrize("workers", [1, 2])
def test_a_transient_failure_is_retried_on_resume(tmp_path, workers):
    ck = tmp_path / "ck"
    run = functools.partial(_run, flaky=str(tmp_path / "flaked"))
    first = run_study(run, 4, 3, workers=workers, progress=False, checkpoint_dir=ck,
                      fingerprint=FP)
    assert [(f["run"], f["error"]) for f in first.failures] == [(2, "MemoryError: transient")]
    assert completed_runs(ck) == [0, 1, 3]  # the failure is not written
    again = run_study(run, 4, 3, workers=workers, progress=False, checkpoint_dir=ck,
                      fingerprint=FP)
    assert again.failures == [] and again.extra["resumed_runs"] == 3
    _same(again.results[2], _run(2, np.random.SeedSequence(3, spawn_key=(2,))))


# --- D2: the lock --------------------------------------------------------------------------
def test_the_lock_is_taken_first_and_re_entrant(tmp_path):
    ck = tmp_path / "ck"
    with locked(ck) as d, locked(ck):
        assert d == ck and (ck / ".lock").is_file()
        assert _study(ck).n_ok == 6  # the same process may nest it (a command, then run_study)
    r, w = os.pipe()
    r2, w2 = os.pipe()
    pid = os.fork()  # another process holds it
    if pid == 0:  # pragma: no cover - the child
        with locked(ck):
            os.write(w, b"x")
            os.read(r2, 1)
        os._exit(0)
    os.read(r, 1)
    try:
        with pytest.raises(CheckpointBusy, match="in use by another running study"):
            _study(ck)
        with pytest.raises(CheckpointBusy):
            locked(ck).__enter__()
    finally:
        os.write(w2, b"x")
        os.waitpid(pid, 0)
    assert _study(ck).extra["resumed_runs"] == 6


def test_at_most_max_runs():
    with pytest.raises(GmflocError, match=f"at most {MAX_RUNS}"):
        run_study(_run, MAX_RUNS + 1, 1, workers=1, progress=False)
