"""The ``gmfloc`` command line.

::

    gmfloc tricyclist --filters gmf,pf,pgm-ds,pgm-du,ekf,ukf --particles 7000 --runs 100 \\
        --seed 42 --workers 2 --out results/tricyclist

Exit status: 0 success (at least one run succeeded), 1 every run failed or the
results could not be written, 2 bad input (one ``gmfloc: error: ...`` line on
stderr, nothing written), 130 interrupted.

Crash-safe studies: while a study runs, every finished run is written to
``OUT/.runs/`` (atomically: temporary file, fsync, rename; see
:mod:`gmfloc.studies.montecarlo`). After an interruption (Ctrl-C, ``kill -9``, a crash,
a power cut) ``gmfloc tricyclist --resume OUT`` (likewise ``gmfloc radio bench
--resume OUT``, ``gmfloc demo --resume OUT``) runs only the missing runs, with
the study's saved settings, and writes the same results as an uninterrupted
study (measured times aside). Only ``--workers``, ``--scheduler``, ``--json`` and
``--no-progress`` may be given with ``--resume``; other study options that
differ from the saved ones are bad input. ``OUT/.runs/`` is deleted once the
results are written; a new study (``--out OUT``) refuses to start over an
unfinished one (resume it or delete ``OUT/.runs``).

A subcommand is a pair of functions — ``add_arguments(parser)`` and
``run(args, argv) -> int`` — and one entry of :data:`SUBCOMMANDS`.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gmfloc.errors import GmflocError
from gmfloc.runtime import tune_allocator

__all__ = ["SUBCOMMANDS", "Subcommand", "build_parser", "main"]

PROG = "gmfloc"


class UsageError(Exception):
    """Bad command-line input: exit status 2 with one line on stderr."""


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error message (no usage block)."""

    def error(self, message: str):  # type: ignore[override]
        one = " ".join(message.split())
        self.exit(2, f"{PROG}: error: {one} (see '{self.prog} --help')\n")


@dataclass(frozen=True)
class Subcommand:
    """A subcommand: its name, one-line help, argument set-up and runner."""

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace, list[str]], int]


# --- helpers ----------------------------------------------------------------------
def _err(message: str) -> None:
    print(f"{PROG}: error: {' '.join(str(message).split())}", file=sys.stderr)


def _nonneg_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a non-negative integer, got {text!r}"
        ) from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return v


def parse_filter_options(items: Sequence[str]) -> dict[str, dict[str, Any]]:
    """``["gmf.mi_bound=project", "pf.ess_threshold=0.5"]`` → ``{"gmf": {...}, "pf": {...}}``.

    ``VALUE`` is parsed as JSON when it is valid JSON (numbers, ``true``,
    ``false``, ``null``, …), else taken as a string.
    """
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        lhs, eq, text = item.partition("=")
        name, dot, key = lhs.partition(".")
        name, key = name.strip(), key.strip()
        if not eq or not dot or not name or not key:
            raise UsageError(f"--option: expected FILTER.KEY=VALUE, got {item!r}")
        try:
            value = json.loads(text)
        except ValueError:
            value = text
        out.setdefault(name, {})[key] = value
    return out


def _check_out_dir(out: Path) -> None:
    """Fail early if ``out`` could not be created or written (creates nothing)."""
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out: {str(out)!r} exists and is not a directory")
    anc = out.resolve()
    while not anc.exists():
        anc = anc.parent
    if not anc.is_dir() or not os.access(anc, os.W_OK | os.X_OK):
        raise UsageError(f"--out: cannot create or write {str(out)!r} ({str(anc)!r} not writable)")


def _write_text(path: Path, text: str) -> None:
    from gmfloc.files import atomic_write

    atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))


def _command_line(argv: Sequence[str]) -> str:
    return shlex.join([PROG, *argv])


# --- checkpoints and --resume -------------------------------------------------------
#: the checkpoint directory inside an output directory (exists while a study is unfinished)
CHECKPOINT_DIR = ".runs"

#: the command that resumes each kind of study
_RESUME_COMMAND = {"tricyclist": f"{PROG} tricyclist", "radio": f"{PROG} radio bench"}

#: options that may accompany --resume (they do not change the results)
_RESUME_FREE = "--workers, --scheduler, --json and --no-progress"


