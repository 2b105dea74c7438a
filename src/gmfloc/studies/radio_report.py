"""The report folder of a radio study: JSON, the tables and every figure.

:func:`write_report` writes into ``out``:

- ``results.json`` — the report of :func:`gmfloc.studies.radio.run_radio_bench`;
- ``table.md`` — Tables V/VI with the command that produced them;
- per scenario ``S`` (the scenario's name made safe,
  :func:`gmfloc.studies.radio.scenario_file_names`: ``los`` for ``los`` and for
  ``/data/los.json``; never a path, so every file is inside ``out``):
  ``S_environment.png`` (walls, tracks, sources, final
  estimates of run 0), ``S_error.png`` (mean position error vs time),
  ``S_beliefs.png`` (run 0, first robot: PF particles, PGM cluster ellipses,
  GMF density at a few times — the ring), ``S_gmf_belief.gif``;
- over all scenarios: ``violin_error.png`` (time-averaged error per (run,
  robot) pair), ``violin_time.png`` (iteration times), ``error_vs_time.png``
  (error vs iteration time with means and 2σ ellipses, per scenario and averaged).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from gmfloc.files import atomic_write
from gmfloc.radio import plots as rp
from gmfloc.studies.radio import scenario_file_names

__all__ = ["write_report"]


def _text(path: Path, text: str) -> None:
    atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))


def write_report(
    out: str | Path,
    report: Mapping[str, Any],
    captures: Mapping[str, Any],
    table: str,
    command: str,
    title: str = "Radio source localisation",
) -> Path:
    """Write the report folder (see the module docstring); return its path."""
    from gmfloc.radio.sim import load_scenario

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _text(out / "results.json", json.dumps(report, indent=2, allow_nan=False) + "\n")
    c = report["config"]
    _text(
        out / "table.md",
        f"# {title}: N = {c['particles']}, {c['runs']} runs per scenario\n\n{table}\n\n"
        "Errors: time-averaged position error per (run, robot) pair, mean ± std over pairs; "
        "iteration: wall time of predict + update + estimate on steps with a reading, "
        "median (interquartile range) over those iterations.\n\n"
        f"Produced by:\n\n```sh\n{command}\n```\n",
    )
    violin_err: dict[str, list[float]] = {}
    violin_time: dict[str, list[float]] = {}
    points: dict[str, dict[str, np.ndarray]] = {}
    file_names = dict(zip(report["scenarios"], scenario_file_names(list(report["scenarios"])),
                          strict=True))
    for s, sc in report["scenarios"].items():
        fp = load_scenario(s).floorplan
        name_s = file_names[s]
        detail = sc["detail"]
        pts = {}
        for name, d in detail.items():
            e = np.asarray(d["pair_mean_error_m"], dtype=float)
            t = 1e3 * np.asarray(d["pair_iteration_time_s"], dtype=float)
            pts[name] = np.column_stack([e, t])
            violin_err.setdefault(name, []).extend(e.tolist())
            violin_time.setdefault(name, []).extend(
                (1e3 * np.asarray(d["iteration_time_sample_s"], dtype=float)).tolist()
            )
        points[s] = pts
        tracks = {name: np.array(d["error_tracks_k"], dtype=float) if "error_tracks_k" in d
                  else np.asarray(d["error_mean_k"], dtype=float)[None]  # an older report
                  for name, d in detail.items()}
        n_tracks = len(sc["pairs"])
        rp.plot_error_vs_time(
            tracks, out / f"{name_s}_error.png", unit="track",
            bound=sc["bound"]["rmse_m"] if "bound" in sc else None,
            title=f"{s}: position error over time ({sc['n_runs_ok']} runs × "
                  f"{n_tracks // max(sc['n_runs_ok'], 1)} robots = {n_tracks} tracks)",
        )
        cap = captures.get(s)
        if not cap:
            continue
        rp.plot_environment(
            fp.walls, cap["tracks"], cap["sources"], cap["estimates"],
            out / f"{name_s}_environment.png", area=fp.area, start_box=fp.start_box,
            title=f"{s}: environment, robot tracks, sources and final estimates (run 0)",
        )
        robot = next(iter(cap["beliefs"]), None)
        if robot is None:
            continue
        track = np.asarray(cap["tracks"][robot])
        snaps = [
            {"time": float(k - 1), "robot_xy": track[k - 1], "track": track[:k],
             "source": cap["sources"][robot], "beliefs": beliefs}
            for k, beliefs in sorted(cap["beliefs"][robot].items())
        ]
        rp.plot_belief_snapshots(
            snaps, out / f"{name_s}_beliefs.png", walls=fp.walls,
            title=f"{s}: beliefs of robot {robot}'s filters (run 0)",
        )
        frames = cap["frames"].get(robot)
        if frames:
            rp.animate_belief(
                [{"time": float(k - 1), "robot_xy": track[k - 1], "track": track[:k],
                  "source": cap["sources"][robot], "belief": b}
                 for k, b in sorted(frames.items())],
                out / f"{name_s}_gmf_belief.gif", walls=fp.walls,
                title=f"{s}: GMF belief of robot {robot} (run 0)",
            )
    rp.plot_violins(
        {k: np.asarray(v) for k, v in violin_err.items()}, out / "violin_error.png",
        ylabel="time-averaged position error (m)",
        title="Position error per (run, robot), all scenarios",
    )
    rp.plot_violins(
        {k: np.asarray(v) for k, v in violin_time.items()}, out / "violin_time.png",
        ylabel="iteration time (ms)", title="Iteration time, all scenarios", log=True,
    )
    rp.plot_error_time_scatter(points, out / "error_vs_time.png")
    return out

