"""The figures of ``docs/results/fusion.md``.

1. ``beliefs_<scenario>.png`` — per source, the GMF belief of the robot assigned to it
   alone (the paper's independent setting) beside the joint belief of both robots'
   readings (:func:`gmfloc.radio.fusion.localize_joint`), at a few times of one
   simulated run (``--seed``, N = ``--particles``);
2. ``error_<scenario>_<filter>.png`` — the mean position error over time of the three
   modes of ``gmfloc radio bench --fusion``, from their ``results.json``
   (``--results DIR``: one sub-folder per mode, ``independent``, ``joint``,
   ``decentralised`` — or one per scenario, ``decentralised_los`` …).

Run: ``python scripts/fusion_figures.py --results docs/results/fusion --out
docs/results/fusion`` (``--no-beliefs``: the error figures only).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from gmfloc.radio.fusion import localize_joint
from gmfloc.radio.localize import localize_track
from gmfloc.radio.plots import plot_belief_snapshots, plot_error_vs_time
from gmfloc.radio.sim import load_scenario, simulate

STEPS = (10, 40, 300)
MODES = ("independent", "joint", "decentralised")


def beliefs(scenario: str, seed: int, n: int, out: Path) -> None:
    sc = load_scenario(scenario)
    log = simulate(sc, np.random.default_rng(seed), every_source=True).log
    prior = (sc.prior_mean(), sc.prior_cov())
    snaps = []
    for sid in log.source_ids():
        tracks = log.tracks_of(sid)
        own = next(t for t in tracks if log.assigned_source(t.robot) == sid)
        alone = localize_track(own, "gmf", n, np.random.default_rng(1), prior,
                               capture_steps=STEPS)
        joint = localize_joint(tracks, "gmf", n, np.random.default_rng(1), prior,
                               capture_steps=STEPS)
        for k in STEPS:
            snaps.append({"time": float(k - 1), "robot_xy": own.xy[k - 1],
                          "track": own.xy[:k], "source": own.source_xy,
                          "beliefs": {"its robot alone": alone["beliefs"][k],
                                      "joint (every robot)": joint["beliefs"][k]}})
    plot_belief_snapshots(
        snaps, out / f"beliefs_{scenario}.png", walls=sc.floorplan.walls,
        title=f"{scenario}: GMF belief of each source, its robot alone vs joint (rows: "
              f"{', '.join(log.source_ids())} at t = {', '.join(str(k - 1) for k in STEPS)} s; "
              "the track: the source's own robot)")


def errors(results: Path, out: Path) -> None:
    by_mode: dict[str, dict] = {}  # mode -> scenario -> its report entry
    for mode in MODES:  # "decentralised" may be split by scenario: decentralised_los/ …
        for path in sorted(results.glob(f"{mode}*/results.json")):
            by_mode.setdefault(mode, {}).update(json.loads(path.read_text())["scenarios"])
    for s, sc in by_mode["joint"].items():
        for f in sc["detail"]:
            traces = {mode: np.asarray(scenarios[s]["detail"][f]["error_mean_k"], float)[None]
                      for mode, scenarios in by_mode.items() if s in scenarios}
            plot_error_vs_time(traces, out / f"error_{s}_{f}.png", unit="study mean",
                               title=f"{s}, {f}: position error over time (each curve the "
                                     "mean over its runs and pairs)")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--results", required=True, help="folder with independent/, joint/, …")
    p.add_argument("--out", required=True)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--particles", type=int, default=3000)
    p.add_argument("--no-beliefs", action="store_true", help="the error figures only")
    args = p.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    errors(Path(args.results), out)
    for s in () if args.no_beliefs else ("los", "nlos"):
        beliefs(s, args.seed, args.particles, out)


if __name__ == "__main__":
    main()
