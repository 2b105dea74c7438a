"""Fit the RadioSNR defaults once to simulated data.

The paper does not publish ``p1``, ``p2`` or ``d_th``, so the defaults are fitted to
the built-in simulator: both built-in scenarios, ``--runs`` runs each, every reading of
every robot, least squares on log-distance per branch (the simulator's true LOS labels),
then the likelihood scan for ``d_th``. Distances use the robots' *reported* (noisy)
poses, as a filter sees them. Prints the parameters for ``gmfloc.models.radio.DEFAULTS``::

    python scripts/fit_radio_model.py --runs 40 --seed 2026
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from gmfloc.radio.calibrate import fit_radio_model
from gmfloc.radio.sim import load_scenario, simulate


def simulated_readings(runs: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(d, z, los)`` of every reading in ``runs`` runs of each built-in scenario."""
    d, z, los = [], [], []
    for j, name in enumerate(("los", "nlos")):
        sc = load_scenario(name)
        for i in range(runs):
            res = simulate(sc, np.random.default_rng([seed, j, i]))
            log = res.log
            ok = np.isfinite(log.snr)
            src = np.array([log.source_of(str(r)) for r in log.robot])
            d.append(np.linalg.norm(log.xy - src, axis=1)[ok])
            z.append(log.snr[ok])
            los.append(res.los[ok])
    return np.concatenate(d), np.concatenate(z), np.concatenate(los)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--seed", type=int, default=2026)
    args = ap.parse_args()
    d, z, los = simulated_readings(args.runs, args.seed)
    fit = fit_radio_model(d, z, los)
    print(f"{len(z)} readings, {int(los.sum())} LOS; {fit['method']}")
    print(f"residual std: LOS {fit['sigma_los']:.2f} dB, NLOS {fit['sigma_nlos']:.2f} dB")
    print(json.dumps({k: round(v, 2) for k, v in fit["params"].items()}, indent=1))


if __name__ == "__main__":
    main()