def _manifest_file(out: Path, kind: str) -> Path:
    from gmfloc.studies.checkpoints import MANIFEST
    from gmfloc.studies.radio import BENCH_MANIFEST

    return out / CHECKPOINT_DIR / (MANIFEST if kind == "tricyclist" else BENCH_MANIFEST)


def _saved_kind(out: Path) -> str | None:
    """``"tricyclist"`` / ``"radio"`` when ``out`` holds an unfinished study of that kind."""
    for kind in _RESUME_COMMAND:
        if _manifest_file(out, kind).is_file():
            return kind
    return None


def _refuse_unfinished(out: Path, command: str, kind: str) -> None:
    """A new study must not overwrite the checkpoints of an unfinished one."""
    found = _saved_kind(out)
    if found is not None:
        cmd = command if found == kind else _RESUME_COMMAND[found]
        raise UsageError(
            f"--out: {str(out)!r} holds an unfinished {found} study ({out / CHECKPOINT_DIR}): "
            f"continue it with '{cmd} --resume {out}' or delete {out / CHECKPOINT_DIR} to "
            f"start afresh"
        )


def _resume_manifest(text: str, kind: str) -> tuple[Path, dict[str, Any]]:
    """``(directory, manifest)`` of the study ``--resume text`` continues."""
    from gmfloc.studies.checkpoints import read_manifest

    out = Path(text)
    if not out.is_dir():
        raise UsageError(f"--resume: {text} has no study to resume (no such directory)")
    path = _manifest_file(out, kind)
    try:
        manifest = read_manifest(path)
    except GmflocError as exc:
        raise UsageError(f"--resume: {exc}") from None
    if manifest is None:
        other = _saved_kind(out)
        if other is not None and other != kind:
            raise UsageError(
                f"--resume: {text} has no {kind} study to resume (it holds a {other} study: "
                f"'{_RESUME_COMMAND[other]} --resume {text}')"
            )
        raise UsageError(
            f"--resume: {text} has no study to resume (no {path}: an output directory holds "
            f"one only while its study runs or after it was interrupted)"
        )
    return out, manifest


def _saved_fields(manifest: Any, path: Path, fields: dict[str, type]) -> dict[str, Any]:
    """``manifest``'s ``fields`` (name → expected type), or a usage error."""
    if not isinstance(manifest, dict):
        raise UsageError(f"--resume: {path} is not a usable study manifest (not an object)")
    for name, typ in fields.items():
        value = manifest.get(name)
        if not isinstance(value, typ) or isinstance(value, bool):
            raise UsageError(f"--resume: {path} is not a usable study manifest "
                             f"(bad or missing {name!r})")
    return {name: manifest[name] for name in fields}


def _explicit_options(args: argparse.Namespace, argv: Sequence[str]) -> set[str]:
    """The ``dest`` of each option given on the command line (not left at its default).

    Re-parses the sub-command's part of ``argv`` into a namespace pre-filled with a
    marker: argparse leaves it alone for the options that are not given.
    """
    parser = getattr(args, "_study_parser", None)
    if parser is None:  # pragma: no cover - set by the sub-commands that resume
        return set()
    words = parser.prog.split()[1:]  # "gmfloc radio bench" -> the sub-command path
    rest = list(argv)
    for w in words:
        if w in rest:
            rest = rest[rest.index(w) + 1:]
    unset: list[Any] = []  # identity marker; "append" actions copy it before appending
    ns = argparse.Namespace(
        **{a.dest: unset for a in parser._actions if a.dest != argparse.SUPPRESS}
    )
    try:
        parser.parse_known_args(rest, namespace=ns)
    except SystemExit:  # pragma: no cover - argv parsed once already
        return set()
    return {k for k, v in vars(ns).items() if v is not unset}


def _refuse_conflicts(out: Path, conflicts: Sequence[str]) -> None:
    if conflicts:
        verb = "conflicts" if len(conflicts) == 1 else "conflict"
        raise UsageError(
            f"--resume: {', '.join(conflicts)} {verb} with the study in {out}; a resumed "
            f"study keeps its own settings (only {_RESUME_FREE} may be given)"
        )


def _same_json(a: Any, b: Any) -> bool:
    return json.dumps(a, sort_keys=True, default=str) == json.dumps(b, sort_keys=True, default=str)


def _new_dirs(out: Path) -> list[Path]:
    """The directories that creating ``out`` would create, deepest first."""
    missing = []
    p = out.absolute()
    while not p.exists():
        missing.append(p)
        p = p.parent
    return missing


