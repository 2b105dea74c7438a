"""The GMF's ``mi_excess`` against the model's random walk ``q_var`` (and the PF beside it).

    PYTHONPATH=src python scripts/mi_excess_check.py [--seeds 5] [--particles 1000]

On the stress suite's unchanged simulated data (variant 0 of ``gmfloc radio stress``,
``los`` and ``nlos``, seeds 1 … ``--seeds``, the radio presets): time-averaged and final
error, coverage of the 95 % ellipse and mean NEES, mean over the seeds, for the GMF with
``mi_excess`` drop / spread and for the PF, each with ``q_var`` 0.5 (the paper's) and
0.05 m² a step. Quoted in docs/filters.md (``mi_excess``).
"""

from __future__ import annotations

import argparse

import numpy as np

from gmfloc.models import RadioSNR
from gmfloc.radio.localize import localize_track, validate_setup
from gmfloc.studies.real import nees_coverage
from gmfloc.studies.stress import sim_variant, zlib_key

CASES = [("gmf", q, ex) for q in (0.5, 0.05) for ex in ("drop", "spread")] + [
    ("pf", q, None) for q in (0.5, 0.05)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--particles", type=int, default=1000)
    args = ap.parse_args()
    base = validate_setup(["gmf", "pf"], args.particles)
    print("| scenario | filter | q_var | mi_excess | mean / final error (m) | coverage95 "
          "| mean NEES |\n|---|---|---:|---|---:|---:|---:|")
    for scn in ("los", "nlos"):
        rows: dict[tuple, list] = {}
        for seed in range(1, args.seeds + 1):
            data = sim_variant(0, scn, np.random.default_rng([seed, 7]))
            trk, truth = data["track"], data["truth"]
            for name, q, excess in CASES:
                opts = dict(base[name], **({"mi_excess": excess} if excess else {}))
                out = localize_track(trk, name, args.particles,
                                     np.random.default_rng([seed, zlib_key(name)]),
                                     data["prior"], model=RadioSNR(q_var=q), options=opts)
                err = np.linalg.norm(out["mean"] - truth, axis=1)
                nees, cover = nees_coverage(out["mean"], out["cov"], truth)
                rows.setdefault((name, q, excess), []).append((err.mean(), err[-1], cover,
                                                               nees))
        for (name, q, excess), v in rows.items():
            m, f, c, n = np.mean(v, axis=0)
            print(f"| {scn} | {name} | {q:g} | {excess or '–'} | {m:.2f} / {f:.2f} | {c:.2f} "
                  f"| {n:.1f} |", flush=True)


if __name__ == "__main__":
    main()
