"""A quick trial of one search policy: its closed loops on the study's runs, per source.

Runs ``gmfloc.studies.search.closed_loop`` for runs ``0 … --runs − 1`` of master seed
``--seed`` (the runs of ``gmfloc radio search`` with that seed: run ``i`` is the same in
both) for one scenario and policy, with policy options (``--policy-option KEY=VALUE``, the
``info`` policy's ``n_points``, ``horizon_m`` … which the CLI does not take), search
settings (``--setting replan_s=2``), model parameters (``--model-param q_var=0.02``;
``--walls`` for the map-aware model, whose GMF then gets ``bandwidth = 0.05`` as in the
study) on a process pool. Prints one line: runs that found every source within the
found radius, the median time to find (the study's lower median, a source never found
counting as infinite), the sources found, the false finds, the median error at the stop;
then one line per source that was not found or falsely found. About 10 s for 20 ``los``
runs of ``info`` on 2 processes. Run::

    PYTHONPATH=src python scripts/search_trial.py --scenario nlos --policy info --walls \\
        --model-param q_var=0.02
"""

from __future__ import annotations

import argparse
import functools
import json
import multiprocessing
from typing import Any

import numpy as np

from gmfloc.radio.localize import validate_setup
from gmfloc.radio.search import PlanningGrid
from gmfloc.radio.sim import load_scenario
from gmfloc.studies.montecarlo import run_seed
from gmfloc.studies.search import DEFAULT_SETTINGS, closed_loop, search_model


def _pairs(items: list[str]) -> dict[str, Any]:
    """``KEY=VALUE`` strings as a dict, each value read as JSON (numbers, true/false)."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"expected KEY=VALUE, got {item!r}")
        out[key] = json.loads(value)
    return out


def _run(i: int, args: argparse.Namespace, popts: dict[str, Any], settings: dict[str, Any],
         params: dict[str, Any]) -> list[tuple[int, str, float | None, float, float]]:
    sc = load_scenario(args.scenario)
    opts = validate_setup(["gmf"], args.particles)["gmf"]
    if args.walls:
        opts = {**opts, "bandwidth": 0.05}
    grid = PlanningGrid(sc.floorplan, sc.grid_resolution_m, sc.clearance_m)
    model = search_model({**({"walls": True} if args.walls else {}), **params}, sc.floorplan)
    out = closed_loop(sc, args.policy, run_seed(args.seed, i), args.particles, "gmf", opts,
                      model, settings, popts, grid=grid)
    return [(i, sid, v["found_s"], float(v["error_m"]), float(v["area_m2"]))
            for sid, v in out["sources"].items()]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="los")
    ap.add_argument("--policy", default="info")
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--particles", type=int, default=3000)
    ap.add_argument("--walls", action="store_true")
    ap.add_argument("--policy-option", action="append", default=[])
    ap.add_argument("--setting", action="append", default=[])
    ap.add_argument("--model-param", action="append", default=[])
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    popts, settings = _pairs(args.policy_option), _pairs(args.setting)
    params = _pairs(args.model_param)
    radius = float(settings.get("found_radius_m", DEFAULT_SETTINGS["found_radius_m"]))
    run = functools.partial(_run, args=args, popts=popts, settings=settings, params=params)
    with multiprocessing.Pool(args.workers) as pool:
        per_run = pool.map(run, range(args.runs))
    rows = [r for runs in per_run for r in runs]
    times = np.sort([np.inf if r[2] is None else r[2] for r in rows])
    ok = sum(all(r[2] is not None and r[3] <= radius for r in runs) for runs in per_run)
    false = [r for r in rows if r[2] is not None and r[3] > radius]
    print(f"{args.scenario} {args.policy} {popts} {settings} {params}: success {ok}/{args.runs}"
          f", median time to find {times[(times.size - 1) // 2]:.0f} s, found "
          f"{int(np.isfinite(times).sum())}/{times.size}, false finds {len(false)}, median "
          f"error at the stop {np.median([r[3] for r in rows]):.2f} m")
    for i, sid, found, err, area in rows:
        if found is None or err > radius:
            print(f"  run {i} {sid}: found {found} s, error {err:.2f} m, 95 % region "
                  f"{area:.1f} m²")


if __name__ == "__main__":
    main()