def _discard(ckpt: Path, new_dirs: Sequence[Path]) -> None:
    """Remove a new study's checkpoints and, if empty, the directories made for them
    (``new_dirs``, deepest first): on bad input or when every run failed, nothing is
    left behind."""
    shutil.rmtree(ckpt, ignore_errors=True)
    for d in new_dirs:
        try:
            d.rmdir()
        except FileNotFoundError:
            continue
        except OSError:
            break


def _interrupted(ckpt: Path, out: Path, command: str, new_dirs: Sequence[Path] | None) -> int:
    """Ctrl-C: say how to resume (``new_dirs``: a new study's, which is discarded when
    not one run finished; ``None`` when resuming)."""
    from gmfloc.studies.checkpoints import completed_runs

    n = len(completed_runs(ckpt)) + sum(
        len(completed_runs(d)) for d in (ckpt.iterdir() if ckpt.is_dir() else ()) if d.is_dir()
    )
    if _saved_kind(out) is None or (n == 0 and new_dirs is not None):
        if new_dirs is not None:
            _discard(ckpt, new_dirs)
        _err("interrupted")
    else:
        _err(f"interrupted; {n} finished run{'' if n == 1 else 's'} kept in {ckpt}: continue "
             f"with '{command} --resume {out}'")
    return 130


# --- tricyclist -------------------------------------------------------------------
def _tricyclist_arguments(p: argparse.ArgumentParser) -> None:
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
    p.add_argument("--seed", type=_nonneg_int, default=42,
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
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(_study_parser=p)


def run_conflicts(args: argparse.Namespace, given: set[str], cfg: dict[str, Any]) -> list[str]:
    """``--filters``, ``--particles``, ``--runs``, ``--seed`` given explicitly with ``--resume``
    that disagree with the saved study ``cfg`` (one message each)."""
    conflicts = []
    if "filters" in given:
        filters = [f.strip() for f in args.filters.split(",") if f.strip()]
        if filters != cfg["filters"]:
            conflicts.append(f"--filters {args.filters} (the study's: {','.join(cfg['filters'])})")
    for flag in ("particles", "runs", "seed"):
        if flag in given and getattr(args, flag) != cfg[flag]:
            conflicts.append(f"--{flag} {getattr(args, flag)} (the study's: {cfg[flag]})")
    return conflicts


def option_out_conflicts(
    args: argparse.Namespace,
    given: set[str],
    cfg: dict[str, Any],
    out: Path,
    resolve: Callable[[dict[str, dict[str, Any]]], dict[str, dict[str, Any]]],
    errors: tuple[type[BaseException], ...],
) -> list[str]:
    """``--option`` (resolved by ``resolve``; a failure of type ``errors`` counts as a
    conflict) and ``--out`` given with ``--resume`` that disagree with the saved study."""
    conflicts = []
    if "option" in given:
        try:
            same = _same_json(resolve(parse_filter_options(args.option)), cfg["options"])
        except errors:
            same = False
        if not same:
            conflicts.append("--option " + " --option ".join(args.option)
                             + f" (the study's options: {json.dumps(cfg['options'])})")
    if "out" in given and Path(args.out).resolve() != out.resolve():
        conflicts.append(f"--out {args.out} (a resumed study writes to {out})")
    return conflicts


def _tricyclist_resume_config(
    args: argparse.Namespace, argv: list[str]
) -> tuple[Path, dict[str, Any], str]:
    """``(out, config, command)`` of the study ``--resume`` continues."""
    from gmfloc.studies.tricyclist import validate_setup

    out, manifest = _resume_manifest(args.resume, "tricyclist")
    path = _manifest_file(out, "tricyclist")
    top = _saved_fields(manifest, path, {"n_runs": int, "master_seed": int, "fingerprint": dict})
    fp = _saved_fields(top["fingerprint"], path,
                       {"benchmark": str, "filters": list, "particles": int, "options": dict})
    if fp["benchmark"] != "tricyclist":
        raise UsageError(f"--resume: {path} holds a {fp['benchmark']} study, not a tricyclist one")
    cfg = {"filters": fp["filters"], "particles": fp["particles"], "runs": top["n_runs"],
           "seed": top["master_seed"], "options": fp["options"]}
    given = _explicit_options(args, argv)
    conflicts = run_conflicts(args, given, cfg)
    conflicts += option_out_conflicts(
        args, given, cfg, out,
        lambda opts: validate_setup(cfg["filters"], cfg["particles"], opts), (GmflocError,),
    )
    _refuse_conflicts(out, conflicts)
    meta = manifest.get("meta")
    command = meta.get("command") if isinstance(meta, dict) else None
    return out, cfg, command if isinstance(command, str) else _command_line(argv)


def _tricyclist_run(args: argparse.Namespace, argv: list[str]) -> int:
    from gmfloc.studies.checkpoints import completed_runs
    from gmfloc.studies.montecarlo import default_workers
    from gmfloc.studies.tricyclist import (
        _AllRunsFailed,
        describe_runs,
        format_table,
        run_tricyclist_study,
        validate_setup,
    )

    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers: expected a positive integer, got {args.workers}")
    resume = args.resume is not None
    if resume:
        out, cfg, command = _tricyclist_resume_config(args, argv)
    else:
        filters = [f.strip() for f in args.filters.split(",") if f.strip()]
        if args.particles < 1:
            raise UsageError(f"--particles: expected a positive integer, got {args.particles}")
        if args.runs < 1:
            raise UsageError(f"--runs: expected a positive integer, got {args.runs}")
        cfg = {"filters": filters, "particles": args.particles, "runs": args.runs,
               "seed": args.seed, "options": parse_filter_options(args.option)}
        out = Path(args.out)
        command = _command_line(argv)
    _check_out_dir(out)
    try:
        options = validate_setup(cfg["filters"], cfg["particles"], cfg["options"])
    except GmflocError as exc:
        raise UsageError(str(exc)) from None
    if not resume:
        _refuse_unfinished(out, f"{PROG} tricyclist", "tricyclist")
    workers = args.workers if args.workers is not None else default_workers()
    ckpt = out / CHECKPOINT_DIR
    new_dirs = _new_dirs(out)  # a new study removes what it made if it writes nothing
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
            checkpoint_meta={"command": command},
        )
    except _AllRunsFailed as exc:
        _report_failures(exc.study.failures)
        if not resume:
            _discard(ckpt, new_dirs)
        _err(f"all {cfg['runs']} runs failed; nothing written")
        return 1
    except GmflocError as exc:  # bad input found by the harness (e.g. the scheduler)
        if not resume:
            _discard(ckpt, new_dirs)
        raise UsageError(str(exc)) from None
    except KeyboardInterrupt:
        return _interrupted(ckpt, out, f"{PROG} tricyclist", None if resume else new_dirs)

    report["config"]["command"] = command
    _report_failures(report["failed_runs"])
    table = format_table(report)
    return finish_study(
        args, out, ckpt, f"{PROG} tricyclist", lambda: _write_outputs(out, report, table, command),
        report, table, lambda: describe_runs(report) + f"; written to {out}",
    )


