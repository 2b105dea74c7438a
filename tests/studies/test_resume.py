"""Crash-safe studies: checkpointed runs, ``--resume``, and a study killed with SIGKILL."""

from __future__ import annotations

import functools
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import gmfloc.studies.radio as radio
import gmfloc.studies.tricyclist as tri
from gmfloc.errors import GmflocError
from gmfloc.studies.checkpoints import MANIFEST, completed_runs, run_file
from gmfloc.studies.montecarlo import run_study
from support import run_cli

# --- library level ---------------------------------------------------------------------
CALLS: list[int] = []  # the runs executed in this process (serial back end)


def _run(i: int, seed_seq: np.random.SeedSequence, stop_at: int | None = None,
         die_at: int | None = None) -> dict:
    if i == stop_at:
        raise KeyboardInterrupt
    if i == die_at:
        os._exit(3)  # a worker process that dies
    CALLS.append(i)
    if i == 5:
        raise ValueError("run 5 always fails")
    rng = np.random.default_rng(seed_seq)
    return {"i": i, "x": rng.normal(size=4), "k": np.arange(i), "v": float(rng.random())}


def _same_study(a, b) -> None:
    """Same results (arrays exactly), failures, indices and back end; times aside."""
    assert (a.n_runs, a.master_seed, a.run_indices) == (b.n_runs, b.master_seed, b.run_indices)
    assert (a.backend, a.workers) == (b.backend, b.workers)
    assert a.failures == b.failures
    assert len(a.results) == len(b.results)
    for ra, rb in zip(a.results, b.results, strict=True):
        assert (ra is None) == (rb is None)
        if ra is None:
            continue
        assert set(ra) == set(rb)
        for key in ra:
            if isinstance(ra[key], np.ndarray):
                assert ra[key].dtype == rb[key].dtype and np.array_equal(ra[key], rb[key])
            else:
                assert ra[key] == rb[key]


FP = {"benchmark": "toy", "particles": 100, "options": {"a": [1, 2.5]}}


@pytest.fixture(scope="module")
def reference():
    """The uninterrupted 8-run study, no checkpoint."""
    return run_study(_run, 8, 11, workers=1, progress=False)


def _files(d: Path) -> set[str]:
    return {p.name for p in d.iterdir()}


@pytest.mark.parametrize("resume_workers", [1, 2])
def test_an_interrupted_study_resumes_to_the_uninterrupted_result(
    tmp_path, reference, resume_workers
):
    ck = tmp_path / "ck"
    CALLS.clear()
    with pytest.raises(KeyboardInterrupt):
        run_study(functools.partial(_run, stop_at=3), 8, 11, workers=1, progress=False,
                  checkpoint_dir=ck, fingerprint=FP)
    assert CALLS == [0, 1, 2]
    assert completed_runs(ck) == [0, 1, 2]
    assert _files(ck) == {MANIFEST, ".lock", ".secret", "run-000000.json", "run-000001.json",
                          "run-000002.json"}  # no temporary file left
    manifest = json.loads((ck / MANIFEST).read_text())
    assert (manifest["n_runs"], manifest["master_seed"], manifest["fingerprint"]) == (8, 11, FP)

    CALLS.clear()
    seen = []
    study = run_study(_run, 8, 11, workers=resume_workers, progress=False, checkpoint_dir=ck,
                      fingerprint=FP, on_failure=seen.append)
    if resume_workers == 1:
        assert CALLS == [3, 4, 5, 6, 7]  # runs 0-2 loaded, not re-run
        _same_study(study, reference)
    else:
        assert CALLS == [] and study.backend == "processes"  # the rest ran in the pool
        assert [r["run"] for r in study.failures] == [5]
        _same_study(study, run_study(_run, 8, 11, workers=2, progress=False))
    assert study.extra["resumed_runs"] == 3 and study.extra["discarded_run_files"] == []
    assert seen == study.failures == reference.failures
    assert completed_runs(ck) == [0, 1, 2, 3, 4, 6, 7]  # the failure (run 5) is not written

    CALLS.clear()  # a finished study: everything loads, only the failed run is retried
    again = run_study(_run, 8, 11, workers=1, progress=False, checkpoint_dir=ck, fingerprint=FP)
    assert CALLS == [5] and again.extra["resumed_runs"] == 7
    _same_study(again, reference)


