"""A log in another scale (dBm instead of an SNR): the default model against the generic one.

    PYTHONPATH=src python scripts/generic_scale_check.py [--seeds 3] [--particles 3000]

Simulates the ``los`` and ``nlos`` scenarios (seeds 1 … ``--seeds``, both robots, each
localising its own source) and localises every track as ``gmfloc radio localize`` does
(GMF, the radio presets, prior and area from the log) with the default model, the
default model with the offset estimated, and the generic model (offset and slope
estimated, :func:`gmfloc.radio.calibrate.unknown_radio`), on the log as simulated and on
the same log with every reading 100 dB lower (what a receiver that logs dBm writes).
Prints the time-averaged / final error (m) and the coverage of the 95 % ellipse, mean
over the tracks. Quoted in docs/radio.md ("The generic model").
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from gmfloc.models import RadioSNR, WithOffset
from gmfloc.models.offset import DEFAULT_OFFSET_STD
from gmfloc.radio.calibrate import (
    GENERIC_MODEL,
    first_readings,
    unknown_radio,
    unknown_radio_prior,
)
from gmfloc.radio.localize import (
    area_for,
    localize_track,
    prior_for,
    track_rng,
    validate_setup,
)
from gmfloc.radio.logs import RadioLog
from gmfloc.radio.sim import load_scenario, simulate
from gmfloc.studies.common import nees_coverage

SHIFT_DB = -100.0
CASES = ("default", "default + offset", "generic")


def _localize(case: str, log: RadioLog, robot: str, n: int, opts: dict) -> tuple:
    tr = log.track(robot)
    prior = prior_for(log, tr)
    if case == "default":
        model = RadioSNR()
    elif case == "default + offset":
        model = WithOffset(RadioSNR())
        prior = model.prior(*prior, 0.0, DEFAULT_OFFSET_STD)
    else:
        model = unknown_radio(RadioSNR(**GENERIC_MODEL))
        prior = unknown_radio_prior(model, *prior, first_readings(tr.snr))
    out = localize_track(tr, "gmf", n, track_rng(1, robot), prior, model, opts,
                         area=area_for(log, tr, None))
    err = np.linalg.norm(out["mean"] - tr.source_xy[:2], axis=1)
    _, cov95 = nees_coverage(out["mean"], out["cov"], tr.source_xy[:2])
    return float(err.mean()), float(err[-1]), cov95


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--particles", type=int, default=3000)
    args = ap.parse_args()
    opts = validate_setup(["gmf"], args.particles)["gmf"]
    print("| scenario | readings | " + " | ".join(CASES) + " |")
    print("|---|---|" + "---:|" * len(CASES))
    for scenario in ("los", "nlos"):
        rows: dict[str, dict[str, list]] = {"as simulated": {}, "100 dB lower": {}}
        for seed in range(1, args.seeds + 1):
            log = simulate(load_scenario(scenario), np.random.default_rng(seed)).log
            low = replace(log, snr=log.snr + SHIFT_DB)
            for label, lg in (("as simulated", log), ("100 dB lower", low)):
                for case in CASES:
                    for robot in lg.robots():
                        rows[label].setdefault(case, []).append(
                            _localize(case, lg, robot, args.particles, opts))
        for label, by_case in rows.items():
            cells = []
            for case in CASES:
                mean, final, cov = np.mean(np.array(by_case[case]), axis=0)
                cells.append(f"{mean:.2f} / {final:.2f} m, {cov:.2f}")
            print(f"| {scenario} | {label} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
