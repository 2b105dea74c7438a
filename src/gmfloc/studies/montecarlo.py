"""A benchmark-agnostic Monte Carlo harness: M independent runs, in parallel.

A study is a picklable *run function* ``run_fn(run_index, seed_seq) -> dict``
called once per run. Run ``i`` gets its own :class:`numpy.random.SeedSequence`,
the ``i``-th child of the master seed (:func:`run_seed`), so any run can be
re-run alone::

    from gmfloc.studies.montecarlo import run_study, run_seed

    study = run_study(my_run, n_runs=100, master_seed=42, workers=4)
    study.results          # [dict | None] ordered by run index (None: the run failed)
    study.failures         # [{"run": i, "seed": {...}, "error": "Type: message"}]
    my_run(7, run_seed(42, 7))  # run 7 alone, bit for bit the same as inside the study

``run_seed(s, i)`` equals ``np.random.SeedSequence(s).spawn(n)[i]`` for every
``n > i``; it is built directly as ``SeedSequence(s, spawn_key=(i,))``.

Back ends:

- ``workers=1``: in this process, no pool (easiest to debug).
- ``workers > 1`` (default: the CPU count): a
  :class:`concurrent.futures.ProcessPoolExecutor` of ``min(workers, n_runs)``
  processes, started with ``forkserver`` where available (safe with threads in
  the parent), else ``spawn``.
- ``scheduler="tcp://host:port"``: a Dask cluster (:mod:`dask.distributed`,
  the optional extra ``gmfloc[dask]``); ``workers`` is ignored. The workers
  must have gmfloc installed. A scheduler that cannot be reached within
  ``connect_timeout`` seconds is a :class:`~gmfloc.errors.GmflocError` raised
  before any run starts.

Every run executes with BLAS/OpenMP thread pools limited to one thread
(``threadpoolctl``), and pool workers also get ``OMP_NUM_THREADS`` etc. = 1 in
their environment, so ``W`` workers on ``W`` cores do not oversubscribe and the
timings a run function takes are meaningful.

A run that raises is caught in the worker and recorded as a failure with its
run index and seed; the other runs' results are kept. A worker that dies (a
crashed process, a lost Dask worker) fails the runs it held, likewise.
A progress bar (``tqdm``, on stderr) shows runs done / total with an ETA.

Worker lifetime: pool workers exit as soon as the study process is gone, however it
ended (``SIGKILL``, ``SIGTERM``, a crash): each watches it from a thread (a Linux
``pidfd``, else polling) and also asks the kernel for ``SIGKILL`` when its own parent
dies (``PR_SET_PDEATHSIG``); the ``forkserver`` process and the resource tracker
then see their last client go and exit too, so nothing is left running.

At most :data:`MAX_RUNS` runs per study.

Crash-safe studies (``checkpoint_dir``)::

    study = run_study(my_run, 100, 42, checkpoint_dir="ck", fingerprint={"particles": 7000})
    # ... killed at run 57; the same call again runs only the missing runs:
    study = run_study(my_run, 100, 42, checkpoint_dir="ck", fingerprint={"particles": 7000})
    study.extra["resumed_runs"]   # 57: loaded from ck/, not re-run

The checkpoint directory's format (JSON, data only: no pickle), its lock, its checks
and its guarantees are :mod:`gmfloc.studies.checkpoints`. In short: the directory is
locked before anything else; every successful run is written as it arrives (atomic,
fsynced, HMAC-signed with the study's secret and carrying its run index, seed and the
study key); resuming loads the run files that pass every check and re-runs the others.
Failed runs are not written, so a resumed study retries them (a failure may be
transient: a ``MemoryError``, a worker killed for memory); neither are runs lost to
the back end (a worker that died, a result that could not be sent back, a lost Dask
worker). A run file that cannot be written (a full disk) stops the study with a
:class:`~gmfloc.studies.checkpoints.CheckpointWriteError`; the runs written so far
stay, for a later resume.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import select
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gmfloc.errors import GmflocError, one_line
from gmfloc.runtime import tune_allocator
from gmfloc.studies.checkpoints import Checkpoint

__all__ = [
    "MAX_RUNS",
    "RunFn",
    "StudyResult",
    "default_workers",
    "run_seed",
    "run_study",
    "seed_record",
]

#: ``run_fn(run_index, seed_seq) -> dict`` of per-run results (picklable)
RunFn = Callable[[int, np.random.SeedSequence], dict]

#: the most runs one study may have
MAX_RUNS = 100_000

_THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def default_workers() -> int:
    """The number of CPUs this process may use (at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not on Linux
        return max(1, os.cpu_count() or 1)


def _check_master_seed(master_seed: Any) -> int:
    if isinstance(master_seed, bool) or not isinstance(master_seed, int | np.integer):
        raise GmflocError(f"master_seed: expected a non-negative integer, got {master_seed!r}")
    if master_seed < 0:
        raise GmflocError(f"master_seed: expected a non-negative integer, got {master_seed}")
    return int(master_seed)


def run_seed(master_seed: int, run_index: int) -> np.random.SeedSequence:
    """The seed of run ``run_index``: child ``run_index`` of ``SeedSequence(master_seed)``."""
    master_seed = _check_master_seed(master_seed)
    if isinstance(run_index, bool) or not isinstance(run_index, int | np.integer):
        raise GmflocError(f"run_index: expected a non-negative integer, got {run_index!r}")
    if run_index < 0:
        raise GmflocError(f"run_index: expected a non-negative integer, got {run_index}")
    return np.random.SeedSequence(master_seed, spawn_key=(int(run_index),))


def seed_record(seed_seq: np.random.SeedSequence) -> dict[str, Any]:
    """A JSON-able description of a seed: ``{"entropy": ..., "spawn_key": [...]}``.

    ``np.random.SeedSequence(rec["entropy"], spawn_key=tuple(rec["spawn_key"]))``
    rebuilds it.
    """
    return {"entropy": int(seed_seq.entropy), "spawn_key": [int(s) for s in seed_seq.spawn_key]}


@dataclass
class StudyResult:
    """What :func:`run_study` returns.

    ``results[i]`` is run ``i``'s dict, or ``None`` if it failed; ``failures``
    lists ``{"run", "seed", "error"}`` (ordered by run index); ``run_indices``
    are the runs executed (all of ``range(n_runs)`` unless a subset was asked);
    ``backend`` is ``"serial"``, ``"processes"`` or ``"dask"`` (that of the
    whole study, also when a resumed one had few runs left); ``wall_s`` the
    study's wall-clock time. ``extra["resumed_runs"]``: how many runs were
    loaded from the checkpoint (0 without one); with a checkpoint also
    ``extra["checkpoint_dir"]`` and ``extra["discarded_run_files"]`` (run
    indices whose files were unusable and were re-run).
    """

    n_runs: int
    master_seed: int
    results: list[dict | None]
    failures: list[dict[str, Any]]
    run_indices: list[int]
    backend: str
    workers: int
    wall_s: float
    scheduler: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> list[tuple[int, dict]]:
        """``(run_index, result)`` of the runs that succeeded, by run index."""
        return [(i, self.results[i]) for i in self.run_indices if self.results[i] is not None]

    @property
    def n_ok(self) -> int:
        """Number of runs that succeeded."""
        return len(self.ok)


# --- executed in the workers ------------------------------------------------------
def _die_with_parent() -> None:
    """Linux: ``SIGKILL`` this process when its parent (the forkserver) dies."""
    if not sys.platform.startswith("linux"):
        return
    with contextlib.suppress(Exception):
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG


def _watch(study_pid: int) -> None:
    """Exit this worker (from a daemon thread) once process ``study_pid`` is gone."""
    try:
        fd = os.pidfd_open(study_pid)
    except ProcessLookupError:
        os._exit(1)
    except (AttributeError, OSError):  # no pidfd: poll
        fd = None
    ppid = os.getppid()

    def wait_pidfd() -> None:
        select.select([fd], [], [])
        os._exit(1)

    def poll() -> None:
        while True:
            time.sleep(0.5)
            try:
                os.kill(study_pid, 0)
            except ProcessLookupError:
                os._exit(1)
            except OSError:
                pass
            if os.getppid() != ppid:
                os._exit(1)

    target = poll if fd is None else wait_pidfd
    threading.Thread(target=target, name="gmfloc-study-watch", daemon=True).start()


def _worker_init(study_pid: int | None = None) -> None:
    """Pool initialiser: one BLAS/OpenMP thread in this process and its children, and
    exit when the study process ``study_pid`` is gone."""
    for var in _THREAD_ENV:
        os.environ[var] = "1"
    if study_pid is not None:
        _die_with_parent()
        _watch(study_pid)


def _call_run(run_fn: RunFn, run_index: int, entropy: int, spawn_key: tuple[int, ...]):
    """Call ``run_fn`` for one run; return ``("ok", dict)`` or ``("error", message)``."""
    seed_seq = np.random.SeedSequence(entropy, spawn_key=tuple(spawn_key))
    tune_allocator()  # once per process, on every backend (see gmfloc.runtime)
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl comes with scikit-learn
        threadpool_limits = None
    try:
        if threadpool_limits is None:  # pragma: no cover
            out = run_fn(run_index, seed_seq)
        else:
            with threadpool_limits(limits=1):
                out = run_fn(run_index, seed_seq)
        if not isinstance(out, dict):
            raise TypeError(f"run_fn must return a dict, got {type(out).__name__}")
        return "ok", out
    except Exception as exc:  # a failing run is data, not a crash of the study
        return "error", one_line(exc)


# --- the driver -------------------------------------------------------------------
def _progress_bar(total: int, enabled: bool, desc: str, initial: int = 0):
    from tqdm.auto import tqdm

    return tqdm(
        total=total,
        initial=initial,
        desc=desc,
        unit="run",
        file=sys.stderr,
        disable=not enabled,
        dynamic_ncols=True,
        leave=True,
    )


def _mp_context(run_fn: Any):
    methods = multiprocessing.get_all_start_methods()
    if "forkserver" in methods:
        ctx = multiprocessing.get_context("forkserver")
        modules = ["gmfloc.studies.montecarlo"]
        mod = getattr(getattr(run_fn, "func", run_fn), "__module__", None)
        if mod and mod.startswith("gmfloc"):
            modules.append(mod)
        ctx.set_forkserver_preload(modules)  # no effect once the server runs
        return ctx
    return multiprocessing.get_context("spawn")


def _check_indices(n_runs: int, run_indices: Iterable[int] | None) -> list[int]:
    if run_indices is None:
        return list(range(n_runs))
    out = []
    for i in run_indices:
        if isinstance(i, bool) or not isinstance(i, int | np.integer) or not 0 <= i < n_runs:
            raise GmflocError(f"run_indices: expected integers in [0, {n_runs}), got {i!r}")
        out.append(int(i))
    return sorted(set(out))


def run_study(
    run_fn: RunFn,
    n_runs: int,
    master_seed: int,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    *,
    run_indices: Sequence[int] | None = None,
    connect_timeout: float = 5.0,
    desc: str = "runs",
    on_failure: Callable[[dict[str, Any]], None] | None = None,
    checkpoint_dir: str | os.PathLike | None = None,
    fingerprint: Any = None,
    checkpoint_meta: Any = None,
) -> StudyResult:
    """Run ``run_fn(i, run_seed(master_seed, i))`` for ``i`` in ``range(n_runs)``.

    ``run_fn`` must be picklable (a module-level function or a
    :func:`functools.partial` of one) and return a dict. ``workers``: number of
    local processes (default :func:`default_workers`; ``1`` runs in this
    process). ``scheduler``: a Dask scheduler address; overrides ``workers``.
    ``progress``: show a progress bar on stderr. ``run_indices``: execute only
    these runs (each still seeded as in the full study). ``on_failure`` is
    called with each failure record as it happens (failures are not checkpointed:
    a resumed study runs its failed runs again).

    ``checkpoint_dir``: write every successful run there and resume from the runs
    already there (see the module docstring); ``fingerprint`` (JSON-able) must
    then describe everything besides ``n_runs`` and ``master_seed`` that the
    results depend on, as a resumed study must match it; ``checkpoint_meta``
    (JSON-able) is stored in the manifest as first written and not compared.

    Raises :class:`~gmfloc.errors.GmflocError` for bad arguments, an
    unreachable scheduler or a checkpoint directory holding another study (or in use:
    :class:`~gmfloc.studies.checkpoints.CheckpointBusy`), before any run starts, and
    :class:`~gmfloc.studies.checkpoints.CheckpointWriteError` when a run cannot be
    written (the runs written so far are kept). Results are ordered by run index whatever the
    completion order.
    """
    if not callable(run_fn):
        raise GmflocError(f"run_fn: expected a callable, got {run_fn!r}")
    if isinstance(n_runs, bool) or not isinstance(n_runs, int | np.integer) or n_runs < 1:
        raise GmflocError(f"n_runs: expected a positive integer, got {n_runs!r}")
    n_runs = int(n_runs)
    if n_runs > MAX_RUNS:
        raise GmflocError(f"n_runs: expected at most {MAX_RUNS} runs, got {n_runs}")
    master_seed = _check_master_seed(master_seed)
    if workers is None:
        workers = default_workers()
    if isinstance(workers, bool) or not isinstance(workers, int | np.integer) or workers < 1:
        raise GmflocError(f"workers: expected a positive integer, got {workers!r}")
    indices = _check_indices(n_runs, run_indices)
    seeds = {i: run_seed(master_seed, i) for i in indices}
    results: list[dict | None] = [None] * n_runs
    failures: list[dict[str, Any]] = []
    ckpt = None
    if checkpoint_dir is not None:
        ckpt = Checkpoint(Path(checkpoint_dir), n_runs, master_seed, fingerprint,
                           checkpoint_meta)

    def record(i: int, status: str, payload: Any, persist: bool = True) -> None:
        if status == "ok" and ckpt is not None and persist:
            why = ckpt.save(i, seed_record(seeds[i]), payload)  # failures are not written
            if why is not None:
                status, payload = "error", why
        if status == "ok":
            results[i] = payload
            return
        rec = {"run": i, "seed": seed_record(seeds[i]), "error": payload}
        failures.append(rec)
        if on_failure is not None:
            on_failure(rec)

    extra: dict[str, Any] = {"resumed_runs": 0}
    t0 = time.perf_counter()
    try:
        done: dict[int, dict] = {}
        if ckpt is not None:
            done, bad = ckpt.load({i: seed_record(seeds[i]) for i in indices})
            extra.update(checkpoint_dir=str(ckpt.dir), resumed_runs=len(done),
                         discarded_run_files=bad)
            for i in sorted(done):
                record(i, "ok", done[i], persist=False)
        pending = [i for i in indices if i not in done]
        if scheduler is not None:
            backend, used = "dask", 0
            if pending:
                _run_dask(run_fn, pending, seeds, scheduler, connect_timeout, record, progress,
                          desc, len(indices))
        elif workers == 1 or len(indices) == 1:
            backend, used = "serial", 1
            with _progress_bar(len(indices), progress, desc, len(done)) as bar:
                for i in pending:
                    s = seeds[i]
                    record(i, *_call_run(run_fn, i, s.entropy, s.spawn_key))
                    bar.update(1)
        else:  # the back end of the whole study, even if few runs are left to resume
            backend, used = "processes", min(int(workers), len(indices))
            if pending:
                _run_pool(run_fn, pending, seeds, min(used, len(pending)), record, progress,
                          desc, len(indices))
    finally:
        if ckpt is not None:
            ckpt.close()
    wall = time.perf_counter() - t0
    failures.sort(key=lambda r: r["run"])
    return StudyResult(
        n_runs=n_runs,
        master_seed=master_seed,
        results=results,
        failures=failures,
        run_indices=indices,
        backend=backend,
        workers=used,
        wall_s=wall,
        scheduler=scheduler,
        extra=extra,
    )


def _run_pool(run_fn, indices, seeds, workers, record, progress, desc, total) -> None:
    ctx = _mp_context(run_fn)
    with ProcessPoolExecutor(
        max_workers=workers, mp_context=ctx, initializer=_worker_init,
        initargs=(os.getpid(),),
    ) as pool:
        try:
            pending = {
                pool.submit(_call_run, run_fn, i, seeds[i].entropy, seeds[i].spawn_key): i
                for i in indices
            }
            with _progress_bar(total, progress, desc, total - len(indices)) as bar:
                while pending:
                    done, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in done:
                        i = pending.pop(fut)
                        try:
                            outcome = fut.result()
                        except Exception as exc:  # worker died, result not picklable, ...
                            record(i, "error", one_line(exc), persist=False)
                        else:
                            record(i, *outcome)
                        bar.update(1)
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def _run_dask(
    run_fn, indices, seeds, address, connect_timeout, record, progress, desc, total
) -> None:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise GmflocError(
            "scheduler: dask.distributed is not installed (pip install 'gmfloc[dask]')"
        ) from None
    try:
        client = Client(address, timeout=f"{float(connect_timeout)}s", set_as_default=False)
    except Exception as exc:
        raise GmflocError(f"scheduler: cannot connect to {address!r}: {one_line(exc)}") from None
    try:
        futures = {}
        for i in indices:
            fut = client.submit(
                _call_run,
                run_fn,
                i,
                seeds[i].entropy,
                tuple(seeds[i].spawn_key),
                pure=False,
                key=f"gmfloc-run-{i}-{os.getpid()}-{time.monotonic_ns()}",
            )
            futures[fut.key] = (fut, i)
        with _progress_bar(total, progress, desc, total - len(indices)) as bar:
            for fut in as_completed([f for f, _ in futures.values()], loop=client.loop):
                i = futures[fut.key][1]
                try:
                    outcome = fut.result()
                except Exception as exc:  # KilledWorker, lost connection, ...
                    record(i, "error", one_line(exc), persist=False)
                else:
                    record(i, *outcome)
                bar.update(1)
    finally:
        client.close()
