"""How well any estimator can do on the stress suite's simulated variants: Cramér–Rao bounds.

    PYTHONPATH=src python scripts/stress_bound.py [--variants 0,4,7] [--seeds 3]
        [--trajectories 1000] [--offset]

The stress suite's simulated data (``gmfloc radio stress``: robot ``r1`` of ``los`` /
``nlos``; variant 4 puts the source 10 m beyond the end of the walked path, variant 7 flies
the receiver 40 m above the ground source, 0 is the unchanged data), each simulated with
seeds 1 … ``--seeds`` as :func:`gmfloc.studies.stress.sim_variant` builds them, and two
bounds on the position RMSE along the track, both in a world in which the filters' radio
model were exact (3-D distances to the receiver at its height for the drone), every reading
independent and nothing tempered, the source static:

- **over the prior**: the posterior Cramér–Rao bound (:func:`gmfloc.metrics.pcrb`), the
  source drawn from the scenario's prior — a lower bound for any estimator, averaged over
  where the source might be (for variant 4 it says little: the prior's sources are not
  10 m beyond the path);
- **at the truth**: ``sqrt(tr J⁻¹)`` with ``J = P0⁻¹ + Σ_k J_z,k(s)``, the readings' Fisher
  information at the true source ``s`` (Monte Carlo over ``--trajectories`` readings per
  step, :func:`gmfloc.metrics.pcrb.measurement_information`) plus the prior's — the error
  of an efficient estimator given readings along this track of this source (a biased
  estimator can beat it on one source, not on all).

With ``--offset`` the bounds are those of the model the offset-estimating GMF runs
(``gmf+offset``: :class:`gmfloc.models.offset.WithOffset`, the transmit power's offset a
state with the suite's prior ``N(0, 14²)`` dB and random walk, its true value 0): what any
estimator can do when it does not know the power. Prints, per scenario and variant, each
bound at the last step and its time average, RMS over the seeds. Quoted in
docs/results/robustness.md ("Receiver 40 m above", "Source beyond the path").
"""

from __future__ import annotations

import argparse

import numpy as np

from gmfloc.metrics.pcrb import measurement_information, pcrb
from gmfloc.models.offset import WithOffset
from gmfloc.models.radio import RadioSNR
from gmfloc.studies.radio_bound import STATIC_Q_VAR
from gmfloc.studies.stress import sim_variant

LABEL = {0: "unchanged (0)", 4: "source 10 m beyond the path (4)",
         7: "receiver 40 m above (7)"}


def bounds(variant: int, scenario: str, seed: int, trajectories: int, offset: bool = False
           ) -> tuple[np.ndarray, np.ndarray]:
    """The two bounds (module docstring) on the position RMSE after each reading (m);
    ``offset``: with the transmit power's offset a state (module docstring)."""
    data = sim_variant(variant, scenario, np.random.default_rng(seed))
    tr, z = data["track"], data["z"]
    pos = tr.xy if z is None else np.column_stack([tr.xy, z])
    measured = np.isfinite(tr.snr)
    mean0, cov0 = data["prior"]
    model = RadioSNR(q_var=STATIC_Q_VAR)
    if offset:
        model = WithOffset(model)
        mean0, cov0 = model.prior(mean0, cov0)
    prior = pcrb(model, mean0, cov0, len(tr), np.random.default_rng(1000 + seed),
                 n_trajectories=trajectories, contexts=[pos[0], *pos],  # step k: row k − 1
                 measured=[False, *measured]).rmse([0, 1])[1:]
    rng = np.random.default_rng(2000 + seed)
    x_true = np.zeros(model.n)  # the source, and a true offset of 0
    x_true[:2] = np.asarray(data["truth"][-1], dtype=float)[:2]
    X = np.repeat(x_true[None], trajectories, axis=0)
    J = np.linalg.inv(np.asarray(cov0, dtype=float))
    truth = np.empty(len(tr))
    for i in range(len(tr)):
        if measured[i]:
            J = J + measurement_information(model, X, i + 1, pos[i], rng)
        truth[i] = np.sqrt(np.trace(np.linalg.inv(J)[:2, :2]))
    return prior, truth


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", default="0,4,7")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--trajectories", type=int, default=1000)
    ap.add_argument("--offset", action="store_true",
                    help="the offset-estimating model's bounds (module docstring)")
    args = ap.parse_args()
    variants = [int(v) for v in args.variants.split(",")]
    print("| scenario | data | over the prior: last step (m) | time average (m) "
          "| at the truth: last step (m) | time average (m) |")
    print("|---|---|---:|---:|---:|---:|")
    for scenario in ("los", "nlos"):
        for variant in variants:
            rows = [bounds(variant, scenario, s, args.trajectories, args.offset)
                    for s in range(1, args.seeds + 1)]
            cells = []
            for j in (0, 1):
                last = float(np.sqrt(np.mean([r[j][-1] ** 2 for r in rows])))
                avg = float(np.sqrt(np.mean([np.mean(r[j] ** 2) for r in rows])))
                cells += [f"{last:.2f}", f"{avg:.2f}"]
            print(f"| {scenario} | {LABEL.get(variant, variant)} | {' | '.join(cells)} |",
                  flush=True)


if __name__ == "__main__":
    main()