def test_a_checkpointed_study_equals_a_plain_one(tmp_path, reference):
    study = run_study(_run, 8, 11, workers=1, progress=False, checkpoint_dir=tmp_path / "ck",
                      fingerprint=FP)
    _same_study(study, reference)
    assert study.extra["resumed_runs"] == 0 and reference.extra["resumed_runs"] == 0


@pytest.mark.parametrize(
    ("change", "needles"),
    [
        ({"fingerprint": {**FP, "particles": 200}}, ["fingerprint.particles", "100", "200"]),
        ({"fingerprint": {**FP, "options": {"a": [1, 3]}}}, ["fingerprint.options.a"]),
        ({"fingerprint": None}, ["fingerprint"]),
        ({"n_runs": 9}, ["n_runs", "8", "9"]),
        ({"master_seed": 12}, ["master_seed", "11", "12"]),
    ],
)
def test_a_checkpoint_of_another_study_is_refused(tmp_path, change, needles):
    ck = tmp_path / "ck"
    run_study(_run, 8, 11, workers=1, progress=False, run_indices=[0, 1], checkpoint_dir=ck,
              fingerprint=FP)
    kw = {"n_runs": 8, "master_seed": 11, "fingerprint": FP, **change}
    CALLS.clear()
    with pytest.raises(GmflocError) as info:
        run_study(_run, kw["n_runs"], kw["master_seed"], workers=1, progress=False,
                  checkpoint_dir=ck, fingerprint=kw["fingerprint"])
    msg = str(info.value)
    assert "different study" in msg and "\n" not in msg
    assert all(n in msg for n in needles), msg
    assert CALLS == []  # refused before any run
    assert completed_runs(ck) == [0, 1]


