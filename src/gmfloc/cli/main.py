"""The ``gmfloc`` command line: the entry point :func:`main` and :func:`build_parser`.

::

    gmfloc tricyclist --filters gmf,pf,pgm-ds,pgm-du,ekf,ukf --particles 7000 --runs 100 \\
        --seed 42 --workers 2 --out results/tricyclist
    gmfloc radio simulate | localize | calibrate | evaluate | bench | track ...
    gmfloc demo [--out DIR]
    gmfloc bench speed ...
    gmfloc data fetch [NAME]

Exit status: 0 success (at least one run succeeded), 1 every run failed or the
results could not be written, 2 bad input (one ``gmfloc: error: ...`` line on
stderr, nothing written), 130 interrupted.

:func:`main` is the last line of defence: a :class:`~gmfloc.errors.GmflocError`
(bad input the library found) that a command did not turn into a usage error is
one ``gmfloc: error: ...`` line and exit 2; so is an ``OSError`` that reaches it
(stdout closed or full — ``gmfloc radio track > /dev/full`` — or any other output
failure), after which stdout is pointed at ``/dev/null`` so that Python's own
flush at exit adds no second message; Ctrl-C (``SIGINT``) anywhere, start-up
included (``import gmfloc`` loads nothing heavy; this module's imports are guarded),
is ``gmfloc: error: interrupted`` and exit 130, without a traceback (also when the
interrupt lands inside a C extension's import and comes out as an ``ImportError``). (When the
interrupt came while a module was being imported, Python itself then ends the
process by SIGINT, its convention for an interrupted program: a shell reports that
as status 130 too.)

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
``run(args, argv) -> int`` — in its own module (:mod:`.tricyclist`, :mod:`.radio`,
:mod:`.bench`, all built on :mod:`.common`) and one entry of :data:`SUBCOMMANDS`.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Sequence


def _redeliver_interrupt(unraisable, _default=sys.unraisablehook) -> None:
    """``sys.unraisablehook``: a Ctrl-C that lands in a callback Python cannot raise from
    (e.g. the import machinery's module-lock weakref callback) would be printed as
    "Exception ignored … KeyboardInterrupt" with a traceback and then lost; it is
    delivered again to the main thread a moment later (``_thread.interrupt_main`` from a
    timer thread: raising it here, inside the hook, would only be "ignored" once more),
    so it ends the command like any other Ctrl-C."""
    if unraisable.exc_type is not None and issubclass(unraisable.exc_type, KeyboardInterrupt):
        import _thread
        import threading

        timer = threading.Timer(0.01, _thread.interrupt_main)
        timer.daemon = True
        timer.start()
        return
    _default(unraisable)


sys.unraisablehook = _redeliver_interrupt

_SIGINTS: list[int] = []  # the Ctrl-Cs seen while the command line loads


def _note_interrupt(signum: int, frame: object) -> None:
    """The start-up's ``SIGINT`` handler: Python's (raise :class:`KeyboardInterrupt`),
    remembered — an interrupt inside a C extension's import (NumPy's, importing
    ``datetime``) comes out as an ``ImportError`` instead."""
    _SIGINTS.append(signum)
    raise KeyboardInterrupt


signal.signal(signal.SIGINT, _note_interrupt)
try:  # Ctrl-C while the command line loads (NumPy …): a clean exit 130, no traceback
    from gmfloc.cli.bench import add_bench_arguments, run_bench
    from gmfloc.cli.common import PROG, Parser, Subcommand, UsageError, print_error
    from gmfloc.cli.data import add_data_arguments, run_data
    from gmfloc.cli.radio import add_radio_arguments, run_radio
    from gmfloc.cli.radio_study import add_demo_arguments, run_demo
    from gmfloc.cli.tricyclist import add_tricyclist_arguments, run_tricyclist
    from gmfloc.errors import GmflocError
    from gmfloc.runtime import tune_allocator
except (KeyboardInterrupt, ImportError) as exc:  # pragma: no cover - a matter of timing
    if isinstance(exc, ImportError) and not _SIGINTS:
        raise
    sys.stderr.write("gmfloc: error: interrupted\n")
    raise SystemExit(130) from None
finally:
    signal.signal(signal.SIGINT, signal.default_int_handler)

__all__ = ["SUBCOMMANDS", "build_parser", "main"]

SUBCOMMANDS: list[Subcommand] = [
    Subcommand(
        "demo",
        "the main job: simulate the nlos scenario, run the four filters, write a report",
        add_demo_arguments,
        run_demo,
    ),
    Subcommand(
        "radio",
        "radio source localisation: simulate, localize, calibrate, evaluate, bench, track, stress",
        add_radio_arguments,
        run_radio,
    ),
    Subcommand(
        "tricyclist",
        "Monte Carlo study of the blind tricyclist benchmark (the paper's table)",
        add_tricyclist_arguments,
        run_tricyclist,
    ),
    Subcommand(
        "bench",
        "speed benchmark: time per filter step vs N, a floor, peers (bench speed)",
        add_bench_arguments,
        run_bench,
    ),
    Subcommand(
        "data",
        "the real data sets: fetch them from their public sources (data fetch), data where",
        add_data_arguments,
        run_data,
    ),
]


def build_parser() -> Parser:
    """The ``gmfloc`` parser with one sub-parser per entry of :data:`SUBCOMMANDS`."""
    from gmfloc import __version__

    parser = Parser(prog=PROG, description="gmfloc: Gaussian mixture filtering studies")
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for cmd in SUBCOMMANDS:
        p = sub.add_parser(cmd.name, help=cmd.help, description=cmd.help)
        cmd.add_arguments(p)
        p.set_defaults(_run=cmd.run)
    return parser


def _silence_stdout() -> None:
    """Point stdout's file descriptor at ``/dev/null`` (when it has one): what is still
    buffered, flushed at exit, then goes nowhere instead of failing a second time."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # not a real file (e.g. captured)
        return
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, fd)
        os.close(null)
    except OSError:  # pragma: no cover - /dev/null missing
        pass


def _output_error(exc: OSError) -> int:
    """An output failure that reached :func:`main`: one error line, exit status 2."""
    _silence_stdout()
    what = exc.strerror or str(exc) or type(exc).__name__
    where = f"{exc.filename!r}: " if exc.filename else "cannot write the output (stdout): "
    try:
        print_error(f"{where}{what}")
    except OSError:  # pragma: no cover - stderr gone too
        pass
    return 2


def _run(argv: list[str]) -> int:
    tune_allocator()
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help / --version (0) or a usage error (2)
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    if getattr(args, "_run", None) is None:
        print_error(f"expected a command, one of: {', '.join(c.name for c in SUBCOMMANDS)} "
                    f"(see '{PROG} --help')")
        return 2
    try:
        return args._run(args, argv)
    except (UsageError, GmflocError) as exc:
        print_error(str(exc))
        return 2


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); return the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        try:
            return _run(argv)
        finally:
            sys.stdout.flush()  # a full or closed stdout fails here, not at exit
    except KeyboardInterrupt:
        print_error("interrupted")
        return 130
    except OSError as exc:
        return _output_error(exc)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
