"""The Monte Carlo harness: seeding, ordering, back ends, failures, thread limits."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from gmfloc.errors import GmflocError
from gmfloc.studies.montecarlo import run_seed, run_study, seed_record

# --- run functions (module level: they must pickle to worker processes) ----------


def toy_run(run_index, seed_seq):
    rng = np.random.default_rng(seed_seq)
    return {"run": run_index, "x": rng.standard_normal(4)}


def flaky_run(run_index, seed_seq):
    if run_index == 2:
        raise ValueError("boom in run 2\nsecond line")
    return toy_run(run_index, seed_seq)


def blas_threads_run(run_index, seed_seq):
    from threadpoolctl import threadpool_info

    return {"threads": [d["num_threads"] for d in threadpool_info() if d["user_api"] == "blas"]}


def not_a_dict_run(run_index, seed_seq):
    return [run_index]


# --- seeds -------------------------------------------------------------------------


def test_run_seed_is_the_spawned_child():
    children = np.random.SeedSequence(42).spawn(6)
    for i, child in enumerate(children):
        mine = run_seed(42, i)
        assert np.array_equal(mine.generate_state(8), child.generate_state(8))
    rec = seed_record(run_seed(42, 3))
    assert rec == {"entropy": 42, "spawn_key": [3]}
    rebuilt = np.random.SeedSequence(rec["entropy"], spawn_key=tuple(rec["spawn_key"]))
    assert np.array_equal(rebuilt.generate_state(4), children[3].generate_state(4))


@pytest.mark.parametrize(
    "kwargs",
    [
        {"n_runs": 0},
        {"n_runs": -1},
        {"n_runs": 2.5},
        {"workers": 0},
        {"master_seed": -1},
        {"master_seed": "x"},
        {"run_indices": [5]},
    ],
)
def test_bad_arguments_raise_before_running(kwargs):
    args = {"n_runs": 3, "master_seed": 1, "workers": 1, "progress": False, **kwargs}
    with pytest.raises(GmflocError):
        run_study(toy_run, **args)


# --- back ends ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def serial():
    return run_study(toy_run, 5, master_seed=7, workers=1, progress=False)


def test_serial_results_ordered_and_reproducible(serial):
    assert serial.backend == "serial" and serial.failures == [] and serial.n_ok == 5
    assert [r["run"] for r in serial.results] == list(range(5))
    for i in range(5):  # any run re-run alone gives the same numbers
        alone = toy_run(i, run_seed(7, i))
        assert np.array_equal(alone["x"], serial.results[i]["x"])
    assert not np.array_equal(serial.results[0]["x"], serial.results[1]["x"])


def test_process_pool_matches_serial(serial):
    pooled = run_study(toy_run, 5, master_seed=7, workers=2, progress=False)
    assert pooled.backend == "processes" and pooled.workers == 2
    assert [r["run"] for r in pooled.results] == list(range(5))
    for a, b in zip(serial.results, pooled.results, strict=True):
        assert np.array_equal(a["x"], b["x"])


def test_subset_of_runs_keeps_their_seeds(serial):
    part = run_study(toy_run, 5, master_seed=7, workers=1, progress=False, run_indices=[3, 1])
    assert part.run_indices == [1, 3]
    assert part.results[0] is None and part.results[2] is None
    assert [i for i, _ in part.ok] == [1, 3]
    assert np.array_equal(part.results[3]["x"], serial.results[3]["x"])


@pytest.mark.parametrize("workers", [1, 2])
def test_a_failing_run_is_reported_and_the_others_kept(workers, serial):
    seen = []
    study = run_study(
        flaky_run, 5, master_seed=7, workers=workers, progress=False, on_failure=seen.append
    )
    assert study.n_ok == 4 and study.results[2] is None
    assert study.failures == [
        {
            "run": 2,
            "seed": {"entropy": 7, "spawn_key": [2]},
            "error": "ValueError: boom in run 2 second line",
        }
    ]
    assert seen == study.failures
    for i in (0, 1, 3, 4):
        assert np.array_equal(study.results[i]["x"], serial.results[i]["x"])


def test_a_run_returning_a_non_dict_fails_that_run():
    study = run_study(not_a_dict_run, 2, master_seed=0, workers=1, progress=False)
    assert study.n_ok == 0 and len(study.failures) == 2
    assert study.failures[0]["error"].startswith("TypeError: run_fn must return a dict")


@pytest.mark.parametrize("workers", [1, 2])
def test_blas_limited_to_one_thread(workers):
    study = run_study(blas_threads_run, 2, master_seed=0, workers=workers, progress=False)
    for r in study.results:
        assert all(t == 1 for t in r["threads"])


def test_progress_bar_on_stderr(capsys):
    run_study(toy_run, 3, master_seed=1, workers=1, progress=True, desc="toy")
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "toy" in captured.err and "3/3" in captured.err


# --- Dask ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def dask_address():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    )
    try:
        yield cluster.scheduler_address
    finally:
        cluster.close()


def test_dask_matches_local(dask_address, serial):
    study = run_study(flaky_run, 5, master_seed=7, scheduler=dask_address, progress=False)
    assert study.backend == "dask" and study.scheduler == dask_address
    assert [f["run"] for f in study.failures] == [2]
    for i in (0, 1, 3, 4):
        assert np.array_equal(study.results[i]["x"], serial.results[i]["x"])


def test_scheduler_without_distributed_is_a_one_line_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if not installed
    with pytest.raises(GmflocError, match="not installed") as info:
        run_study(lambda i, s: {}, 2, 0, scheduler="tcp://127.0.0.1:9", progress=False)
    assert "\n" not in str(info.value)


def test_unreachable_scheduler_is_a_one_line_error():
    pytest.importorskip("distributed")
    calls = []

    def run(i, s):  # never called
        calls.append(i)
        return {}

    with pytest.raises(GmflocError, match="cannot connect") as info:
        run_study(run, 2, 0, scheduler="tcp://127.0.0.1:9", progress=False, connect_timeout=1)
    assert "\n" not in str(info.value)
    assert calls == []
