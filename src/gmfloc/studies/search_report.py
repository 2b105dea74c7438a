"""The report folder of a search study (``gmfloc radio search``).

:func:`write_report` writes into ``out``: ``results.json`` (the report of
:func:`gmfloc.studies.search.run_search_study`), ``table.md`` (the tables and the command
that produced them) and, per scenario ``S`` (:func:`gmfloc.studies.radio.scenario_file_names`):
``S_paths.png`` (run 0: every policy's robot paths on the map with each robot's belief at
its stop, :func:`gmfloc.radio.plots.search.plot_search_paths`), ``S_time_to_find.png`` (the
CDF of the time to find per policy over every run) and ``S_search.gif`` (run 0, the first
policy, the first robot: its belief and path every 10 s,
:func:`gmfloc.radio.plots.animate_belief`, written with matplotlib's ``PillowWriter``).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from gmfloc.files import atomic_write
from gmfloc.radio.plots import animate_belief
from gmfloc.radio.plots.search import plot_search_paths, plot_time_to_find_cdf
from gmfloc.studies.radio import scenario_file_names

__all__ = ["write_report"]


def _text(path: Path, text: str) -> None:
    atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))


def write_report(out: str | Path, report: Mapping[str, Any], captures: Mapping[str, Any],
                 table: str, command: str) -> Path:
    """Write the report folder (module docstring); return its path."""
    from gmfloc.radio.sim import load_scenario

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _text(out / "results.json", json.dumps(report, indent=2, allow_nan=False) + "\n")
    c = report["config"]
    _text(out / "table.md",
          f"# Autonomous search: {c['filter']} N = {c['particles']}, {c['runs']} runs per "
          f"scenario\n\n{table}\n\nProduced by:\n\n```sh\n{command}\n```\n")
    names = scenario_file_names(list(report["scenarios"]))
    max_t = float(c["settings"]["max_time_s"])
    for s, fname in zip(report["scenarios"], names, strict=True):
        sc = load_scenario(s)
        pol = report["scenarios"][s]["policies"]
        plot_time_to_find_cdf({p: m["times_to_find_s"] for p, m in pol.items()},
                              out / f"{fname}_time_to_find.png", max_time_s=max_t,
                              title=f"Time to find a source: {s}, {c['runs']} runs × "
                                    f"{len(sc.sources)} sources")
        cap = captures.get(s)
        if not cap:
            continue
        panels = {}
        for p, v in cap.items():
            panels[p] = {
                "tracks": v["tracks"],
                "sources": {r: sc.sources[sc.assignment[r]] for r in v["tracks"]},
                "estimates": {r: np.asarray(b.moments()[0])[:2]
                              for r, b in v["stop_beliefs"].items()},
                "beliefs": v["stop_beliefs"],
            }
        plot_search_paths(sc.floorplan.walls, panels, out / f"{fname}_paths.png",
                          title=f"Autonomous search on {s}, run 0")
        first = next(iter(cap))
        frames = cap[first]["frames"]
        if frames:
            animate_belief(frames, out / f"{fname}_search.gif", walls=sc.floorplan.walls,
                           title=f"{first} search on {s}: robot {cap[first]['first_robot']}",
                           grid_n=70)
    return out