def test_unusable_run_files_are_re_run(tmp_path, reference):
    ck, other = tmp_path / "ck", tmp_path / "other"
    run_study(_run, 8, 11, workers=1, progress=False, checkpoint_dir=ck, fingerprint=FP)
    run_study(_run, 8, 12, workers=1, progress=False, run_indices=[4], checkpoint_dir=other,
              fingerprint=FP)
    data = run_file(ck, 2).read_bytes()
    run_file(ck, 2).write_bytes(data[: len(data) // 2])  # truncated
    run_file(ck, 3).write_bytes(b"garbage, not JSON")
    run_file(ck, 4).write_bytes(run_file(other, 4).read_bytes())  # another study's run 4
    run_file(ck, 6).write_bytes(run_file(ck, 7).read_bytes())  # run 7's record under run 6
    run_file(ck, 7).write_text('{"hello": "world"}')
    stale = ck / ".run-000001.json.4242.deadbeef.tmp"  # left by a crash mid-write
    stale.write_bytes(b"half a record")
    CALLS.clear()
    study = run_study(_run, 8, 11, workers=1, progress=False, checkpoint_dir=ck, fingerprint=FP)
    assert CALLS == [2, 3, 4, 5, 6, 7]  # and run 5, a failure: retried
    assert study.extra["discarded_run_files"] == [2, 3, 4, 6, 7]
    assert study.extra["resumed_runs"] == 2  # runs 0 and 1
    _same_study(study, reference)
    assert not stale.exists()
    assert not [p for p in ck.iterdir() if p.name.endswith(".tmp")]


def test_a_worker_that_dies_is_not_checkpointed(tmp_path, reference):
    ck = tmp_path / "ck"
    lost = run_study(functools.partial(_run, die_at=1), 4, 11, workers=2, progress=False,
                     checkpoint_dir=ck, fingerprint=FP)
    assert 1 in [f["run"] for f in lost.failures]
    lost_runs = {f["run"] for f in lost.failures}
    assert 1 not in completed_runs(ck)
    assert set(completed_runs(ck)) == set(range(4)) - lost_runs  # the lost runs: not written
    study = run_study(_run, 4, 11, workers=2, progress=False, checkpoint_dir=ck,
                      fingerprint=FP)
    assert study.failures == [] and study.extra["resumed_runs"] == 4 - len(lost_runs)
    assert study.extra["discarded_run_files"] == []
    for i in range(4):
        assert np.array_equal(study.results[i]["x"], reference.results[i]["x"])


def test_resume_on_dask(tmp_path, reference):
    distributed = pytest.importorskip("distributed")
    ck = tmp_path / "ck"
    with pytest.raises(KeyboardInterrupt):
        run_study(functools.partial(_run, stop_at=3), 8, 11, workers=1, progress=False,
                  checkpoint_dir=ck, fingerprint=FP)
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        CALLS.clear()
        study = run_study(_run, 8, 11, scheduler=cluster.scheduler_address, progress=False,
                          checkpoint_dir=ck, fingerprint=FP)
    assert sorted(CALLS) == [3, 4, 5, 6, 7]  # in-process Dask workers: runs 0-2 not re-run
    assert study.backend == "dask" and study.extra["resumed_runs"] == 3
    assert study.failures == reference.failures
    for a, b in zip(study.results, reference.results, strict=True):
        assert (a is None and b is None) or np.array_equal(a["x"], b["x"])
    assert completed_runs(ck) == [0, 1, 2, 3, 4, 6, 7]


def test_a_checkpoint_in_use_is_refused(tmp_path):
    fcntl = pytest.importorskip("fcntl")
    ck = tmp_path / "ck"
    ck.mkdir()
    with open(ck / ".lock", "a+b") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(GmflocError, match="in use by another running study"):
            run_study(_run, 2, 11, workers=1, progress=False, checkpoint_dir=ck,
                      fingerprint=FP)
    assert run_study(_run, 2, 11, workers=1, progress=False, checkpoint_dir=ck,
                     fingerprint=FP).n_ok == 2


def test_a_fingerprint_must_be_json_able(tmp_path):
    with pytest.raises(GmflocError, match="fingerprint"):
        run_study(_run, 2, 11, workers=1, progress=False, checkpoint_dir=tmp_path / "ck",
                  fingerprint={"f": object()})


# --- the command line ----------------------------------------------------------------
TIMING = re.compile(r"time|wall")


def _strip(obj):
    """A report without its measured times and its command line."""
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items() if not TIMING.search(k) and k != "command"}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


_main = run_cli  # conftest: main(argv) with stdout/stderr captured


def _usage_error(argv, *needles):
    rc, out, err = _main(argv)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("gmfloc: error: "), (rc, err)
    assert out == "" and "Traceback" not in err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def _results(d: Path) -> dict:
    return json.loads((d / "results.json").read_text())


KILL_ARGS = ["--filters", "pf,ekf", "--particles", "200", "--runs", "10", "--seed", "3",
             "--workers", "1", "--no-progress"]


def test_a_study_killed_with_sigkill_resumes_to_the_uninterrupted_results(tmp_path):
    out, ref = tmp_path / "killed", tmp_path / "ref"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    code = "import sys; from gmfloc.cli.main import main; sys.exit(main())"
    proc = subprocess.Popen(
        [sys.executable, "-c", code, "tricyclist", *KILL_ARGS, "--out", str(out)],
        env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )
    ck = out / ".runs"
    try:
        deadline = time.monotonic() + 120
        while len(completed_runs(ck)) < 2:
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "no run finished in 120 s"
            time.sleep(0.005)
        assert proc.poll() is None, "the study finished before it could be killed"
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:  # pragma: no cover - only when an assertion failed
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(30)
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    done = completed_runs(ck)
    assert 2 <= len(done) < 10 and not (out / "results.json").exists()
    for i in done:  # every run file there is complete (written by rename): two JSON lines
        head, body = run_file(ck, i).read_bytes().split(b"\n")
        assert json.loads(head)["format"] == "gmfloc-run/2" and json.loads(body)["run"] == i
    leftovers = {p.name for p in ck.iterdir()} - {MANIFEST, ".lock", ".secret"}
    assert all(re.fullmatch(r"run-\d{6}\.json|\.run-\d{6}\.json\..*\.tmp", n)
               for n in leftovers)

    rc, _, err = _main(["tricyclist", "--resume", out, "--workers", "1", "--no-progress"])
    assert rc == 0, err
    rc, _, err = _main(["tricyclist", *KILL_ARGS, "--out", ref])
    assert rc == 0, err
    resumed, uninterrupted = _results(out), _results(ref)
    assert _strip(resumed) == _strip(uninterrupted)
    assert resumed["n_runs_ok"] == 10
    assert resumed["config"]["command"] == uninterrupted["config"]["command"].replace(
        str(ref), str(out))  # the study's own command line, kept in the manifest
    assert not ck.exists()  # deleted once the results are written
    assert {p.name for p in out.iterdir()} == {"results.json", "table.md", "rmse.png",
                                               "nees.png"}
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]


