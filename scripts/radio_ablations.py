"""GMF variants on the radio study (the paper's §V, simulated; see ``docs/radio.md``).

Runs the radio study (both scenarios, same master seed as the committed bench, so every
variant sees the same simulated runs) for the GMF with each option set below — applied on
top of the paper's GMF (``PAPER_GMF``), not of the benchmark's default — and the PF as
the reference, and writes a table of average / final position error and iteration
time to ``docs/results/radio_ablations.md`` plus the raw JSON. No figures.

    python scripts/radio_ablations.py --runs 20 --particles 3000 --workers 2
"""

from __future__ import annotations

import argparse
import json
import shlex
from pathlib import Path

from gmfloc.files import atomic_write
from gmfloc.radio.localize import PAPER_GMF
from gmfloc.studies.radio import run_radio_bench

VARIANTS: dict[str, dict[str, object]] = {
    "the paper's GMF (resample always, mean noise, weight R)": {},
    "branches=split": {"branches": "split"},
    "weight_cov=S": {"weight_cov": "S"},
    "mean_noise=false": {"mean_noise": False},
    "resample=ess": {"resample": "ess"},
    "resample=ess, mean_noise=false, weight_cov=S": {
        "resample": "ess", "mean_noise": False, "weight_cov": "S"},
}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--particles", type=int, default=3000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="docs/results/radio_ablations")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    command = "python scripts/radio_ablations.py " + shlex.join(
        ["--runs", str(args.runs), "--particles", str(args.particles), "--seed", str(args.seed),
         "--workers", str(args.workers)])
    results: dict[str, dict] = {}
    for label, opts in VARIANTS.items():
        report, _ = run_radio_bench(
            ["los", "nlos"], ["gmf", "pf"], n_particles=args.particles, n_runs=args.runs,
            seed=args.seed, workers=args.workers, options={"gmf": {**PAPER_GMF, **opts}},
            progress=False,
        )
        results[label] = {s: sc["filters"] for s, sc in report["scenarios"].items()}
        print(label, {s: round(f["gmf"]["mean_error_m"], 2) for s, f in results[label].items()})
    pf = next(iter(results.values()))
    lines = [
        f"# GMF variants on the radio study (N = {args.particles}, {args.runs} runs × 2 robots "
        f"per scenario, seed {args.seed})", "",
        "Time-averaged position error per (run, robot) pair, mean ± std over the pairs; "
        "iteration time on steps with a reading. Every variant sees the same simulated runs.",
        "", "| GMF variant | los error (m) | nlos error (m) | los final (m) | nlos final (m) "
        "| iteration (ms) |", "|---|---:|---:|---:|---:|---:|",
    ]
    for label, r in results.items():
        g = {s: r[s]["gmf"] for s in ("los", "nlos")}
        lines.append(
            f"| {label} | {g['los']['mean_error_m']:.2f} ± {g['los']['std_error_m']:.2f} | "
            f"{g['nlos']['mean_error_m']:.2f} ± {g['nlos']['std_error_m']:.2f} | "
            f"{g['los']['final_error_m']:.2f} | {g['nlos']['final_error_m']:.2f} | "
            f"{1e3 * (g['los']['iteration_time_s'] + g['nlos']['iteration_time_s']) / 2:.2f} |")
    p = {s: pf[s]["pf"] for s in ("los", "nlos")}
    lines.append(
        f"| *PF (reference)* | {p['los']['mean_error_m']:.2f} ± {p['los']['std_error_m']:.2f} | "
        f"{p['nlos']['mean_error_m']:.2f} ± {p['nlos']['std_error_m']:.2f} | "
        f"{p['los']['final_error_m']:.2f} | {p['nlos']['final_error_m']:.2f} | "
        f"{1e3 * (p['los']['iteration_time_s'] + p['nlos']['iteration_time_s']) / 2:.2f} |")
    lines += ["", "Produced by:", "", "```sh", command, "```", ""]
    text = "\n".join(lines)
    atomic_write(out.with_suffix(".md"), lambda fh: fh.write(text.encode()))
    atomic_write(out / "results.json",
                 lambda fh: fh.write((json.dumps(results, indent=1) + "\n").encode()))
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
