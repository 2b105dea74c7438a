"""The commands' side of safe checkpoints: a pickle or a crafted manifest in ``OUT/.runs``,
a full disk, a second study started during the first one's start-up, a retried failure,
and the worker processes of a killed study."""

from __future__ import annotations

import errno
import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import gmfloc.studies.checkpoints as checkpoints
import gmfloc.studies.radio as radio
import gmfloc.studies.tricyclist as tri
from gmfloc.studies.checkpoints import completed_runs
from support import run_cli

SMALL = ["--filters", "pf,ekf", "--particles", "100", "--runs", "3", "--seed", "7",
         "--workers", "1", "--no-progress"]
RADIO = ["--scenario", "nlos", "--filters", "gmf,pf", "--particles", "100", "--runs", "2",
         "--seed", "4", "--workers", "1", "--no-progress"]
_REAL_TRI, _REAL_RADIO = tri.tricyclist_run, radio.radio_run
TIMES = ("time", "wall", "command")


def _strip(obj):
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items() if not any(t in k for t in TIMES)}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


def _one_error(rc, out, err, code=2):
    lines = err.strip().splitlines()
    assert rc == code and len(lines) == 1 and lines[0].startswith("gmfloc: error: "), (rc, err)
    assert out == "" and "Traceback" not in err
    return lines[0]


def _listing(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): (p.read_bytes() if p.is_file() else b"")
            for p in sorted(d.rglob("*"))}


def _stop_at(n, real):
    def run(run_index, seed_seq, **kw):
        if run_index == n:
            raise KeyboardInterrupt
        return real(run_index, seed_seq, **kw)
    return run


@pytest.fixture
def interrupted_tricyclist(tmp_path, monkeypatch):
    """``OUT`` of a tricyclist study (SMALL) interrupted after run 0."""
    out = tmp_path / "res"
    monkeypatch.setattr(tri, "tricyclist_run", _stop_at(1, _REAL_TRI))
    assert run_cli(["tricyclist", *SMALL, "--out", out])[0] == 130
    monkeypatch.setattr(tri, "tricyclist_run", _REAL_TRI)
    assert completed_runs(out / ".runs") == [0]
    return out


# --- S1: a pickle in the checkpoint directory ----------------------------------------------
class _Exploit:
    def __init__(self, call):
        self.call = call

    def __reduce__(self):
        return self.call


@pytest.mark.parametrize("call", ["system", "exit"])
def test_resume_refuses_a_pickled_run_file_without_loading_it(interrupted_tricyclist,
                                                              tmp_path, call):
    out, marker = interrupted_tricyclist, tmp_path / "PWNED"
    evil = {"system": (os.system, (f"touch {marker}",)), "exit": (sys.exit, (0,))}[call]
    (out / ".runs" / "run-000005.pkl").write_bytes(pickle.dumps(_Exploit(evil)))
    before = _listing(out)
    line = _one_error(*run_cli(["tricyclist", "--resume", out, "--no-progress"]))
    assert f"checkpoint {out / '.runs'} holds run files of an older gmfloc (pickle); they " \
           f"are not read — delete {out / '.runs'} and start again" in line
    assert not marker.exists() and _listing(out) == before  # nothing run, written, deleted


def test_bench_resume_refuses_a_pickled_run_file(tmp_path, monkeypatch):
    out = tmp_path / "res"
    monkeypatch.setattr(radio, "radio_run", _stop_at(1, _REAL_RADIO))
    assert run_cli(["radio", "bench", *RADIO, "--out", out])[0] == 130
    monkeypatch.setattr(radio, "radio_run", _REAL_RADIO)
    os.mkfifo(out / ".runs" / "nlos" / "run-000001.pkl")  # nor a FIFO, which would block
    line = _one_error(*run_cli(["radio", "bench", "--resume", out, "--no-progress"]))
    assert "older gmfloc (pickle)" in line


