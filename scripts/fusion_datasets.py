"""Joint fusion on the three shared real data sets: every track of a source vs the best one.

For each data set of :data:`gmfloc.radio.datasets.DATASETS` (read in place from
:func:`gmfloc.radio.datasets.data_root`), :func:`gmfloc.studies.real.evaluate_fusion`
localises every source heard along several tracks (runs, walkers or tags) from each
track alone and from all of them jointly, model calibrated on the other sources
(leave-one-out). Prints one JSON object ``{data set: report}``.

Run: ``python scripts/fusion_datasets.py --particles 1000 > docs/results/fusion/datasets.json``.
"""

from __future__ import annotations

import argparse
import json

from gmfloc.radio.datasets import DATASETS, load_dataset
from gmfloc.studies.real import evaluate_fusion


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--particles", type=int, default=1000)
    p.add_argument("--filters", default="gmf,pf")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--datasets", default=",".join(DATASETS))
    args = p.parse_args()
    out = {name: evaluate_fusion(load_dataset(name), args.filters.split(","), args.particles,
                                 args.seed) for name in args.datasets.split(",")}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
