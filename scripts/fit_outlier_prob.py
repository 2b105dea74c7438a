"""Measure the radio model's outlier probability and offset spread on the real data sets.

For every data set of :data:`gmfloc.radio.datasets.DATASETS` and every source ``s``: the
model is calibrated on the *other* sources (leave-one-out, as ``gmfloc.studies.real``),
with per-source offsets (``calibrate_log(..., per_source_offset=True)``), and then

- the offset of ``s``: its readings' mean residual about that model's line (dB, robust:
  the median residual of the dominant branch) — the spread of these over the sources
  is what the prior of an unknown radio's offset must cover;
- the outlier probability ``ε``: EM on ``p(z_j) = (1 − ε) p(z_j | s) + ε U(z_j)`` at the
  true source, ``U`` uniform over ``SNR_RANGE``, with the readings shifted by the
  source's offset (so an uncalibrated transmit power is not counted as outliers):
  ``γ_j = ε U / (ε U + (1 − ε) p_j)``, ``ε ← mean γ_j`` until it settles.

Also the simulator (both scenarios, the default model, 10 runs each). Prints JSON.
Run: ``python scripts/fit_outlier_prob.py``.
"""

from __future__ import annotations

import json
import math

import numpy as np

from gmfloc.models.radio import SNR_RANGE, RadioSNR
from gmfloc.radio.calibrate import calibrate_log, source_distances
from gmfloc.radio.datasets import DATASETS, load_dataset
from gmfloc.radio.sim import load_scenario, simulate


def em_outlier(ll: np.ndarray, iters: int = 500) -> float:
    """``ε`` by EM given the readings' log-likelihoods ``ll`` under the clean model."""
    lu = -math.log(SNR_RANGE[1] - SNR_RANGE[0])
    eps = 0.05
    for _ in range(iters):
        a = math.log(eps) + lu
        b = math.log1p(-eps) + ll
        g = np.exp(a - np.logaddexp(a, b))
        new = float(g.mean())
        if abs(new - eps) < 1e-9:
            break
        eps = max(new, 1e-12)
    return eps


def readings_ll(model: RadioSNR, d: np.ndarray, z: np.ndarray) -> np.ndarray:
    """``log p(z_j | d_j)`` of the clean bimodal model (a source at distance d_j on x)."""
    x = np.column_stack([np.maximum(d, 0.0), np.zeros_like(d)])
    out = np.empty(z.size)
    for j in range(z.size):
        out[j] = model.log_likelihood(np.array([z[j]]), x[j:j + 1], 0, np.zeros(2))[0]
    return out


def dataset_figures(name: str) -> dict:
    ds = load_dataset(name)
    log = ds.log
    d, z, src = source_distances(log)
    per = {}
    all_ll = []
    for s in np.unique(src):
        train = [r for r in log.robots() if (log.meta.get("assignment") or {}).get(r) not in
                 (None, s)]
        cal = calibrate_log(_subset(log, train), per_source_offset=True)
        model = RadioSNR(**{**cal["model"], "outlier_prob": 0.0})
        sel = src == s
        ds_, zs = d[sel], z[sel]
        zhat = model.h(np.column_stack([ds_, np.zeros_like(ds_)]), 0, np.zeros(2))[:, 0]
        off = float(np.median(zs - zhat))
        ll = readings_ll(model, ds_, zs - off)
        all_ll.append(ll)
        per[str(s)] = {"offset_db": off, "n": int(sel.sum()), "eps": em_outlier(ll)}
    offs = np.array([v["offset_db"] for v in per.values()])
    return {"sources": per, "offset_std_db": float(offs.std()),
            "offset_max_abs_db": float(np.abs(offs).max()),
            "eps_pooled": em_outlier(np.concatenate(all_ll))}


def _subset(log, robots):
    from gmfloc.radio.logs import RadioLog
    sel = np.isin(log.robot, list(robots))
    return RadioLog(log.t[sel], log.robot[sel], log.xy[sel], log.snr[sel], log.meta)


def sim_figures(runs: int = 10) -> dict:
    model = RadioSNR(outlier_prob=0.0)
    out = {}
    for sc in ("los", "nlos"):
        lls = []
        for seed in range(runs):
            log = simulate(load_scenario(sc), np.random.default_rng(seed)).log
            d, z, _ = source_distances(log)
            lls.append(readings_ll(model, d, z))
        out[sc] = em_outlier(np.concatenate(lls))
    return out


def main() -> None:
    report = {name: dataset_figures(name) for name in DATASETS}
    report["simulator"] = sim_figures()
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