# --- a crafted study.json ----------------------------------------------------------------
GOOD = {"format": "gmfloc-study-checkpoint/2", "n_runs": 3, "master_seed": 7, "meta": {},
        "fingerprint": {"benchmark": "tricyclist", "filters": ["pf"], "particles": 100,
                        "options": {"pf": {}}, "gmfloc_version": "0"}}
CRAFTED = [
    ({"fingerprint": {**GOOD["fingerprint"], "filters": [["pf"]]}}, "bad 'filters'"),
    ({"fingerprint": {**GOOD["fingerprint"], "filters": []}}, "bad 'filters'"),
    ({"fingerprint": {**GOOD["fingerprint"], "options": {"pf": 5}}}, "bad 'options'"),
    ({"fingerprint": {**GOOD["fingerprint"], "options": {"pf": {"ess_threshold": [1]}}}},
     "ess_threshold"),
    ({"fingerprint": {**GOOD["fingerprint"], "filters": ["rm -rf"]}}, "unknown filter"),
    ({"fingerprint": {**GOOD["fingerprint"], "particles": 10**12}}, "bad 'particles'"),
    ({"fingerprint": {**GOOD["fingerprint"], "particles": True}}, "bad or missing 'particles'"),
    ({"n_runs": 10**7}, "bad 'runs'"),
    ({"n_runs": 0}, "bad 'runs'"),
    ({"master_seed": -1}, "bad 'seed'"),
    ({"master_seed": 2**200}, "bad 'seed'"),
    ({"fingerprint": []}, "bad or missing 'fingerprint'"),
    ({"format": "gmfloc-study-checkpoint/1"}, "not a checkpoint of this gmfloc"),
]


@pytest.mark.parametrize(("change", "needle"), CRAFTED, ids=range(len(CRAFTED)))
def test_a_crafted_manifest_is_one_error_line_and_nothing_written(tmp_path, change, needle):
    ck = tmp_path / "res" / ".runs"
    ck.mkdir(parents=True)
    (ck / "study.json").write_text(json.dumps({**GOOD, **change}))
    (ck / ".lock").touch()
    before = _listing(tmp_path)
    line = _one_error(*run_cli(["tricyclist", "--resume", tmp_path / "res", "--no-progress"]))
    assert needle in line, line
    assert _listing(tmp_path) == before


def test_the_good_manifest_of_the_crafted_ones_resumes(tmp_path):
    ck = tmp_path / "res" / ".runs"
    ck.mkdir(parents=True)
    fp = {**tri.study_fingerprint(["pf"], 100, tri.validate_setup(["pf"], 100, {}))}
    (ck / "study.json").write_text(json.dumps({**GOOD, "fingerprint": fp}))
    rc, _, err = run_cli(["tricyclist", "--resume", tmp_path / "res", "--workers", "1",
                          "--no-progress"])
    assert rc == 0, err


BENCH_CRAFTED = [
    ({"scenarios": [["nlos"]]}, "bad 'scenarios'"),
    ({"scenarios": ["/etc/passwd"]}, "scenario"),
    ({"runs": 10**7}, "bad 'runs'"),
    ({"options": {"gmf": 1}}, "bad 'options'"),
    ({"model_params": {"sigma": "x"}}, "model"),
]


@pytest.mark.parametrize(("change", "needle"), BENCH_CRAFTED, ids=range(len(BENCH_CRAFTED)))
def test_a_crafted_bench_manifest_is_one_error_line(tmp_path, change, needle):
    ck = tmp_path / "res" / ".runs"
    ck.mkdir(parents=True)
    config = {"benchmark": "radio", "scenarios": ["nlos"], "filters": ["gmf"], "particles": 50,
              "runs": 2, "seed": 1, "options": {}, "model_params": {}, **change}
    (ck / "bench.json").write_text(json.dumps({"format": "gmfloc-radio-bench/1",
                                               "config": config}))
    (ck / ".lock").touch()
    before = _listing(tmp_path)
    line = _one_error(*run_cli(["radio", "bench", "--resume", tmp_path / "res",
                                "--no-progress"]))
    assert needle in line, line
    assert _listing(tmp_path) == before