SMALL = ["--filters", "pf,ekf", "--particles", "100", "--runs", "3", "--seed", "7",
         "--workers", "1", "--no-progress"]


def _interrupting(run_index, seed_seq, **kw):
    if run_index == 1:
        raise KeyboardInterrupt
    return _REAL_TRI(run_index, seed_seq, **kw)


_REAL_TRI = tri.tricyclist_run


def test_tricyclist_interrupt_refusals_and_resume(tmp_path, monkeypatch):
    out, ref = tmp_path / "res", tmp_path / "ref"
    monkeypatch.setattr(tri, "tricyclist_run", _interrupting)
    rc, _, err = _main(["tricyclist", *SMALL, "--out", out])
    assert rc == 130
    assert err.strip().splitlines() == [
        f"gmfloc: error: interrupted; 1 finished run kept in {out / '.runs'}: continue "
        f"with 'gmfloc tricyclist --resume {out}'"
    ]
    monkeypatch.setattr(tri, "tricyclist_run", _REAL_TRI)
    assert completed_runs(out / ".runs") == [0]

    # a new study over the unfinished one, options that differ from the saved ones
    _usage_error(["tricyclist", *SMALL, "--out", out], "unfinished tricyclist study",
                 f"--resume {out}")
    _usage_error(["tricyclist", "--resume", out, "--particles", "200"],
                 "--particles 200 (the study's: 100)", "conflicts")
    _usage_error(["tricyclist", "--resume", out, "--filters", "pf", "--runs", "4"],
                 "--filters pf", "--runs 4", "conflict with")
    _usage_error(["tricyclist", "--resume", out, "--option", "pf.ess_threshold=0.5"],
                 "--option pf.ess_threshold=0.5")
    _usage_error(["tricyclist", "--resume", out, "--seed", "8"], "--seed 8")
    _usage_error(["tricyclist", "--resume", out, "--out", tmp_path / "elsewhere"], "--out")
    _usage_error(["radio", "bench", "--resume", out], "no radio study",
                 f"gmfloc tricyclist --resume {out}")
    assert completed_runs(out / ".runs") == [0]

    # the saved values given again, and the options that do not change the results
    rc, printed, err = _main(["tricyclist", "--resume", out, "--particles", "100",
                              "--filters", "pf,ekf", "--out", out, "--workers", "2", "--json"])
    assert rc == 0, err
    assert "resuming" in err and "1 of 3 runs done" in err
    rc, _, err = _main(["tricyclist", *SMALL, "--out", ref])
    assert rc == 0, err
    report, uninterrupted = _results(out), _results(ref)
    assert json.loads(printed) == report
    c = report["config"]  # this invocation's back end; the results do not depend on it
    assert (c["workers"], c["workers_used"], c["backend"]) == (2, 2, "processes")
    for key in ("workers", "workers_used", "backend"):
        c[key] = uninterrupted["config"][key]
    assert _strip(report) == _strip(uninterrupted)
    assert not (out / ".runs").exists()


@pytest.mark.parametrize("command", [["tricyclist"], ["radio", "bench"], ["demo"]])
def test_resume_of_a_directory_without_a_study(command, tmp_path):
    missing = tmp_path / "missing"
    _usage_error([*command, "--resume", missing], f"--resume: {missing} has no study to resume",
                 "no such directory")
    empty = tmp_path / "empty"
    empty.mkdir()
    _usage_error([*command, "--resume", empty], f"--resume: {empty} has no study to resume")
    bad = tmp_path / "bad"
    (bad / ".runs").mkdir(parents=True)
    name = "study.json" if command == ["tricyclist"] else "bench.json"
    (bad / ".runs" / name).write_text("{not json")
    _usage_error([*command, "--resume", bad], "not valid JSON")
    (bad / ".runs" / name).write_text('{"n_runs": "many"}')
    _usage_error([*command, "--resume", bad], "not a usable study manifest")
    assert not missing.exists() and sorted(_files(empty)) == []


