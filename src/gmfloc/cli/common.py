"""What every ``gmfloc`` subcommand shares: the parser class, bad input, the output
directory, ``--option``, and the checkpoints behind ``--resume``.

Exit status of every command: 0 success, 1 the work failed or its results could not be
written, 2 bad input (one ``gmfloc: error: ...`` line on stderr, nothing written — a
command raises :class:`UsageError` and :func:`gmfloc.cli.main.main` prints it), 130
interrupted.

Crash-safe studies: while a study runs, every successful run is written to
``OUT/.runs/`` (:data:`CHECKPOINT_DIR`; atomically, as data-only JSON, see
:mod:`gmfloc.studies.checkpoints`). A study takes the lock of ``OUT/.runs`` before it
reads or writes anything there (:func:`lock_study`) and holds it to its end: a second
study on the same directory is bad input and touches nothing. After an interruption
``--resume OUT`` runs only the missing (or failed) runs with the study's saved settings
(:func:`resume_manifest`, which refuses run files of an older gmfloc, :func:`saved_fields`,
:func:`check_study_size`, :func:`check_saved_setup`, :func:`saved_command`: a manifest
of the wrong shape is bad input, with nothing written); study options given with it that
differ from the saved ones are bad input (:func:`explicit_options`,
:func:`run_conflicts`, :func:`option_out_conflicts`, :func:`refuse_conflicts`). A new
study refuses to start over an unfinished one (:func:`refuse_unfinished`), removes what
it made when it writes nothing (:func:`new_dirs`, :func:`discard`), says how to resume
on Ctrl-C (:func:`interrupted`) or when a run cannot be written, e.g. on a full disk
(:func:`write_failed`: the finished runs are kept, exit status 1), and ends with
:func:`finish_study`.

This module imports nothing heavy at import time (``gmfloc --help`` stays fast).
"""

from __future__ import annotations

import argparse
import contextlib
import errno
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

__all__ = [
    "CHECKPOINT_DIR",
    "MAX_PARTICLES",
    "PROG",
    "RESUME_COMMAND",
    "Parser",
    "Subcommand",
    "UsageError",
    "check_out_dir",
    "check_saved_setup",
    "check_study_size",
    "command_line",
    "discard",
    "explicit_options",
    "filter_options_from_cli",
    "finish_study",
    "interrupted",
    "lock_study",
    "manifest_file",
    "new_dirs",
    "nonneg_int",
    "option_out_conflicts",
    "print_error",
    "refuse_conflicts",
    "refuse_unfinished",
    "require_positive",
    "resume_manifest",
    "run_checkpointed",
    "run_conflicts",
    "same_json",
    "saved_command",
    "saved_fields",
    "saved_kind",
    "split_names",
    "write_failed",
    "write_text",
]

#: the program name, in messages and in the command lines written to results
PROG = "gmfloc"

#: the checkpoint directory inside an output directory (exists while a study is unfinished)
CHECKPOINT_DIR = ".runs"

#: the command that resumes each kind of study
RESUME_COMMAND = {"tricyclist": f"{PROG} tricyclist", "radio": f"{PROG} radio bench",
                  "search": f"{PROG} radio search"}

#: the most particles / components a study may have
MAX_PARTICLES = 10_000_000

#: options that may accompany --resume (they do not change the results)
_RESUME_FREE = ("--workers, --scheduler, --json, --no-progress and, where the command has it, "
                "--bound")


class UsageError(Exception):
    """Bad command-line input: exit status 2 with one line on stderr."""


class Parser(argparse.ArgumentParser):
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


# --- messages and small argument checks ---------------------------------------------
def print_error(message: str) -> None:
    """``gmfloc: error: MESSAGE`` on stderr, on one line."""
    print(f"{PROG}: error: {' '.join(str(message).split())}", file=sys.stderr)


def nonneg_int(text: str) -> int:
    """argparse ``type=`` for a non-negative integer (a seed)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a non-negative integer, got {text!r}"
        ) from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return v


def require_positive(name: str, value: int | None) -> None:
    """Bad input unless ``--NAME``'s ``value`` is ``None`` (not given) or at least 1."""
    if value is not None and value < 1:
        raise UsageError(f"--{name}: expected a positive integer, got {value}")


def check_study_size(particles: int, runs: int, where: str = "") -> None:
    """Bad input unless ``1 <= particles <= MAX_PARTICLES`` and ``1 <= runs <=``
    :data:`gmfloc.studies.montecarlo.MAX_RUNS` (``where``: a prefix for the message)."""
    from gmfloc.studies.montecarlo import MAX_RUNS

    for name, value, most in (("particles", particles, MAX_PARTICLES), ("runs", runs, MAX_RUNS)):
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= most:
            raise UsageError(f"{where}--{name}: expected an integer from 1 to {most}, "
                             f"got {value!r}")