# --- D1: a full disk ----------------------------------------------------------------------
@pytest.fixture
def tiny_disk(tmp_path):
    """A 40 KiB tmpfs (skipped where mounting is not permitted)."""
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    if shutil.which("mount") is None or os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=40k", "tmpfs", str(mnt)],
                          capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs: {done.stderr.decode().strip()}")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], check=False)


def test_a_full_disk_keeps_the_finished_runs_and_says_how_to_go_on(tiny_disk, tmp_path):
    args = ["--filters", "ekf", "--particles", "10", "--runs", "12", "--seed", "5",
            "--workers", "1", "--no-progress"]
    out = tiny_disk / "study"
    line = _one_error(*run_cli(["tricyclist", *args, "--out", out]), code=1)
    kept = completed_runs(out / ".runs")
    assert 2 <= len(kept) < 12 and kept == list(range(len(kept)))
    assert f"cannot write run {len(kept)}" in line and "No space left on device" in line
    assert f"{len(kept)} finished runs kept in {out / '.runs'}: free space and run " \
           f"'gmfloc tricyclist --resume {out}'" in line
    moved = tmp_path / "moved"  # "free space": resume it where there is some
    shutil.copytree(out, moved)
    rc, _, err = run_cli(["tricyclist", "--resume", moved, "--workers", "1", "--no-progress"])
    assert rc == 0, err
    assert run_cli(["tricyclist", *args, "--out", tmp_path / "ref"])[0] == 0
    resumed = json.loads((moved / "results.json").read_text())
    assert _strip(resumed) == _strip(json.loads((tmp_path / "ref" / "results.json").read_text()))


def test_a_bench_that_cannot_write_a_run_keeps_the_others(tmp_path, monkeypatch):
    real = checkpoints.atomic_bytes

    def full(path, data, durable=True):
        if Path(path).name == "run-000001.json":
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(path, data, durable)

    out = tmp_path / "res"
    monkeypatch.setattr(checkpoints, "atomic_bytes", full)
    args = [*RADIO, "--filters", "pf", "--particles", "30"]
    line = _one_error(*run_cli(["radio", "bench", *args, "--out", out]), code=1)
    assert "cannot write run 1" in line and f"'gmfloc radio bench --resume {out}'" in line
    assert completed_runs(out / ".runs" / "nlos") == [0]
    monkeypatch.setattr(checkpoints, "atomic_bytes", real)
    rc, _, err = run_cli(["radio", "bench", "--resume", out, "--workers", "1", "--no-progress"])
    assert rc == 0, err


# --- D4: a failure is retried on --resume ----------------------------------------------------
def test_a_transient_failure_is_retried_by_resume(tmp_path, monkeypatch):
    flaked = []

    def flaky(run_index, seed_seq, **kw):
        if run_index == 1 and not flaked:
            flaked.append(1)
            raise MemoryError("transient")
        if run_index == 2:
            raise KeyboardInterrupt
        return _REAL_TRI(run_index, seed_seq, **kw)

    out = tmp_path / "res"
    monkeypatch.setattr(tri, "tricyclist_run", flaky)
    assert run_cli(["tricyclist", *SMALL, "--out", out])[0] == 130
    assert completed_runs(out / ".runs") == [0]  # run 1 failed: not written
    monkeypatch.setattr(tri, "tricyclist_run", _REAL_TRI)
    rc, _, err = run_cli(["tricyclist", "--resume", out, "--workers", "1", "--no-progress"])
    assert rc == 0 and "failed" not in err, err
    assert run_cli(["tricyclist", *SMALL, "--out", tmp_path / "ref"])[0] == 0
    resumed = json.loads((out / "results.json").read_text())
    assert resumed["n_runs_ok"] == 3
    assert _strip(resumed) == _strip(json.loads((tmp_path / "ref" / "results.json").read_text()))


# --- D2: a second study during the first one's start-up ------------------------------------
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
       "PYTHONPATH": os.pathsep.join([str(Path(checkpoints.__file__).parents[2]),
                                      os.environ.get("PYTHONPATH", "")])}
