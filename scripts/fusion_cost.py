"""Per-step cost of joint fusion against the number of readings in the step.

One step of a joint filter (:mod:`gmfloc.radio.fusion`) is one prediction and ``m``
sequential updates, so its wall time should be ``fixed + m · per_reading``.
:func:`gmfloc.studies.radio_fusion.step_cost` times it (median of 30 steps, readings
of ``m`` robots 10 m apart, tempering and recovery off so that every reading is
applied) for each ``m`` and fits that line. Prints JSON (one object per filter).

Run: ``python scripts/fusion_cost.py --particles 3000 --filters gmf,pf``.
"""

from __future__ import annotations

import argparse
import json

from gmfloc.studies.radio_fusion import step_cost


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--particles", type=int, default=3000)
    p.add_argument("--filters", default="gmf,pf")
    p.add_argument("--readings", default="1,2,4,8", help="readings per step (comma-separated)")
    args = p.parse_args()
    out = []
    for name in args.filters.split(","):
        res = step_cost(name, args.particles, [int(m) for m in args.readings.split(",")])
        per = res["per_reading_s"]
        res["linear_residual_max_s"] = max(
            abs(s - (res["fixed_s"] + per * m)) for m, s in zip(res["readings"], res["step_s"],
                                                                 strict=True))
        out.append(res)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
