"""``gmfloc bench speed``: the command line of :mod:`gmfloc.studies.speed`.

::

    gmfloc bench speed [--filters gmf,pf,...] [--models radio,tricyclist]
        [--sizes 100,300,1000] [--steps 30] [--seed 1] [--no-peers] [--quick]
        [--json] [--out DIR]

Writes ``DIR/speed.json`` and ``DIR/speed.png`` (default ``results/speed``) and
prints the tables (``--json``: the JSON report instead). Bad input: exit 2, one
``gmfloc: error: ...`` line, nothing written. The default run takes a few
minutes at most (about one on the development machine); ``--quick`` a few seconds.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from gmfloc.cli.common import (
    Parser,
    UsageError,
    check_out_dir,
    command_line,
    nonneg_int,
    split_names,
    write_text,
)

__all__ = ["add_bench_arguments", "run_bench"]


def add_bench_arguments(p: argparse.ArgumentParser) -> None:
    """The ``bench`` actions (``speed``)."""
    from gmfloc.studies.speed import ALL_FILTERS, DEFAULT_SIZES, MODELS

    sub = p.add_subparsers(dest="bench_command", metavar="ACTION", parser_class=Parser)
    s = sub.add_parser("speed", help="time one filter step vs N, against a floor and peers")
    s.add_argument("--filters", default=",".join(ALL_FILTERS),
                   help="comma-separated filters (default: %(default)s)")
    s.add_argument("--models", default=",".join(MODELS),
                   help="comma-separated models (default: %(default)s)")
    s.add_argument("--sizes", default=None,
                   help="comma-separated N (default: " + ",".join(map(str, DEFAULT_SIZES))
                   + "; PGM capped at 30000)")
    s.add_argument("--steps", type=int, default=None,
                   help="timed steps per point (default 30, fewer above N = 3000)")
    s.add_argument("--seed", type=nonneg_int, default=1)
    s.add_argument("--no-peers", action="store_true", help="skip the loop / Stone Soup peers")
    s.add_argument("--quick", action="store_true", help="tiny sizes, for smoke tests")
    s.add_argument("--json", action="store_true", help="print the JSON report")
    s.add_argument("--out", default="results/speed",
                   help="directory for speed.json and speed.png (default: %(default)s)")
    s.set_defaults(_bench=_speed)


def _speed(args: argparse.Namespace, argv: list[str]) -> int:
    from gmfloc.errors import GmflocError
    from gmfloc.studies.speed import check_config, format_report, plot_speed, run_speed

    filters, models = split_names(args.filters), split_names(args.models)
    sizes = None
    if args.sizes is not None:
        try:
            sizes = [int(t) for t in split_names(args.sizes)]
        except ValueError:
            raise UsageError(f"--sizes: expected comma-separated integers, "
                                 f"got {args.sizes!r}") from None
    steps = args.steps if args.steps is not None else (3 if args.quick else 30)
    try:
        check_config(filters, models, sizes if sizes is not None else [100], steps,
                     1 if args.quick else 3)
    except GmflocError as exc:
        raise UsageError(str(exc)) from None
    out = Path(args.out)
    check_out_dir(out)
    report = run_speed(filters, models, sizes, steps, seed=args.seed, peers=not args.no_peers,
                       quick=args.quick,
                       progress=None if args.json else (lambda m: print(m, file=sys.stderr)))
    report["config"]["command"] = command_line(argv)
    out.mkdir(parents=True, exist_ok=True)
    text = json.dumps(report, indent=2, allow_nan=False)
    write_text(out / "speed.json", text + "\n")
    plot_speed(report, out / "speed.png")
    print(text if args.json else format_report(report) + f"\nwrote {out / 'speed.json'}, "
          f"{out / 'speed.png'}")
    return 0


def run_bench(args: argparse.Namespace, argv: list[str]) -> int:
    """Run the ``bench`` action ``args`` names; return the exit status."""
    if getattr(args, "_bench", None) is None:
        raise UsageError("bench: expected an action: speed")
    return args._bench(args, argv)