def split_names(text: str) -> list[str]:
    """``"gmf, pf,,"`` → ``["gmf", "pf"]``: a comma-separated list, blanks dropped."""
    return [t.strip() for t in text.split(",") if t.strip()]


def filter_options_from_cli(
    items: Sequence[str], default_filter: str | None = None
) -> dict[str, dict[str, Any]]:
    """The ``--option`` values: ``["gmf.mi_bound=project", "pf.ess_threshold=0.5"]`` →
    ``{"gmf": {"mi_bound": "project"}, "pf": {"ess_threshold": 0.5}}``.

    Each item is ``FILTER.KEY=VALUE``, parsed and checked against the filter's option
    declaration by :func:`gmfloc.filters.parse_option` (``VALUE`` is JSON when it is
    valid JSON, else the string); a later item overrides an earlier one. With
    ``default_filter`` (a command that runs one filter), an item may also be
    ``KEY=VALUE`` (for ``default_filter``), an item for another filter is bad input,
    and the result is ``{default_filter: {...}}`` (possibly empty). Raises
    :class:`UsageError`.
    """
    from gmfloc.errors import OptionError
    from gmfloc.filters import parse_option

    out: dict[str, dict[str, Any]] = {} if default_filter is None else {default_filter: {}}
    for item in items:
        try:
            name, key, value = parse_option(item, default_filter)
        except OptionError as exc:
            raise UsageError(f"--option: {exc}") from None
        if default_filter is not None and name != default_filter:
            raise UsageError(
                f"--option: {item!r} is for filter {name!r}, not {default_filter!r}"
            )
        out.setdefault(name, {})[key] = value
    return out


# --- output files ----------------------------------------------------------------------
def check_out_dir(out: Path) -> None:
    """Fail early if ``out`` could not be created or written (creates nothing)."""
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out: {str(out)!r} exists and is not a directory")
    anc = out.resolve()
    while not anc.exists():
        anc = anc.parent
    if not anc.is_dir() or not os.access(anc, os.W_OK | os.X_OK):
        raise UsageError(f"--out: cannot create or write {str(out)!r} ({str(anc)!r} not writable)")


def write_text(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :mod:`gmfloc.files`)."""
    from gmfloc.files import atomic_write

    atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))


def command_line(argv: Sequence[str]) -> str:
    """``gmfloc ARGV…`` as one shell-quoted line (recorded in results files)."""
    return shlex.join([PROG, *argv])


def same_json(a: Any, b: Any) -> bool:
    """Whether ``a`` and ``b`` are the same as JSON (key order aside)."""
    return json.dumps(a, sort_keys=True, default=str) == json.dumps(b, sort_keys=True, default=str)


# --- checkpoints and --resume ------------------------------------------------------------
def manifest_file(out: Path, kind: str) -> Path:
    """The manifest a ``kind`` (``"tricyclist"`` / ``"radio"`` / ``"search"``) study keeps
    in ``out``."""
    from gmfloc.studies.checkpoints import MANIFEST
    from gmfloc.studies.radio import BENCH_MANIFEST
    from gmfloc.studies.search import SEARCH_MANIFEST

    name = {"tricyclist": MANIFEST, "search": SEARCH_MANIFEST}.get(kind, BENCH_MANIFEST)
    return out / CHECKPOINT_DIR / name


def saved_kind(out: Path) -> str | None:
    """``"tricyclist"`` / ``"radio"`` when ``out`` holds an unfinished study of that kind."""
    for kind in RESUME_COMMAND:
        if manifest_file(out, kind).is_file():
            return kind
    return None


def refuse_unfinished(out: Path, command: str, kind: str) -> None:
    """A new study must not overwrite the checkpoints of an unfinished one."""
    found = saved_kind(out)
    if found is not None:
        cmd = command if found == kind else RESUME_COMMAND[found]
        raise UsageError(
            f"--out: {str(out)!r} holds an unfinished {found} study ({out / CHECKPOINT_DIR}): "
            f"continue it with '{cmd} --resume {out}' or delete {out / CHECKPOINT_DIR} to "
            f"start afresh"
        )


def lock_study(held: contextlib.ExitStack, ckpt: Path, create: bool) -> None:
    """Take ``ckpt``'s lock (:func:`gmfloc.studies.checkpoints.locked`; ``create``: make
    the directory first) until ``held`` closes; bad input when another study holds it
    (then nothing was touched)."""
    from gmfloc.studies.checkpoints import locked

    try:
        held.enter_context(locked(ckpt, create=create))
    except GmflocError as exc:
        raise UsageError(str(exc)) from None


def _pickled_runs(ckpt: Path) -> bool:
    from gmfloc.studies.checkpoints import has_pickled_runs

    subdirs = [d for d in ckpt.iterdir() if d.is_dir() and not d.is_symlink()]
    return any(has_pickled_runs(d) for d in [ckpt, *subdirs])


def resume_manifest(
    text: str, kind: str, held: contextlib.ExitStack | None = None
) -> tuple[Path, dict[str, Any]]:
    """``(directory, manifest)`` of the ``kind`` study ``--resume text`` continues; with
    ``held``, the study's lock is taken first (and kept until ``held`` closes)."""
    from gmfloc.studies.checkpoints import read_manifest

    out = Path(text)
    if not out.is_dir():
        raise UsageError(f"--resume: {text} has no study to resume (no such directory)")
    ckpt = out / CHECKPOINT_DIR
    if held is not None and ckpt.is_dir() and not ckpt.is_symlink():
        lock_study(held, ckpt, create=False)
    if ckpt.is_dir() and _pickled_runs(ckpt):
        raise UsageError(f"--resume: checkpoint {ckpt} holds run files of an older gmfloc "
                         f"(pickle); they are not read — delete {ckpt} and start again")
    path = manifest_file(out, kind)
    try:
        manifest = read_manifest(path)
    except GmflocError as exc:
        raise UsageError(f"--resume: {exc}") from None
    if manifest is None:
        other = saved_kind(out)
        if other is not None and other != kind:
            raise UsageError(
                f"--resume: {text} has no {kind} study to resume (it holds a {other} study: "
                f"'{RESUME_COMMAND[other]} --resume {text}')"
            )
        raise UsageError(
            f"--resume: {text} has no study to resume (no {path}: an output directory holds "
            f"one only while its study runs or after it was interrupted)"
        )
    return out, manifest


