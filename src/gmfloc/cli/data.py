"""``gmfloc data fetch [NAME …]``: download the real data sets into the user cache.

Each data set (all three without a name) comes from its public source, every file checked
by SHA-256 (:mod:`gmfloc.radio.datasets.fetch`), into ``~/.cache/gmfloc/real/<name>/``
(``$XDG_CACHE_HOME`` respected; ``--cache DIR`` elsewhere). The loaders look in
``$GMFLOC_REAL_DATA``, then ``../shared/data/real`` beside the repository, then that cache.
``gmfloc data where`` prints the folder the loaders read now.
"""

from __future__ import annotations

import argparse
import sys

from gmfloc.cli.common import Parser, UsageError, split_names

__all__ = ["add_data_arguments", "run_data"]


def add_data_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="data_command", metavar="ACTION", parser_class=Parser)
    f = sub.add_parser("fetch", help="download data sets (default: all) into the user cache, "
                                     "checking each file's SHA-256")
    f.add_argument("names", nargs="*", metavar="NAME",
                   help="kolakowski-ble-flat, danis-ble-tracks, powder-frs-walking")
    f.add_argument("--cache", default=None, metavar="DIR",
                   help="the folder to fill (default: ~/.cache/gmfloc/real)")
    f.set_defaults(_data=_fetch)
    w = sub.add_parser("where", help="the folder the data set loaders read now")
    w.set_defaults(_data=_where)


def _fetch(args: argparse.Namespace, argv: list[str]) -> int:
    from gmfloc.errors import GmflocError
    from gmfloc.radio.datasets.fetch import SOURCES, fetch_dataset

    names = [n for a in args.names for n in split_names(a)] or list(SOURCES)
    unknown = [n for n in names if n not in SOURCES]
    if unknown:
        raise UsageError(f"data fetch: unknown data set(s) {', '.join(unknown)}; expected "
                         f"{', '.join(SOURCES)}")
    for name in names:
        try:
            folder = fetch_dataset(name, args.cache,
                                   log=lambda line: print(line, file=sys.stderr))
        except GmflocError as exc:
            raise UsageError(str(exc)) from None
        print(folder)
    return 0


def _where(args: argparse.Namespace, argv: list[str]) -> int:
    from gmfloc.radio.datasets import data_root

    print(data_root())
    return 0


def run_data(args: argparse.Namespace, argv: list[str]) -> int:
    """Run the ``data`` action ``args`` names; return the exit status."""
    if getattr(args, "_data", None) is None:
        raise UsageError("data: expected an action: fetch, where")
    return args._data(args, argv)