SLOW_START = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    import gmfloc.studies.checkpoints as c
    real = c.atomic_bytes
    def slow(path, data, durable=True):
        if Path(path).name == "study.json":
            time.sleep(2)  # the first study's start-up, slowed down
        return real(path, data, durable)
    c.atomic_bytes = slow
    from gmfloc.cli.main import main
    sys.exit(main(sys.argv[1:]))
""")


def test_a_study_started_during_another_ones_start_up_touches_nothing(tmp_path):
    out = tmp_path / "res"
    first = subprocess.Popen([sys.executable, "-c", SLOW_START, "tricyclist", *SMALL,
                              "--out", str(out)], env=ENV, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while not (out / ".runs" / ".lock").exists():
            assert first.poll() is None and time.monotonic() < deadline
            time.sleep(0.01)
        assert not (out / ".runs" / "study.json").exists()  # still starting up
        before = _listing(out)
        line = _one_error(*run_cli(["tricyclist", *SMALL, "--out", out]))
        assert "is in use by another running study" in line
        line = _one_error(*run_cli(["tricyclist", "--resume", out]))
        assert "is in use by another running study" in line
        assert _listing(out) == before
        assert first.wait(120) == 0, first.stderr.read().decode()
    finally:
        if first.poll() is None:  # pragma: no cover - only when an assertion failed
            first.kill()
            first.wait()
        first.stderr.close()
    assert (out / "results.json").is_file() and not (out / ".runs").exists()


# --- H2: the workers of a killed study -----------------------------------------------------
def _descendants(pid: int) -> set[int]:
    children: dict[int, list[int]] = {}
    for p in os.listdir("/proc"):
        if p.isdigit():
            try:
                ppid = int(Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(p))
    out, todo = set(), [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            out.add(c)
            todo.append(c)
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


SLEEPY = textwrap.dedent("""
    import sys, time
    from gmfloc.studies.montecarlo import run_study
    import sleepy
    run_study(sleepy.run, 4, 1, workers=2, progress=False)
""")


def _kill_and_check(proc, sig, ready) -> None:
    try:
        deadline = time.monotonic() + 90
        while True:
            kids = _descendants(proc.pid)
            if ready(kids):
                break
            assert proc.poll() is None and time.monotonic() < deadline, "no workers started"
            time.sleep(0.05)
        os.kill(proc.pid, sig)
        proc.wait(30)
        deadline = time.monotonic() + 15
        while any(_alive(k) for k in kids) and time.monotonic() < deadline:
            time.sleep(0.05)
        left = [k for k in kids if _alive(k)]
        assert not left, [Path(f"/proc/{k}/cmdline").read_bytes()[:80] for k in left]
    finally:
        for k in _descendants(proc.pid) if proc.poll() is None else ():
            os.kill(k, signal.SIGKILL)  # pragma: no cover - only when an assertion failed
        if proc.poll() is None:  # pragma: no cover
            proc.kill()
            proc.wait()


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_the_workers_of_a_killed_study_exit(tmp_path, sig):
    (tmp_path / "sleepy.py").write_text(
        "import time\n\ndef run(i, seed):\n    time.sleep(600)\n    return {}\n")
    env = {**ENV, "PYTHONPATH": os.pathsep.join([str(tmp_path), ENV["PYTHONPATH"]])}
    proc = subprocess.Popen([sys.executable, "-c", SLEEPY], env=env, cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    # the resource tracker, the forkserver and its two workers
    _kill_and_check(proc, sig, lambda kids: len(kids) >= 4)


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_the_workers_of_a_killed_tricyclist_command_exit(tmp_path, sig):
    out = tmp_path / "pw"
    code = "import sys; from gmfloc.cli.main import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.Popen(
        [sys.executable, "-c", code, "tricyclist", "--filters", "pf", "--particles", "2000",
         "--runs", "40", "--workers", "2", "--no-progress", "--out", str(out)],
        env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _kill_and_check(proc, sig, lambda kids: len(completed_runs(out / ".runs")) >= 2)
    assert 2 <= len(completed_runs(out / ".runs")) < 40
