"""The ``gmfloc`` command line.

::

    gmfloc tricyclist --filters gmf,pf,pgm-ds,pgm-du,ekf,ukf --particles 7000 --runs 100 \\
        --seed 42 --workers 2 --out results/tricyclist

Exit status: 0 success (at least one run succeeded), 1 every run failed or the
results could not be written, 2 bad input (one ``gmfloc: error: ...`` line on
stderr, nothing written), 130 interrupted.

A subcommand is a pair of functions — ``add_arguments(parser)`` and
``run(args, argv) -> int`` — and one entry of :data:`SUBCOMMANDS`.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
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
    from gmfloc.plots import atomic_write

    atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))


def _command_line(argv: Sequence[str]) -> str:
    return shlex.join([PROG, *argv])


# --- tricyclist -------------------------------------------------------------------
def _tricyclist_arguments(p: argparse.ArgumentParser) -> None:
    from gmfloc.benchmarks.tricyclist import DEFAULT_FILTERS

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
                   help="output directory for results.json, table.md, rmse.png, nees.png "
                        "(default: %(default)s)")
    p.add_argument("--json", action="store_true",
                   help="print the JSON report to stdout instead of the table")
    p.add_argument("--option", action="append", default=[], metavar="FILTER.KEY=VALUE",
                   help="filter option override, repeatable (VALUE parsed as JSON if it can "
                        "be), e.g. --option gmf.mi_bound=project")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _tricyclist_run(args: argparse.Namespace, argv: list[str]) -> int:
    from gmfloc.benchmarks.tricyclist import (
        _AllRunsFailed,
        describe_runs,
        format_table,
        run_tricyclist_study,
        validate_setup,
    )
    from gmfloc.montecarlo import default_workers

    filters = [f.strip() for f in args.filters.split(",") if f.strip()]
    if args.particles < 1:
        raise UsageError(f"--particles: expected a positive integer, got {args.particles}")
    if args.runs < 1:
        raise UsageError(f"--runs: expected a positive integer, got {args.runs}")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers: expected a positive integer, got {args.workers}")
    options = parse_filter_options(args.option)
    out = Path(args.out)
    _check_out_dir(out)
    try:
        options = validate_setup(filters, args.particles, options)
    except GmflocError as exc:
        raise UsageError(str(exc)) from None
    workers = args.workers if args.workers is not None else default_workers()

    try:
        report = run_tricyclist_study(
            filters,
            n_particles=args.particles,
            n_runs=args.runs,
            seed=args.seed,
            workers=workers,
            scheduler=args.scheduler,
            options=options,
            progress=not args.no_progress,
        )
    except _AllRunsFailed as exc:
        _report_failures(exc.study.failures)
        _err(f"all {args.runs} runs failed; nothing written")
        return 1
    except GmflocError as exc:  # bad input found by the harness (e.g. the scheduler)
        raise UsageError(str(exc)) from None

    command = _command_line(argv)
    report["config"]["command"] = command
    _report_failures(report["failed_runs"])
    table = format_table(report)
    try:
        _write_outputs(out, report, table, command)
    except OSError as exc:
        _err(f"cannot write results to {str(out)!r}: {exc}")
        return 1
    if args.json:
        print(json.dumps(report, indent=2, allow_nan=False))
    else:
        print(table)
    if not args.no_progress:
        print(describe_runs(report) + f"; written to {out}", file=sys.stderr)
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
    from gmfloc.benchmarks.tricyclist import NEES_BOUND
    from gmfloc.models.tricyclist import DT
    from gmfloc.plots import plot_nees, plot_rmse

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
    from gmfloc.cli_radio import add_radio_arguments

    add_radio_arguments(p)


def _radio_run(args: argparse.Namespace, argv: list[str]) -> int:
    from gmfloc.cli_radio import run_radio

    return run_radio(args, argv)


def _demo_arguments(p: argparse.ArgumentParser) -> None:
    from gmfloc.cli_radio import add_demo_arguments

    add_demo_arguments(p)


def _demo_run(args: argparse.Namespace, argv: list[str]) -> int:
    from gmfloc.cli_radio import run_demo

    return run_demo(args, argv)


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
