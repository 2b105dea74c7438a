"""The GMF's bandwidth on the map-aware model, and the compiled pass's cost.

    PYTHONPATH=src python scripts/walls_bandwidth.py [--runs 3] [--particles 1000]

Simulates ``los`` and ``nlos`` (seeds 100 … 100 + ``--runs`` − 1, both robots, each
localising its own source) and localises every track on the map-aware model
(:class:`gmfloc.models.walls.WithWalls`) with the GMF at the bandwidth ``N^(−1/5)`` and at
0.05 (``gmfloc.radio.localize.WALLS_GMF``), and with the PF; prints the time-averaged
error (m), mean over the tracks. Then times one ``nlos`` track at N = 3000 (GMF, PF) with
the compiled radio pass and with it switched off for the map-aware model (ms a step,
the localiser's whole step). Quoted in docs/radio.md ("A model that knows the building").
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from gmfloc.filters import fused
from gmfloc.models.walls import WithWalls
from gmfloc.numerics import kernels
from gmfloc.radio.localize import localize_track, validate_setup
from gmfloc.radio.sim import load_scenario, simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--particles", type=int, default=1000)
    args = ap.parse_args()
    N = args.particles
    print("| scenario | GMF, N^(-1/5) (m) | GMF, 0.05 (m) | PF (m) |")
    print("|---|---:|---:|---:|")
    for scenario in ("los", "nlos"):
        sc = load_scenario(scenario)
        model = WithWalls(sc.floorplan)
        prior = (sc.prior_mean(), sc.prior_cov())
        cases = {"wide": ("gmf", {"bandwidth": None}), "narrow": ("gmf", {}), "pf": ("pf", {})}
        errs: dict[str, list[float]] = {c: [] for c in cases}
        for run in range(args.runs):
            log = simulate(sc, np.random.default_rng(100 + run)).log
            for robot in log.robots():
                tr = log.track(robot)
                for c, (f, o) in cases.items():
                    opts = validate_setup([f], N, {f: o}, model)[f]
                    r = localize_track(tr, f, N, np.random.default_rng(run), prior, model, opts)
                    errs[c].append(float(np.mean(r["error"])))
        print(f"| {scenario} | {np.mean(errs['wide']):.2f} | {np.mean(errs['narrow']):.2f} | "
              f"{np.mean(errs['pf']):.2f} |")
    kernels.warm_up()
    sc = load_scenario("nlos")
    model, prior = WithWalls(sc.floorplan), (sc.prior_mean(), sc.prior_cov())
    tr = simulate(sc, np.random.default_rng(7)).log.track("r1")
    compiled = fused._radio_base
    print("\n| filter | compiled pass (ms a step) | generic (ms a step) |\n|---|---:|---:|")
    for f in ("gmf", "pf"):
        opts = validate_setup([f], 3000, {}, model)[f]
        ms = []
        for on in (True, False):
            fused._radio_base = compiled if on else (lambda m: None)
            t0 = time.perf_counter()
            localize_track(tr, f, 3000, np.random.default_rng(1), prior, model, opts)
            ms.append(1e3 * (time.perf_counter() - t0) / len(tr))
        fused._radio_base = compiled
        print(f"| {f} | {ms[0]:.2f} | {ms[1]:.2f} |")


if __name__ == "__main__":
    main()
