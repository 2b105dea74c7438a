"""GMF ablations on the blind tricyclist (the paper's §IV; see ``docs/results/tricyclist.md``).

Runs the ``gmfloc tricyclist`` study once per GMF variant — ``mi_bound``
replace / project / off, ``init_cov`` identity / prior, ``mean_noise`` on / off,
``weight_cov`` R / S, the iterated EKF (``iterations``), Silverman's bandwidth — with
the same master seed (so every variant sees the same truths and measurements), and
writes a table of terminal RMSE, ARMSE and time per run to
``docs/results/tricyclist_ablations.md`` plus the raw JSON.

    python scripts/tricyclist_ablations.py --runs 20 --particles 7000 --workers 2
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from gmfloc.cli.main import main as gmfloc_main

VARIANTS: dict[str, dict[str, object]] = {
    "default (replace, identity, mean noise, R)": {},
    "mi_bound=project": {"mi_bound": "project"},
    "mi_bound=off": {"mi_bound": "off"},
    "init_cov=prior": {"init_cov": "prior"},
    "mean_noise=false": {"mean_noise": False},
    "weight_cov=S": {"weight_cov": "S"},
    "iterations=2": {"iterations": 2},
    "iterations=3": {"iterations": 3},
    "iterations=5": {"iterations": 5},
    "bandwidth=0.415": {"bandwidth": 0.415},
    "bandwidth=0.22": {"bandwidth": 0.22},
    "bandwidth=0.28": {"bandwidth": 0.28},
}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--particles", type=int, default=7000)
    ap.add_argument("--seed", type=int, default=42)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="docs/results/tricyclist_ablations")
    args = ap.parse_args()
    out = Path(args.out)
    rows, commands = [], []
    for label, opts in VARIANTS.items():
        slug = label.split(" ")[0].replace("=", "-")
        argv = ["tricyclist", "--filters", "gmf", "--particles", str(args.particles),
                "--runs", str(args.runs), "--seed", str(args.seed),
                "--workers", str(args.workers), "--out", str(out / slug), "--no-progress"]
        for key, value in opts.items():
            argv += ["--option", f"gmf.{key}={json.dumps(value)}"]
        commands.append("gmfloc " + shlex.join(argv))
        if gmfloc_main(argv) != 0:
            print(f"variant {label!r} failed", file=sys.stderr)
            return 1
        report = json.loads((out / slug / "results.json").read_text())
        g = report["filters"]["gmf"]
        rows.append((label, g["terminal_rmse_m"], g["armse_m"], g["time_per_run_s"],
                     g["nees_exceed_frac"]))
    lines = [
        f"# GMF ablations on the blind tricyclist (N = {args.particles}, {args.runs} runs, "
        f"seed {args.seed})",
        "",
        "| GMF variant | terminal RMSE (m) | ARMSE (m) | time/run (s) | NEES>99.99% |",
        "|---|---:|---:|---:|---:|",
        *[f"| {r[0]} | {r[1]:.2f} | {r[2]:.2f} | {r[3]:.2f} | {r[4]:.1%} |" for r in rows],
        "",
        "Produced by `python scripts/tricyclist_ablations.py "
        f"--runs {args.runs} --particles {args.particles} --seed {args.seed} "
        f"--workers {args.workers}`, i.e.:",
        "",
        "```sh",
        *commands,
        "```",
        "",
    ]
    (out.parent / "tricyclist_ablations.md").write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
