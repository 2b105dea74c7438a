"""How wrong may the map be? The map-aware model on maps that differ from the building.

    PYTHONPATH=src python scripts/walls_map_errors.py [--runs 4] [--particles 1000]

Simulates the ``nlos`` scenario (seeds 300 … 300 + ``--runs`` − 1, both robots, each
localising its own source) and localises every track with the GMF and the PF (the radio
presets; the GMF's map-aware default bandwidth) on: the paper's model (no map); the exact
map; every wall at one loss of 6 dB (no materials); every loss × 1.5 and × 0.5; and 30 % of
the walls missing (a fixed random subset) — each map as given and with its losses' common
factor estimated (:class:`gmfloc.models.walls.WithLossScale`). Prints a markdown table of
the time-averaged error (m) and the coverage of the 95 % ellipse, mean over the tracks.
Quoted in
docs/radio.md ("A model that knows the building").
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from gmfloc.models.radio import RadioSNR
from gmfloc.models.walls import WithLossScale, WithWalls
from gmfloc.radio.localize import localize_track, validate_setup
from gmfloc.radio.sim import load_scenario, simulate
from gmfloc.studies.common import nees_coverage


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=4)
    ap.add_argument("--particles", type=int, default=1000)
    args = ap.parse_args()
    sc = load_scenario("nlos")
    fp = sc.floorplan
    keep = np.random.default_rng(0).random(fp.n_walls) > 0.3
    maps = {
        "none (the paper's model)": None,
        "exact": fp,
        "every wall 6 dB": dataclasses.replace(fp, wall_loss_db=np.full(fp.n_walls, 6.0)),
        "losses × 1.5": dataclasses.replace(fp, wall_loss_db=fp.wall_loss_db * 1.5),
        "losses × 0.5": dataclasses.replace(fp, wall_loss_db=fp.wall_loss_db * 0.5),
        "30 % of the walls missing": dataclasses.replace(
            fp, walls=fp.walls[keep], wall_loss_db=fp.wall_loss_db[keep]),
    }
    prior = (sc.prior_mean(), sc.prior_cov())
    res: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for run in range(args.runs):
        log = simulate(sc, np.random.default_rng(300 + run)).log
        for robot in log.robots():
            tr = log.track(robot)
            for name, plan in maps.items():
                models = [("", RadioSNR(), prior)] if plan is None else [
                    ("", WithWalls(plan), prior)]
                if plan is not None:
                    scaled = WithLossScale(models[0][1])
                    models.append((", loss scale estimated", scaled, scaled.prior(*prior)))
                for tag, model, pr in models:
                    for f in ("gmf", "pf"):
                        opts = validate_setup([f], args.particles, {}, models[0][1])[f]
                        r = localize_track(tr, f, args.particles, np.random.default_rng(run),
                                           pr, model, opts)
                        _, cov = nees_coverage(r["mean"], r["cov"][:, :2, :2], tr.source_xy)
                        res.setdefault((name + tag, f), []).append(
                            (float(np.mean(r["error"])), cov))
    print("| map | GMF error (m) | GMF coverage95 | PF error (m) | PF coverage95 |")
    print("|---|---:|---:|---:|---:|")
    for name in dict.fromkeys(k for k, _ in res):
        g, p = np.mean(res[(name, "gmf")], axis=0), np.mean(res[(name, "pf")], axis=0)
        print(f"| {name} | {g[0]:.2f} | {g[1]:.2f} | {p[0]:.2f} | {p[1]:.2f} |")


if __name__ == "__main__":
    main()
