"""Time one ``info`` decision at N = 3000 on one core, on real beliefs of a search.

For each scenario: a closed loop (``gmfloc.studies.search.closed_loop``, GMF, N = 3000)
runs for ``--at`` seconds, then one robot's decision
(:meth:`gmfloc.radio.search.Policy.decide`, the ``info`` policy with its defaults) is timed
``--repeat`` times on the belief at that moment, with every BLAS/OpenMP pool limited to
one thread (``threadpoolctl``), after one untimed warm-up call. Prints JSON: per scenario
and time the median, 95th percentile and minimum (ms). Run::

    taskset -c 0 python scripts/search_decision_time.py --at 0,30,90 --repeat 30
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from threadpoolctl import threadpool_limits

from gmfloc.radio.search import PlanningGrid, RobotState, make_policy
from gmfloc.radio.sim import load_scenario
from gmfloc.radio.tempering import Tempering
from gmfloc.studies.montecarlo import run_seed
from gmfloc.studies.search import closed_loop, search_model


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="los,nlos")
    ap.add_argument("--at", default="0,30,90", help="comma-separated times (s)")
    ap.add_argument("--repeat", type=int, default=30)
    ap.add_argument("--particles", type=int, default=3000)
    args = ap.parse_args()
    out: dict = {}
    with threadpool_limits(limits=1):
        for s in args.scenarios.split(","):
            sc = load_scenario(s)
            grid = PlanningGrid(sc.floorplan, sc.grid_resolution_m, sc.clearance_m)
            model = search_model()
            for at in (float(v) for v in args.at.split(",")):
                cap = closed_loop(sc, "info", run_seed(1, 0), args.particles,
                                  settings={"max_time_s": max(at, 1.0)}, capture=True,
                                  grid=grid, n_robots=1)
                belief = cap["capture"]["stop_beliefs"]["r1"]
                xy = cap["capture"]["tracks"]["r1"][-1]
                pol = make_policy("info", grid, model, np.random.default_rng(0))
                # the readings' weights as the loop's filter counted them (its track, 1 Hz)
                temp = Tempering()
                mean, cov = belief.moments()
                for k, p in enumerate(cap["capture"]["tracks"]["r1"]):
                    temp.scale(float(k), p, range_m=float(np.sqrt(
                        np.sum((p - mean[:2]) ** 2) + np.trace(cov[:2, :2]))))
                robot = [RobotState("r1", xy, "s1", temp)]
                pol.decide({"s1": belief}, robot)
                ts = []
                for _ in range(args.repeat):
                    t0 = time.perf_counter()
                    pol.decide({"s1": belief}, robot)
                    ts.append(1e3 * (time.perf_counter() - t0))
                out[f"{s}@{at:g}s"] = {"median_ms": float(np.median(ts)),
                                       "p95_ms": float(np.percentile(ts, 95)),
                                       "min_ms": float(np.min(ts)),
                                       "components": len(belief)}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