def test_all_runs_failing_leaves_no_checkpoint(tmp_path, monkeypatch):
    def failing(run_index, seed_seq, **kw):
        raise RuntimeError("no")

    monkeypatch.setattr(tri, "tricyclist_run", failing)
    out = tmp_path / "a" / "b"
    rc, _, err = _main(["tricyclist", *SMALL, "--out", out])
    assert rc == 1 and "nothing written" in err
    assert not (tmp_path / "a").exists()


# --- radio bench ------------------------------------------------------------------------
RADIO = ["--scenario", "nlos", "--filters", "gmf,pf", "--particles", "100", "--runs", "2",
         "--seed", "4", "--workers", "1", "--no-progress"]
_REAL_RADIO = radio.radio_run


def _radio_interrupting(run_index, seed_seq, **kw):
    if run_index == 1:
        raise KeyboardInterrupt
    return _REAL_RADIO(run_index, seed_seq, **kw)


def test_radio_bench_interrupt_and_resume(tmp_path, monkeypatch):
    out = tmp_path / "res"
    monkeypatch.setattr(radio, "radio_run", _radio_interrupting)
    rc, _, err = _main(["radio", "bench", *RADIO, "--out", out])
    assert rc == 130 and f"'gmfloc radio bench --resume {out}'" in err
    monkeypatch.setattr(radio, "radio_run", _REAL_RADIO)
    assert completed_runs(out / ".runs" / "nlos") == [0]
    assert (out / ".runs" / "bench.json").is_file()

    _usage_error(["radio", "bench", "--resume", out, "--scenario", "los"], "--scenario los")
    _usage_error(["radio", "bench", "--resume", out, "--particles", "50", "--runs", "3"],
                 "--particles 50", "--runs 3")
    _usage_error(["radio", "bench", *RADIO, "--out", out], "unfinished radio study")
    _usage_error(["tricyclist", "--resume", out], "no tricyclist study",
                 f"gmfloc radio bench --resume {out}")

    rc, _, err = _main(["radio", "bench", "--resume", out, "--workers", "1", "--no-progress"])
    assert rc == 0, err
    # the uninterrupted study, without the figures (the CLI's own writing is tested above)
    report, _ = radio.run_radio_bench(["nlos"], ["gmf", "pf"], n_particles=100, n_runs=2,
                                      seed=4, workers=1, progress=False)
    resumed, uninterrupted = _results(out), json.loads(json.dumps(report))
    assert _strip(resumed) == _strip(uninterrupted)
    assert resumed["scenarios"]["nlos"]["n_runs_ok"] == 2
    assert not (out / ".runs").exists()
    assert (out / "nlos_beliefs.png").is_file()  # run 0's capture came from the checkpoint


def test_radio_bench_needs_out_or_resume(tmp_path):
    _usage_error(["radio", "bench", *RADIO], "--out", "--resume")


def test_interrupt_before_any_run_finished_leaves_nothing(tmp_path, monkeypatch):
    def interrupting(run_index, seed_seq, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(tri, "tricyclist_run", interrupting)
    out = tmp_path / "res"
    rc, _, err = _main(["tricyclist", *SMALL, "--out", out])
    assert rc == 130 and err.strip() == "gmfloc: error: interrupted"
    assert not out.exists()


def test_tricyclist_bound_survives_an_interruption(tmp_path, monkeypatch):
    """A study started with --bound keeps it when resumed; --bound may also be added by
    the resume (the runs do not depend on it)."""
    monkeypatch.setattr(tri, "BOUND_TRAJECTORIES", 20)
    for first, again in ((["--bound"], []), ([], ["--bound"])):
        out = tmp_path / f"res{len(first)}"
        monkeypatch.setattr(tri, "tricyclist_run", _interrupting)
        rc, _, _ = _main(["tricyclist", *SMALL, "--out", out, *first])
        assert rc == 130
        monkeypatch.setattr(tri, "tricyclist_run", _REAL_TRI)
        rc, _, err = _main(["tricyclist", "--resume", out, *again])
        assert rc == 0, err
        report = _results(out)
        assert report["bound"]["trajectories"] == 20 and report["bound"]["terminal_m"] > 0
        assert "× bound" in (out / "table.md").read_text()
