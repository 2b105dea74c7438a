"""``gmfloc tricyclist``: the Monte Carlo study of the blind tricyclist benchmark.

::

    gmfloc tricyclist --filters gmf,pf,pgm-ds,pgm-du,ekf,ukf --particles 7000 --runs 100 \\
        --seed 42 --workers 2 --out results/tricyclist

Runs :func:`gmfloc.studies.tricyclist.run_tricyclist_study`, writes the report folder
(:func:`gmfloc.studies.tricyclist_report.write_report`: ``results.json``, ``table.md``,
``rmse.png``, ``nees.png``) and prints the table (``--json``: the JSON report).
Exit status 1 when every run failed or the results could not be written.

``--bound`` adds the posterior Cramér–Rao bound on the position
(:func:`gmfloc.studies.tricyclist.tricyclist_bound`): ``bound`` in ``results.json``, a
"× bound" column and a PCRB row in the table, the bound's curve in ``rmse.png``.

``--resume OUT`` continues an interrupted study with its saved settings (see
:mod:`gmfloc.cli.common`); only ``--workers``, ``--scheduler``, ``--json``,
``--no-progress`` and ``--bound`` may be given with it (a study started with ``--bound``
keeps it). The study holds the lock of ``OUT/.runs``
from its start to its end; a run that cannot be written (a full disk) stops it with
exit status 1 and keeps the finished runs for ``--resume``.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gmfloc.cli.common import (
    CHECKPOINT_DIR,
    PROG,
    UsageError,
    check_out_dir,
    check_saved_setup,
    check_study_size,
    command_line,
    discard,
    explicit_options,
    filter_options_from_cli,
    finish_study,
    interrupted,
    lock_study,
    manifest_file,
    new_dirs,
    nonneg_int,
    option_out_conflicts,
    print_error,
    refuse_conflicts,
    refuse_unfinished,
    require_positive,
    resume_manifest,
    run_conflicts,
    saved_command,
    saved_fields,
    split_names,
    write_failed,
)
from gmfloc.errors import GmflocError

__all__ = ["add_tricyclist_arguments", "run_tricyclist"]

_ME = f"{PROG} tricyclist"


def add_tricyclist_arguments(p: argparse.ArgumentParser) -> None:
    """The ``tricyclist`` options."""
    from gmfloc.studies.tricyclist import DEFAULT_FILTERS

    p.add_argument(
        "--filters",
        default=",".join(DEFAULT_FILTERS),
        help="comma-separated filter names (default: %(default)s)",
    )
    p.add_argument("--particles", type=int, default=7000,
                   help="particles / components N (default: %(default)s)")
    p.add_argument("--runs", type=int, default=100,
                   help="Monte Carlo runs M (default: %(default)s)")
    p.add_argument("--seed", type=nonneg_int, default=42,
                   help="master seed; run i uses SeedSequence(seed).spawn(M)[i] "
                        "(default: %(default)s)")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: the CPU count; 1: in-process)")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="Dask scheduler address, e.g. tcp://host:8786 (needs gmfloc[dask])")
    p.add_argument("--out", default="results/tricyclist",
                   help="output directory for results.json, table.md, rmse.png, nees.png; "
                        "finished runs are checkpointed in OUT/.runs/ until the results are "
                        "written (default: %(default)s)")
    p.add_argument("--resume", metavar="DIR", default=None,
                   help="continue the interrupted study whose checkpoints are in DIR/.runs/, "
                        "with its saved settings, and write its results to DIR (only "
                        "--workers, --scheduler, --json, --no-progress may be given too)")
    p.add_argument("--json", action="store_true",
                   help="print the JSON report to stdout instead of the table")
    p.add_argument("--option", action="append", default=[], metavar="FILTER.KEY=VALUE",
                   help="filter option override, repeatable (VALUE parsed as JSON if it can "
                        "be), e.g. --option gmf.mi_bound=project")
    p.add_argument("--bound", action="store_true",
                   help="add the posterior Cramér-Rao bound on the position to results.json "
                        "(bound.terminal_m, bound.time_avg_m), a '× bound' column to the "
                        "table and the bound's curve to rmse.png (may be given with --resume)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(_study_parser=p)


def _resume_config(
    args: argparse.Namespace, argv: list[str], held: contextlib.ExitStack
) -> tuple[Path, dict[str, Any], str]:
    """``(out, config, command)`` of the study ``--resume`` continues (its lock taken
    into ``held``); a manifest of the wrong shape is bad input."""
    from gmfloc.studies.checkpoints import MANIFEST_FORMAT
    from gmfloc.studies.tricyclist import validate_setup

    out, manifest = resume_manifest(args.resume, "tricyclist", held)
    path = manifest_file(out, "tricyclist")
    top = saved_fields(manifest, path, {"n_runs": int, "master_seed": int, "fingerprint": dict})
    fp = saved_fields(top["fingerprint"], path,
                      {"benchmark": str, "filters": list, "particles": int, "options": dict})
    if fp["benchmark"] != "tricyclist":
        raise UsageError(f"--resume: {path} holds a {fp['benchmark']} study, not a tricyclist one")
    if manifest.get("format") != MANIFEST_FORMAT:
        raise UsageError(f"--resume: {path} is not a checkpoint of this gmfloc (format "
                         f"{str(manifest.get('format'))[:40]!r}, not {MANIFEST_FORMAT!r}); "
                         f"delete {path.parent} and start again")
    meta = manifest.get("meta")
    cfg = {"filters": fp["filters"], "particles": fp["particles"], "runs": top["n_runs"],
           "seed": top["master_seed"], "options": fp["options"],
           "bound": isinstance(meta, dict) and meta.get("bound") is True}
    check_saved_setup(cfg, path)
    given = explicit_options(args, argv)
    conflicts = run_conflicts(args, given, cfg)
    conflicts += option_out_conflicts(
        args, given, cfg, out,
        lambda opts: validate_setup(cfg["filters"], cfg["particles"], opts), (GmflocError,),
    )
    refuse_conflicts(out, conflicts)
    return out, cfg, saved_command(manifest, argv)


def _report_failures(failures: Sequence[dict[str, Any]]) -> None:
    for f in failures:
        seed = f["seed"]
        print(
            f"{PROG}: run {f['run']} failed (seed: SeedSequence({seed['entropy']}, "
            f"spawn_key={tuple(seed['spawn_key'])})): {f['error']}",
            file=sys.stderr,
        )


def run_tricyclist(args: argparse.Namespace, argv: list[str]) -> int:
    """Run the study ``args`` asks for (or resume one); return the exit status."""
    require_positive("workers", args.workers)
    with contextlib.ExitStack() as held:  # the study's lock, from its start to its end
        return _run(args, argv, held)


def _run(args: argparse.Namespace, argv: list[str], held: contextlib.ExitStack) -> int:
    from gmfloc.studies.checkpoints import CheckpointWriteError, completed_runs
    from gmfloc.studies.montecarlo import default_workers
    from gmfloc.studies.tricyclist import (
        AllRunsFailed,
        describe_runs,
        format_table,
        run_tricyclist_study,
        validate_setup,
    )
    from gmfloc.studies.tricyclist_report import write_report

    resume = args.resume is not None
    if resume:
        out, cfg, command = _resume_config(args, argv, held)
    else:
        require_positive("particles", args.particles)
        require_positive("runs", args.runs)
        check_study_size(args.particles, args.runs)
        cfg = {"filters": split_names(args.filters), "particles": args.particles,
               "runs": args.runs, "seed": args.seed,
               "options": filter_options_from_cli(args.option)}
        out = Path(args.out)
        command = command_line(argv)
    bound = bool(args.bound or cfg.get("bound"))
    check_out_dir(out)
    try:
        options = validate_setup(cfg["filters"], cfg["particles"], cfg["options"])
    except GmflocError as exc:
        raise UsageError(str(exc)) from None
    ckpt = out / CHECKPOINT_DIR
    made = new_dirs(out)  # a new study removes what it made if it writes nothing
    if not resume:
        lock_study(held, ckpt, create=True)  # before anything is read or written there
        refuse_unfinished(out, _ME, "tricyclist")
    workers = args.workers if args.workers is not None else default_workers()
    if resume and not args.no_progress:
        print(f"{PROG}: resuming {out}: {len(completed_runs(ckpt))} of {cfg['runs']} runs "
              f"done", file=sys.stderr)

    try:
        report = run_tricyclist_study(
            cfg["filters"],
            n_particles=cfg["particles"],
            n_runs=cfg["runs"],
            seed=cfg["seed"],
            workers=workers,
            scheduler=args.scheduler,
            options=options,
            progress=not args.no_progress,
            checkpoint_dir=ckpt,
            checkpoint_meta={"command": command, "bound": bound},
            bound=bound,
        )
    except CheckpointWriteError as exc:  # a full disk: the finished runs stay
        return write_failed(exc, ckpt, out, _ME)
    except AllRunsFailed as exc:  # every run failed: the study holds why
        if not resume:
            discard(ckpt, made)
        _report_failures(exc.study.failures)
        print_error(f"all {cfg['runs']} runs failed; nothing written")
        return 1
    except GmflocError as exc:  # bad input found by the harness (e.g. the scheduler)
        if not resume:
            discard(ckpt, made)
        raise UsageError(str(exc)) from None
    except KeyboardInterrupt:
        return interrupted(ckpt, out, _ME, None if resume else made)

    report["config"]["command"] = command
    _report_failures(report["failed_runs"])
    table = format_table(report)
    return finish_study(
        args, out, ckpt, _ME, lambda: write_report(out, report, table, command),
        report, table, lambda: describe_runs(report) + f"; written to {out}",
    )
