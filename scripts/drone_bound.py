"""How well any estimator can do on the stress suite's drone variant: its Cramér–Rao bound.

    PYTHONPATH=src python scripts/drone_bound.py [--seeds 3] [--trajectories 1000]

The stress suite's variant 7 (``gmfloc radio stress``: robot ``r1`` of ``los`` / ``nlos``
flying 40 m above the ground source) and its unchanged data (variant 0), each simulated
with seeds 1 … ``--seeds`` as :func:`gmfloc.studies.stress.sim_variant` builds them. For
each, the posterior Cramér–Rao bound (:func:`gmfloc.metrics.pcrb`) on the position RMSE
along the track — the source static, drawn from the scenario's prior, every reading
independent and from the filters' radio model (3-D distances to the receiver at its
height for the drone), i.e. a world in which the model were exact and nothing were
tempered: a lower bound for any estimator on the real variant. Prints the bound at the
last step and its time average, RMS over the seeds. Quoted in
docs/results/robustness.md ("Receiver 40 m above").
"""

from __future__ import annotations

import argparse

import numpy as np

from gmfloc.metrics.pcrb import pcrb
from gmfloc.models.radio import RadioSNR
from gmfloc.studies.radio_bound import STATIC_Q_VAR
from gmfloc.studies.stress import sim_variant


def bound(variant: int, scenario: str, seed: int, trajectories: int) -> np.ndarray:
    """The bound on the position RMSE after each step of one simulated variant (m)."""
    data = sim_variant(variant, scenario, np.random.default_rng(seed))
    tr, z = data["track"], data["z"]
    pos = tr.xy if z is None else np.column_stack([tr.xy, z])
    contexts = [pos[0], *pos]  # step k reads at row k − 1
    measured = [False, *np.isfinite(tr.snr)]
    mean0, cov0 = data["prior"]
    b = pcrb(RadioSNR(q_var=STATIC_Q_VAR), mean0, cov0, len(tr),
             np.random.default_rng(1000 + seed), n_trajectories=trajectories,
             contexts=contexts, measured=measured)
    return b.rmse([0, 1])[1:]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--trajectories", type=int, default=1000)
    args = ap.parse_args()
    print("| scenario | data | bound at the last step (m) | bound, time average (m) |")
    print("|---|---|---:|---:|")
    for scenario in ("los", "nlos"):
        for variant, label in ((0, "unchanged (0)"), (7, "receiver 40 m above (7)")):
            rows = [bound(variant, scenario, s, args.trajectories)
                    for s in range(1, args.seeds + 1)]
            last = float(np.sqrt(np.mean([r[-1] ** 2 for r in rows])))
            avg = float(np.sqrt(np.mean([np.mean(r**2) for r in rows])))
            print(f"| {scenario} | {label} | {last:.2f} | {avg:.2f} |", flush=True)


if __name__ == "__main__":
    main()
