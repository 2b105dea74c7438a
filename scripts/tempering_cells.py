"""The tempering's cell size (the shadowing's decorrelation distance) on the real data sets.

    PYTHONPATH=src python scripts/tempering_cells.py [--datasets A,B] [--filters gmf,pf]
        [--cells 2,10,30,60,100] [--angles 0] [--particles 3000]

For each data set, filter, cell side ``cell_m`` (m) and ``cell_angle`` (rad: the cell
grows to ``cell_angle`` × the belief's range) of
:class:`gmfloc.radio.tempering.Tempering`: the headline protocol of docs/results/real.md
(leave-one-out calibration, the offset estimated, N = 3000, seed 1; one process) with that
cell, and its time-averaged / final error and coverage of the 95 % ellipse / mean NEES,
as a markdown table. ``cell_m = 2`` with the default ``cell_angle`` is the row of real.md.
Readings within one cell share a fraction ``rho`` of their error, so larger cells count a
long walk's readings as fewer independent ones: a belief that is honest when the shadowing
(or the model's own error) is correlated over tens of metres, as outdoors at long range.
"""

from __future__ import annotations

import argparse

from gmfloc.radio.datasets import DATASETS, load_dataset
from gmfloc.studies.real import evaluate_dataset


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--datasets", default=",".join(DATASETS))
    ap.add_argument("--filters", default="gmf")
    ap.add_argument("--cells", default="2,10,30,60,100")
    ap.add_argument("--angles", default="0")
    ap.add_argument("--particles", type=int, default=3000)
    args = ap.parse_args()
    filters = args.filters.split(",")
    print("| data set | filter | cell_m (m) | cell_angle (rad) | mean / final error (m) "
          "| coverage95 | mean NEES |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for name in args.datasets.split(","):
        ds = load_dataset(name)
        for cell, angle in ((float(c), float(a)) for c in args.cells.split(",")
                            for a in args.angles.split(",")):
            rep = evaluate_dataset(ds, filters, args.particles, estimate_offset=True,
                                   tempering={"cell_m": cell, "cell_angle": angle})
            for f in filters:
                s = rep["summary"][f]
                print(f"| {name} | {f} | {cell:g} | {angle:g} | {s['mean_error_m']:.2f} / "
                      f"{s['final_error_m']:.2f} | {s['coverage95']:.2f} | "
                      f"{s['mean_nees']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
