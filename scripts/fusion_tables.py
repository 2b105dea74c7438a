"""The tables of ``docs/results/fusion.md``, from the committed JSON files.

Reads ``docs/results/fusion/{independent,joint,decentralised}/results.json``,
``datasets.json`` and ``cost.json`` (those present) and prints markdown.

Run: ``python scripts/fusion_tables.py docs/results/fusion``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

MODES = ("independent", "joint", "decentralised")


def _pct(a: float, b: float) -> str:
    return f"{100 * (a / b - 1):+.1f} %"


def _by_source(sc: dict, f: str, runs: set[int] | None = None) -> dict[str, float]:
    """Mean of the pairs' time-averaged errors per source id (and ``"all"``), over the
    runs in ``runs`` (all when ``None``)."""
    errs = sc["detail"][f]["pair_mean_error_m"]
    out: dict[str, list[float]] = {}
    for p, e in zip(sc["pairs"], errs, strict=True):
        if runs is None or p["run"] in runs:
            sid = p["robot"].rpartition("/")[2]  # pairs: "s1" (joint), "r1/s1" (decentralised)
            for key in (sid, "all"):
                out.setdefault(str(key), []).append(e)
    return {k: sum(v) / len(v) for k, v in out.items()}


def main() -> None:
    base = Path(sys.argv[1])
    rep = {m: json.loads((base / m / "results.json").read_text()) for m in MODES[:2]}
    dec: dict[str, dict] = {}  # scenario -> its decentralised report's scenario entry
    for path in sorted(base.glob("decentralised*/results.json")):
        for s, sc in json.loads(path.read_text())["scenarios"].items():
            dec[s] = sc
    print("| scenario | filter | source | independent (m) | joint (m) | joint vs independent "
          "| runs | joint, same runs (m) | decentralised (m) | decentralised vs joint |")
    print("|---|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for s, jsc in rep["joint"]["scenarios"].items():
        isc = rep["independent"]["scenarios"][s]
        for f in jsc["filters"]:
            ind = {**isc["source_mean_error_m"][f], "all": isc["filters"][f]["mean_error_m"]}
            jo = {**jsc["source_mean_error_m"][f], "all": jsc["filters"][f]["mean_error_m"]}
            d = dec.get(s)
            runs = None if d is None else {p["run"] for p in d["pairs"]}
            jr = None if d is None else _by_source(jsc, f, runs)
            dd = None if d is None else _by_source(d, f)
            for sid in [*jsc["source_mean_error_m"][f], "all"]:
                tail = ("– | – | – | –" if d is None else
                        f"{len(runs)} | {jr[sid]:.2f} | {dd[sid]:.2f} | {_pct(dd[sid], jr[sid])}")
                print(f"| {s} | {f} | {sid} | {ind[sid]:.2f} | {jo[sid]:.2f} | "
                      f"{_pct(jo[sid], ind[sid])} | {tail} |")
    if dec:
        late = {s: sc["late_readings"] for s, sc in dec.items()}
        print(f"\nlate readings (decentralised): {json.dumps(late)}")
    print("\n| scenario | filter | independent: coverage95 / mean NEES | joint | "
          "decentralised |")
    print("|---|---|---:|---:|---:|")

    def honest(sc: dict | None, f: str) -> str:
        m = None if sc is None else sc["filters"].get(f, {})
        if not m or m.get("coverage95") is None:
            return "–"
        return f"{m['coverage95']:.2f} / {m['mean_nees']:.1f}"

    for s, jsc in rep["joint"]["scenarios"].items():
        for f in jsc["filters"]:
            print(f"| {s} | {f} | {honest(rep['independent']['scenarios'][s], f)} | "
                  f"{honest(jsc, f)} | {honest(dec.get(s), f)} |")
    ds = base / "datasets.json"
    if ds.exists():
        print("\n| data set | filter | sources | joint wins | mean joint (m) | mean best single "
              "track (m) | joint vs best single |")
        print("|---|---|---:|---:|---:|---:|---:|")
        for name, r in json.loads(ds.read_text()).items():
            for f, v in r["summary"].items():
                print(f"| {name} | {f} | {v['sources']} | {v['joint_wins']} | "
                      f"{v['mean_joint_m']:.2f} | {v['mean_best_single_m']:.2f} | "
                      f"{_pct(v['mean_joint_m'], v['mean_best_single_m'])} |")
    cost = base / "cost.json"
    if cost.exists():
        print("\n| filter | N | readings per step | step (ms) | fit: fixed + per reading (ms) |")
        print("|---|---:|---|---|---|")
        for c in json.loads(cost.read_text()):
            print(f"| {c['filter']} | {c['particles']} | {', '.join(map(str, c['readings']))} | "
                  f"{', '.join(f'{1e3 * v:.2f}' for v in c['step_s'])} | "
                  f"{1e3 * c['fixed_s']:.2f} + {1e3 * c['per_reading_s']:.2f} · m (largest "
                  f"residual {1e3 * c['linear_residual_max_s']:.2f}) |")


if __name__ == "__main__":
    main()
