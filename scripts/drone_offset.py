"""Why the offset-estimating GMF runs away on the stress suite's drone (variant 7).

    PYTHONPATH=src python scripts/drone_offset.py [--scenario los] [--seeds 3]
        [--pi-los-far 0.05,0.95]

For each seed 1 … ``--seeds``, the stress suite's variant 7 data (robot ``r1`` flying 40 m
above the ground source, read back through its ``z`` log as
:func:`gmfloc.studies.stress.sim_variant` and the suite build it, the same filter seeds)
localised by ``gmf`` and ``gmf+offset`` (N = 1000, the radio preset) with the model's
line-of-sight prior beyond ``d_th`` set to each ``--pi-los-far`` (0.05: the calibrated
indoor default). Prints one row per run: final error (m) and, for ``gmf+offset``, the
offset estimate (dB; the truth is 0) after 50, 100, 200 readings and at the end. Quoted in
docs/results/robustness.md ("The same bounds for the model `gmf+offset` runs").
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from gmfloc.models.radio import RadioSNR
from gmfloc.radio.localize import localize_track, validate_setup
from gmfloc.studies.stress import _wrapped, _z_track, sim_variant, zlib_key
from gmfloc.studies.stress_variants import PAUSE_S


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="los")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--pi-los-far", default="0.05,0.95")
    args = ap.parse_args()
    opts = validate_setup(["gmf"], 1000)["gmf"]
    print("| pi_los_far | seed | method | final error (m) | offset after 50 / 100 / 200 / all "
          "(dB) |")
    print("|---:|---:|---|---:|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for pi_far in (float(v) for v in args.pi_los_far.split(",")):
            for seed in range(1, args.seeds + 1):
                data = sim_variant(7, args.scenario, np.random.default_rng([seed, 7]), None,
                                   PAUSE_S)
                trk, why = _z_track(data["track"], data["z"], Path(tmp) / f"z-{seed}.csv")
                if trk is None:
                    raise SystemExit(why)
                base = RadioSNR(q_var=RadioSNR().q_var, source_height=0.0,
                                pi_los_far=pi_far)
                for method, wrap in (("gmf", None), ("gmf+offset", "offset")):
                    model, prior = _wrapped(base, wrap, data["prior"], trk)
                    out = localize_track(trk, "gmf", 1000,
                                         np.random.default_rng([seed, zlib_key(method)]),
                                         prior, model=model, options=opts)
                    err = float(np.linalg.norm(out["mean"][-1] - data["truth"][-1]))
                    off = out.get("offset")
                    cell = "–" if off is None else " / ".join(
                        f"{float(np.asarray(off)[i]):.1f}" for i in (50, 100, 200, -1))
                    print(f"| {pi_far:g} | {seed} | {method} | {err:.1f} | {cell} |",
                          flush=True)


if __name__ == "__main__":
    main()