def saved_fields(manifest: Any, path: Path, fields: dict[str, type]) -> dict[str, Any]:
    """``manifest``'s ``fields`` (name → expected type), or a usage error."""
    if not isinstance(manifest, dict):
        raise UsageError(f"--resume: {path} is not a usable study manifest (not an object)")
    for name, typ in fields.items():
        value = manifest.get(name)
        if not isinstance(value, typ) or isinstance(value, bool):
            raise UsageError(f"--resume: {path} is not a usable study manifest "
                             f"(bad or missing {name!r})")
    return {name: manifest[name] for name in fields}


def _short_json(value: Any) -> str:
    text = json.dumps(value, default=str)
    return text if len(text) <= 40 else text[:37] + "..."


def _bad_manifest(path: Path, what: str) -> UsageError:
    return UsageError(f"--resume: {path} is not a usable study manifest ({what})")


def check_saved_setup(cfg: dict[str, Any], path: Path) -> None:
    """Bad input unless a saved study's ``filters`` (names), ``particles``, ``runs``,
    ``seed`` and ``options`` (``{filter: {key: value}}``) have the types and ranges a
    study can have (a crafted manifest: one error line, nothing run or written)."""
    filters = cfg["filters"]
    if not (isinstance(filters, list) and 1 <= len(filters) <= 64 and all(
            isinstance(f, str) and 0 < len(f) <= 64 for f in filters)):
        raise _bad_manifest(path, "bad 'filters': expected a list of filter names")
    options = cfg["options"]
    if not (isinstance(options, dict) and all(
            isinstance(v, dict) and all(isinstance(k, str) for k in v)
            for v in options.values())):
        raise _bad_manifest(path, "bad 'options': expected {filter: {option: value}}")
    seed = cfg["seed"]
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**128:
        raise _bad_manifest(path, "bad 'seed': expected a non-negative integer")
    from gmfloc.studies.montecarlo import MAX_RUNS

    for name, most in (("particles", MAX_PARTICLES), ("runs", MAX_RUNS)):
        value = cfg[name]
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= most:
            raise _bad_manifest(path, f"bad {name!r}: expected an integer from 1 to {most}, "
                                      f"got {_short_json(value)}")


def saved_command(manifest: dict[str, Any], argv: Sequence[str]) -> str:
    """The command line that started the saved study, else this one's."""
    meta = manifest.get("meta")
    command = meta.get("command") if isinstance(meta, dict) else None
    return command if isinstance(command, str) else command_line(argv)