def finish_study(
    args: argparse.Namespace,
    out: Path,
    ckpt: Path,
    command_name: str,
    write: Callable[[], object],
    report: dict[str, Any],
    table: str,
    done_line: Callable[[], str],
) -> int:
    """Write a finished study's outputs (``write()``), drop its checkpoints, print the table
    (or the JSON with ``--json``) and, unless ``--no-progress``, ``done_line()`` on stderr.
    Exit status 1 if the outputs cannot be written (the checkpoints are kept for --resume)."""
    try:
        write()
    except OSError as exc:
        _err(f"cannot write results to {str(out)!r}: {exc}; the runs are kept in {ckpt} "
             f"('{command_name} --resume {out}' writes them)")
        return 1
    shutil.rmtree(ckpt, ignore_errors=True)
    if args.json:
        print(json.dumps(report, indent=2, allow_nan=False))
    else:
        print(table)
    if not args.no_progress:
        print(done_line(), file=sys.stderr)
    return 0


def _report_failures(failures: Sequence[dict[str, Any]]) -> None:
    for f in failures:
        seed = f["seed"]
        print(
            f"{PROG}: run {f['run']} failed (seed: SeedSequence({seed['entropy']}, "
            f"spawn_key={tuple(seed['spawn_key'])})): {f['error']}",
            file=sys.stderr,
        )


