"""The posterior Cramér–Rao bound beside a finished study (``docs/bound.md``).

A tricyclist study: the bound of the study's scenario
(:func:`gmfloc.studies.tricyclist.tricyclist_bound`: the study's seed, ``--trajectories``
true trajectories; what ``gmfloc tricyclist --bound`` adds), and for several other seeds
(its Monte Carlo spread), added to the study's report in memory
(:func:`gmfloc.studies.tricyclist.add_bound`); ``bound.json`` next to it holds the bound
and the filters' ratios, ``rmse_bound.png`` the study's RMSE curves with the bound's, and
the table with the "× bound" column is printed.

A radio study (``gmfloc radio bench``): the bound of every (run, robot) pair of every
scenario (:func:`gmfloc.studies.radio_bound.add_scenario_bound`: the runs' seeds and the
study's model), with each filter's RMSE and ratios, in ``bound.json``.

The study's own files are not changed.

    python scripts/study_bound.py docs/results/tricyclist
    python scripts/study_bound.py docs/results/radio
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from gmfloc.files import atomic_write
from gmfloc.studies.montecarlo import run_seed
from gmfloc.studies.radio import format_table as radio_table
from gmfloc.studies.radio_bound import add_scenario_bound
from gmfloc.studies.tricyclist import add_bound, format_table, tricyclist_bound
from gmfloc.studies.tricyclist_plots import plot_rmse

_KEYS = ("terminal_rmse_m", "armse_m", "terminal_x_bound", "armse_x_bound")


def _write(folder: Path, out: dict) -> None:
    text = json.dumps(out, indent=2, allow_nan=False) + "\n"
    atomic_write(folder / "bound.json", lambda fh: fh.write(text.encode()))


def radio_study(folder: Path, report: dict, trajectories: int) -> int:
    """The bound of each scenario of a radio study, beside it (module docstring)."""
    seed = int(report["config"]["seed"])
    model = dict(report["config"]["model"])
    out: dict = {"study": str(folder), "scenarios": {},
                 "command": f"python scripts/study_bound.py {folder} --trajectories "
                            f"{trajectories}"}
    t0 = time.perf_counter()
    for name, sc in report["scenarios"].items():
        runs = sorted({int(p["run"]) for p in sc["pairs"]})
        add_scenario_bound(sc, name, [(r, run_seed(seed, r)) for r in runs], model,
                           trajectories)
        out["scenarios"][name] = {
            "bound": {k: v for k, v in sc["bound"].items() if k != "rmse_m"},
            "bound_rmse_m": sc["bound"]["rmse_m"],
            "filters": {f: {k: m[k] for k in _KEYS} for f, m in sc["filters"].items()},
        }
    out["bound_seconds"] = time.perf_counter() - t0
    _write(folder, out)
    print(radio_table(report))
    print(f"\nbound: {out['bound_seconds']:.1f} s")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study", help="a tricyclist study's output folder (with results.json)")
    ap.add_argument("--trajectories", type=int, default=1000)
    ap.add_argument("--spread-seeds", type=int, default=4,
                    help="extra seeds (1, 2, …) for the bound's Monte Carlo spread")
    args = ap.parse_args()
    folder = Path(args.study)
    report = json.loads((folder / "results.json").read_text())
    if report["config"].get("benchmark") == "radio":
        return radio_study(folder, report, args.trajectories)
    seed = int(report["config"]["seed"])
    t0 = time.perf_counter()
    bound = tricyclist_bound(seed, args.trajectories)
    seconds = time.perf_counter() - t0
    spread = [tricyclist_bound(s, args.trajectories) for s in range(1, args.spread_seeds + 1)]
    add_bound(report, bound)
    terminal = [b["terminal_m"] for b in spread]
    time_avg = [b["time_avg_m"] for b in spread]
    out = {
        "study": str(folder),
        "bound": bound,
        "bound_seconds": seconds,
        "spread": {"seeds": list(range(1, args.spread_seeds + 1)), "terminal_m": terminal,
                   "time_avg_m": time_avg,
                   "terminal_rel_std": float(np.std(terminal, ddof=1) / np.mean(terminal)),
                   "time_avg_rel_std": float(np.std(time_avg, ddof=1) / np.mean(time_avg))},
        "filters": {name: {k: m[k] for k in _KEYS} for name, m in report["filters"].items()},
        "command": f"python scripts/study_bound.py {folder} --trajectories "
                   f"{args.trajectories} --spread-seeds {args.spread_seeds}",
    }
    _write(folder, out)
    plot_rmse(report["rmse_m"], folder / "rmse_bound.png", bound=bound["rmse_m"],
              title=f"Blind tricyclist: position RMSE and the PCRB ({report['n_runs_ok']} "
                    f"runs, N = {report['config']['particles']})")
    print(format_table(report))
    print(f"\nbound: {seconds:.1f} s; Monte Carlo spread over seeds {out['spread']['seeds']}: "
          f"terminal ±{100 * out['spread']['terminal_rel_std']:.1f} %, time-averaged "
          f"±{100 * out['spread']['time_avg_rel_std']:.1f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