def explicit_options(args: argparse.Namespace, argv: Sequence[str]) -> set[str]:
    """The ``dest`` of each option given on the command line (not left at its default).

    Re-parses the sub-command's part of ``argv`` into a namespace pre-filled with a
    marker: argparse leaves it alone for the options that are not given. The
    sub-command's parser is ``args._study_parser`` (set with ``set_defaults``).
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


def run_conflicts(args: argparse.Namespace, given: set[str], cfg: dict[str, Any]) -> list[str]:
    """``--filters``, ``--particles``, ``--runs``, ``--seed`` given explicitly with ``--resume``
    that disagree with the saved study ``cfg`` (one message each)."""
    conflicts = []
    if "filters" in given:
        filters = split_names(args.filters)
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
            same = same_json(resolve(filter_options_from_cli(args.option)), cfg["options"])
        except errors:
            same = False
        if not same:
            conflicts.append("--option " + " --option ".join(args.option)
                             + f" (the study's options: {json.dumps(cfg['options'])})")
    if "out" in given and Path(args.out).resolve() != out.resolve():
        conflicts.append(f"--out {args.out} (a resumed study writes to {out})")
    return conflicts


def refuse_conflicts(out: Path, conflicts: Sequence[str]) -> None:
    """Bad input when a resumed study was given ``conflicts`` (messages) with its settings."""
    if conflicts:
        verb = "conflicts" if len(conflicts) == 1 else "conflict"
        raise UsageError(
            f"--resume: {', '.join(conflicts)} {verb} with the study in {out}; a resumed "
            f"study keeps its own settings (only {_RESUME_FREE} may be given)"
        )


# --- a study's life: start, interruption, end ------------------------------------------
def new_dirs(out: Path) -> list[Path]:
    """The directories that creating ``out`` would create, deepest first."""
    missing = []
    p = out.absolute()
    while not p.exists():
        missing.append(p)
        p = p.parent
    return missing


def discard(ckpt: Path, made: Sequence[Path]) -> None:
    """Remove a new study's checkpoints and, if empty, the directories made for them
    (``made``, deepest first, from :func:`new_dirs`): on bad input or when every run
    failed, nothing is left behind."""
    shutil.rmtree(ckpt, ignore_errors=True)
    for d in made:
        try:
            d.rmdir()
        except FileNotFoundError:
            continue
        except OSError:
            break


def _finished_runs(ckpt: Path) -> int:
    from gmfloc.studies.checkpoints import completed_runs

    return len(completed_runs(ckpt)) + sum(
        len(completed_runs(d)) for d in (ckpt.iterdir() if ckpt.is_dir() else ()) if d.is_dir()
    )


def interrupted(ckpt: Path, out: Path, command: str, made: Sequence[Path] | None) -> int:
    """Ctrl-C: say how to resume; return 130 (``made``: a new study's :func:`new_dirs`,
    discarded when not one run finished; ``None`` when resuming)."""
    n = _finished_runs(ckpt)
    if saved_kind(out) is None or (n == 0 and made is not None):
        if made is not None:
            discard(ckpt, made)
        print_error("interrupted")
    else:
        print_error(f"interrupted; {n} finished run{'' if n == 1 else 's'} kept in {ckpt}: "
                    f"continue with '{command} --resume {out}'")
    return 130


def write_failed(exc: BaseException, ckpt: Path, out: Path, command: str) -> int:
    """A run could not be written (``exc``, a
    :class:`~gmfloc.studies.checkpoints.CheckpointWriteError`): keep every finished run,
    say how to go on, return 1."""
    n = _finished_runs(ckpt)
    full = getattr(exc, "errno", None) in (errno.ENOSPC, errno.EDQUOT)
    todo = "free space" if full else "fix that"
    print_error(f"{exc}; {n} finished run{'' if n == 1 else 's'} kept in {ckpt}: {todo} and "
                f"run '{command} --resume {out}'")
    return 1


def run_checkpointed(
    run: Callable[[], Any], ckpt: Path, out: Path, command: str, made: Sequence[Path],
    resume: bool,
) -> tuple[Any, int | None]:
    """``(run(), None)``, or ``(None, exit status)`` when the study did not finish: a run
    that could not be written (:func:`write_failed`), every run failed (1, nothing
    written), bad input (a :class:`UsageError`; a new study's checkpoints discarded) or
    Ctrl-C (:func:`interrupted`)."""
    from gmfloc.studies.checkpoints import CheckpointWriteError

    try:
        return run(), None
    except CheckpointWriteError as exc:  # a full disk: the finished runs stay
        return None, write_failed(exc, ckpt, out, command)
    except GmflocError as exc:
        if not resume:
            discard(ckpt, made)
        if "runs failed" in str(exc):
            print_error(f"{exc}; nothing written")
            return None, 1
        raise UsageError(str(exc)) from None
    except KeyboardInterrupt:
        return None, interrupted(ckpt, out, command, None if resume else made)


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
        print_error(f"cannot write results to {str(out)!r}: {exc}; the runs are kept in {ckpt} "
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