def _write_outputs(out: Path, report: dict[str, Any], table: str, command: str) -> None:
    from gmfloc.models.tricyclist import DT
    from gmfloc.studies.tricyclist import NEES_BOUND
    from gmfloc.studies.tricyclist_plots import plot_nees, plot_rmse

    out.mkdir(parents=True, exist_ok=True)
    _write_text(out / "results.json", json.dumps(report, indent=2, allow_nan=False) + "\n")
    c = report["config"]
    md = (
        f"# Blind tricyclist: {report['n_runs_ok']} of {c['runs']} Monte Carlo runs, "
        f"N = {c['particles']}\n\n{table}\n\n"
        f"NEES bound: χ²⁻¹(0.9999, 7) = {NEES_BOUND:.3f}. "
        f"Times: filter loop only, mean over runs.\n\n"
        f"Produced by:\n\n```sh\n{command}\n```\n"
    )
    if report["failed_runs"]:
        md += "\nFailed runs:\n\n" + "".join(
            f"- run {f['run']} (seed {f['seed']}): {f['error']}\n" for f in report["failed_runs"]
        )
    _write_text(out / "table.md", md)
    m = report["n_runs_ok"]
    plot_rmse(
        report["rmse_m"], out / "rmse.png", dt=DT,
        title=f"Blind tricyclist: position RMSE ({m} runs, N = {c['particles']})",
    )
    stats = {
        name: {"median": p["nees_median_k"], "exceed_frac": p["nees_exceed_frac_k"],
               "nan_frac": p["nees_nan_frac"]}
        for name, p in report["per_filter"].items()
    }
    plot_nees(
        stats, out / "nees.png", bound=NEES_BOUND, dof=7, dt=DT,
        title=f"Blind tricyclist: NEES ({m} runs, N = {c['particles']})",
    )


# --- the parser -------------------------------------------------------------------
def _radio_arguments(p: argparse.ArgumentParser) -> None:
    from gmfloc.cli.radio import add_radio_arguments

    add_radio_arguments(p)


def _radio_run(args: argparse.Namespace, argv: list[str]) -> int:
    from gmfloc.cli.radio import run_radio

    return run_radio(args, argv)


def _demo_arguments(p: argparse.ArgumentParser) -> None:
    from gmfloc.cli.radio import add_demo_arguments

    add_demo_arguments(p)


def _demo_run(args: argparse.Namespace, argv: list[str]) -> int:
    from gmfloc.cli.radio import run_demo

    return run_demo(args, argv)


def _bench_arguments(p: argparse.ArgumentParser) -> None:
    from gmfloc.cli.bench import add_bench_arguments

    add_bench_arguments(p)


def _bench_run(args: argparse.Namespace, argv: list[str]) -> int:
    from gmfloc.cli.bench import run_bench

    return run_bench(args, argv)


SUBCOMMANDS: list[Subcommand] = [
    Subcommand(
        "demo",
        "the main job: simulate the nlos scenario, run the four filters, write a report",
        _demo_arguments,
        _demo_run,
    ),
    Subcommand(
        "radio",
        "radio source localisation: simulate, localize, bench (SPEC §3)",
        _radio_arguments,
        _radio_run,
    ),
    Subcommand(
        "tricyclist",
        "Monte Carlo study of the blind tricyclist benchmark (SPEC §2)",
        _tricyclist_arguments,
        _tricyclist_run,
    ),
    Subcommand(
        "bench",
        "speed benchmark: time per filter step vs N, a floor, peers (bench speed)",
        _bench_arguments,
        _bench_run,
    ),
]


def build_parser() -> argparse.ArgumentParser:
    """The ``gmfloc`` parser with one sub-parser per entry of :data:`SUBCOMMANDS`."""
    from gmfloc import __version__

    parser = _Parser(prog=PROG, description="gmfloc: Gaussian mixture filtering studies")
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for cmd in SUBCOMMANDS:
        p = sub.add_parser(cmd.name, help=cmd.help, description=cmd.help)
        cmd.add_arguments(p)
        p.set_defaults(_run=cmd.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); return the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    tune_allocator()
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help / --version (0) or a usage error (2)
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    if getattr(args, "_run", None) is None:
        _err(f"expected a command, one of: {', '.join(c.name for c in SUBCOMMANDS)} "
             f"(see '{PROG} --help')")
        return 2
    try:
        return args._run(args, argv)
    except UsageError as exc:
        _err(str(exc))
        return 2
    except KeyboardInterrupt:
        _err("interrupted")
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
