"""The GMF's mixture reduction (``reduce = K``): error against time on both studies.

    PYTHONPATH=src python scripts/reduce_study.py [--ks 20,50,100,200,500,1000]
        [--radio-runs 20] [--tricyclist-runs 20] [--workers 2] [--out docs/results/reduce]

For every ``K`` (and the full GMF, ``K = N``):

* **speed, one process**: the median and the mean time of one GMF predict + update (no
  estimate, no localisation bookkeeping; the mean carries the resamplings) on the
  sequences of ``gmfloc bench speed`` (radio N = 3000, 200 steps after 20 untimed;
  tricyclist N = 7000, its 84 measured steps after 10), the full
  GMF timed between the reduced ones (interleaved rounds: the machine's drift hits all
  alike);
* **accuracy**: the radio study (`los`, `nlos`, 20 runs × 2 robots, N = 3000, the radio
  preset, seed 1; time-averaged error and the median iteration time with the
  localisation's bookkeeping) and the tricyclist study (N = 7000, ``--tricyclist-runs``
  runs, seed 42; terminal RMSE, ARMSE, median time per step) with ``gmf.reduce = K``.

Writes ``results.json``, ``table.md`` and ``error_vs_time.png`` to ``--out``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gmfloc.radio.localize import DEFAULT_OPTIONS as RADIO_OPTIONS
from gmfloc.studies.radio import run_radio_bench
from gmfloc.studies.speed import _make, _sequence, _time_filter
from gmfloc.studies.tricyclist import DEFAULT_OPTIONS as TRI_OPTIONS
from gmfloc.studies.tricyclist import run_tricyclist_study

SPEED = {"radio": (3000, 20, 200), "tricyclist": (7000, 10, 84)}


def _opts(base: dict[str, Any], K: int | None) -> dict[str, Any]:
    return {**base, "reduce": K} if K else dict(base)


def speed(ks: list[int | None], rounds: int = 3) -> dict[str, dict[str, dict[str, float]]]:
    """Per model and K, the median and the mean step time (s) over ``rounds`` interleaved
    rounds (each round's median / mean, then their median): the median is a step without
    resampling, the mean carries the resamplings (N draws and their reduction)."""
    out: dict[str, dict[str, dict[str, float]]] = {}
    for model, (N, warm, steps) in SPEED.items():
        seq = _sequence(model, warm + steps, 1)
        base = dict((RADIO_OPTIONS if model == "radio" else TRI_OPTIONS).get("gmf", {}))
        times: dict[str, list[NDArray]] = {str(K or N): [] for K in ks}
        for _ in range(rounds):
            for K in ks:
                filt = _make("gmf", seq, N, 1, _opts(base, K))
                times[str(K or N)].append(_time_filter(filt, seq, warm, steps))
        out[model] = {k: {"median": float(np.median([np.median(t) for t in v])),
                          "mean": float(np.median([np.mean(t) for t in v]))}
                      for k, v in times.items()}
    return out


def accuracy(ks: list[int | None], radio_runs: int, tri_runs: int, workers: int
             ) -> dict[str, Any]:
    res: dict[str, Any] = {"radio": {}, "tricyclist": {}}
    for K in ks:
        rep, _ = run_radio_bench(["los", "nlos"], ["gmf"], 3000, radio_runs, seed=1,
                              workers=workers, options={"gmf": _opts(RADIO_OPTIONS["gmf"], K)},
                              progress=False)
        res["radio"][str(K or 3000)] = {
            s: {k: rep["scenarios"][s]["filters"]["gmf"][k] for k in
                ("mean_error_m", "std_error_m", "final_error_m", "iteration_time_s",
                 "mean_mixtures")} for s in ("los", "nlos")}
        tri = run_tricyclist_study(["gmf"], 7000, tri_runs, seed=42, workers=workers,
                                   options={"gmf": _opts(TRI_OPTIONS.get("gmf", {}), K)},
                                   progress=False)
        res["tricyclist"][str(K or 7000)] = {
            k: tri["filters"]["gmf"][k] for k in
            ("terminal_rmse_m", "armse_m", "time_per_step_s", "mean_mixtures",
             "nees_exceed_frac")}
        print(f"K = {K or 'N'} done", flush=True)
    return res


def table(report: dict[str, Any]) -> str:
    sp, ac = report["speed"], report["accuracy"]
    lines = ["| K | radio step, median / mean (ms) | × faster | los error (m) | "
             "nlos error (m) | study iteration los / nlos (ms) | tricyclist step, median / "
             "mean (ms) | × faster | terminal RMSE / ARMSE (m) |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    r_full, t_full = sp["radio"]["3000"], sp["tricyclist"]["7000"]

    def times(s: dict[str, float], full: dict[str, float], digits: int) -> tuple[str, str]:
        return (f"{s['median'] * 1e3:.{digits}f} / {s['mean'] * 1e3:.{digits}f}",
                f"{full['median'] / s['median']:.1f} / {full['mean'] / s['mean']:.1f}")

    for K in report["ks"]:
        rk, tk = str(K or 3000), str(K or 7000)
        r, t = ac["radio"][rk], ac["tricyclist"][tk]
        r_time, r_x = times(sp["radio"][rk], r_full, 3)
        t_time, t_x = times(sp["tricyclist"][tk], t_full, 2)
        lines.append(
            f"| {K or 'N (full)'} | {r_time} | {r_x} "
            f"| {r['los']['mean_error_m']:.2f} ± {r['los']['std_error_m']:.2f} "
            f"| {r['nlos']['mean_error_m']:.2f} ± {r['nlos']['std_error_m']:.2f} "
            f"| {r['los']['iteration_time_s'] * 1e3:.2f} / "
            f"{r['nlos']['iteration_time_s'] * 1e3:.2f} "
            f"| {t_time} | {t_x} | {t['terminal_rmse_m']:.2f} / {t['armse_m']:.2f} |")
    return "\n".join(lines)


def figure(report: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    sp, ac = report["speed"], report["accuracy"]
    for ax, (label, model, key, full) in zip(axes, [
            ("radio los", "radio", "los", "3000"), ("radio nlos", "radio", "nlos", "3000"),
            ("tricyclist", "tricyclist", None, "7000")], strict=True):
        xs, ys, names = [], [], []
        for K in report["ks"]:
            k = str(K or full)
            xs.append(sp[model][k]["mean"] * 1e3)
            ys.append(ac[model][k][key]["mean_error_m"] if key else ac[model][k]["armse_m"])
            names.append(str(K or "N"))
        ax.plot(xs, ys, "o")
        for x, y, n in zip(xs, ys, names, strict=True):
            ax.annotate(n, (x, y), textcoords="offset points", xytext=(4, 4), fontsize=8)
        ax.set_xscale("log")
        ax.set_xlabel("GMF step (ms, predict + update, mean)")
        ax.set_ylabel("time-averaged error (m)" if key else "ARMSE (m)")
        ax.set_title(f"{label}: reduce = K")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ks", default="20,50,100,200,500,1000")
    ap.add_argument("--radio-runs", type=int, default=20)
    ap.add_argument("--tricyclist-runs", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="docs/results/reduce")
    args = ap.parse_args()
    ks: list[int | None] = [None] + [int(k) for k in args.ks.split(",")]
    report = {"ks": ks, "speed": speed(ks),
              "accuracy": accuracy(ks, args.radio_runs, args.tricyclist_runs, args.workers),
              "command": "PYTHONPATH=src python scripts/reduce_study.py " + " ".join(
                  f"--{k.replace('_', '-')} {v}" for k, v in vars(args).items())}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(report, indent=1) + "\n")
    (out / "table.md").write_text(table(report) + "\n")
    figure(report, out / "error_vs_time.png")
    print(table(report))


if __name__ == "__main__":
    main()
