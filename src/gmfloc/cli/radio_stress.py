"""``gmfloc radio stress``: the stress suite (:mod:`gmfloc.studies.stress`).

Writes ``OUT/stress.json`` (the report), ``OUT/stress.md`` (its tables) and, for the
variant with a ``z`` column, its logs under ``OUT/logs/``; ``--json`` also prints the
report. Registered in ``gmfloc radio`` by :func:`add_stress_action`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from gmfloc.cli.common import (
    UsageError,
    check_out_dir,
    command_line,
    filter_options_from_cli,
    split_names,
    write_text,
)

__all__ = ["add_stress_action"]


def _ints(text: str) -> list[int]:
    try:
        return [int(v) for v in split_names(text)]
    except ValueError:
        raise UsageError(f"--variants: expected comma-separated integers, got {text!r}") from None


def _stress(args: argparse.Namespace, argv: list[str]) -> int:
    from gmfloc.studies.stress import (
        DEFAULT_DATASETS,
        DEFAULT_FILTERS,
        SIM_DATASETS,
        VARIANTS,
        run_stress,
    )
    from gmfloc.studies.stress_report import format_report

    out = Path(args.out)
    check_out_dir(out)
    variants = _ints(args.variants) if args.variants else list(VARIANTS)
    datasets = split_names(args.datasets) if args.datasets else (
        list(SIM_DATASETS[:1]) if args.quick else list(DEFAULT_DATASETS))
    filters = split_names(args.filters) if args.filters else list(DEFAULT_FILTERS)
    particles = args.particles if args.particles is not None else (50 if args.quick else 1000)
    for name, v in (("particles", particles), ("seeds", args.seeds), ("workers", args.workers)):
        if v < 1:
            raise UsageError(f"--{name}: expected a positive integer, got {v}")
    (out / "logs").mkdir(parents=True, exist_ok=True)
    options = filter_options_from_cli(args.option)
    report = run_stress(variants, datasets, filters, particles, args.seeds, args.workers,
                        quick=args.quick, tmp_dir=out / "logs", options=options)
    report["command"] = command_line(argv)
    write_text(out / "stress.json", json.dumps(report, indent=1) + "\n")
    write_text(out / "stress.md", format_report(report, f"`{report['command']}`\n") + "\n")
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        print(f"written {out / 'stress.json'} and {out / 'stress.md'}")
    return 1 if report["failures"] else 0


def add_stress_action(sub: argparse._SubParsersAction) -> None:
    """Add the ``stress`` action to the ``gmfloc radio`` sub-parsers ``sub``."""
    st = sub.add_parser("stress", help="every filter on data built to break it (robustness)")
    st.add_argument("--out", required=True, help="output directory: stress.json, stress.md")
    st.add_argument("--variants", default=None,
                    help="comma-separated variant ids 0-8 (default: all; 0 = unchanged data)")
    st.add_argument("--datasets", default=None,
                    help="comma-separated: los, nlos (simulated), kolakowski-ble-flat, "
                         "danis-ble-tracks, powder-frs-walking (default: all; --quick: los)")
    st.add_argument("--filters", default=None,
                    help="comma-separated methods: registered filters, or NAME+offset / "
                         "NAME+slope for a filter estimating the transmit power's offset / "
                         "the path-loss slope, NAME+generic on the generic model of an "
                         "uncalibrated radio, NAME+walls on the map-aware model (simulator "
                         "only) (default: the suite's DEFAULT_FILTERS, gmf,pf,pgm-ds,pgm-du,"
                         "ekf,gmf+offset,gmf+slope,gmf+generic,gmf+walls)")
    st.add_argument("--particles", type=int, default=None,
                    help="N (default: 1000; --quick: 50)")
    st.add_argument("--seeds", type=int, default=1, help="seeds per job (default: 1)")
    st.add_argument("--workers", type=int, default=1, help="processes (default: 1)")
    st.add_argument("--quick", action="store_true",
                    help="a smoke size: 30 s simulated runs, 6 s pauses, N = 50, los only")
    st.add_argument("--option", action="append", default=[], metavar="FILTER.KEY=VALUE",
                    help="a filter option over the radio preset (repeatable; NAME+offset, "
                         "NAME+slope and NAME+generic take NAME's; NAME+walls NAME's over "
                         "the map-aware preset)")
    st.add_argument("--json", action="store_true", help="print the JSON report")
    st.set_defaults(_radio=_stress)
