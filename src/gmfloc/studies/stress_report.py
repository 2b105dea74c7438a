"""The stress suite's report as markdown (:func:`format_report`): one table per variant,
one row per (data set, method), the figures of :func:`gmfloc.studies.stress.run_stress`."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from gmfloc.studies.common import markdown_table

__all__ = [
    "CLEAN_RATIO",
    "CLEAN_VARIANT",
    "EXTRA_M_VARIANTS",
    "RETURN_TIMES",
    "SEED_SPREAD_FRACTION",
    "SEED_SPREAD_M",
    "clean_table",
    "format_report",
    "seed_table",
    "summary_table",
]

#: Seed stability: the seeds' final errors agree when their range (max − min) is at most
#: the larger of :data:`SEED_SPREAD_M` and :data:`SEED_SPREAD_FRACTION` of their median
SEED_SPREAD_M = 3.0
SEED_SPREAD_FRACTION = 0.2

#: Against the unchanged data (variant :data:`CLEAN_VARIANT`): a perturbation is absorbed
#: when the final error is at most :data:`CLEAN_RATIO` × the unchanged data's (same data
#: set, method and seeds); for the variants of :data:`EXTRA_M_VARIANTS` (the source beyond
#: the walked path, whose unchanged figure says nothing of the farther source) at most
#: the unchanged final error plus that many metres
CLEAN_VARIANT = "0"
CLEAN_RATIO = 1.25
EXTRA_M_VARIANTS = {"4": 5.0}

#: the moved source's two return times (variant 5) and the count of seeds each is a mean
#: over: back within tolerance to stay to the end, and first back for 20 steps
RETURN_TIMES = (("recovery_s", "recovered_seeds"), ("back_s", "back_seeds"))

LABEL = {"gmf": "GMF", "pf": "PF", "pgm-ds": "PGM-DS", "pgm-du": "PGM-DU", "ekf": "EKF",
         "ukf": "UKF", "baseline-strongest": "strongest reading"}


def _label(method: str) -> str:
    """``"gmf+offset"`` → ``"GMF+offset"``; a plain name by :data:`LABEL`."""
    name, plus, wrap = method.partition("+")
    return LABEL.get(name, name) + (plus + wrap)


def _f(v: Any, nd: int = 2) -> str:
    return "–" if v is None else f"{v:.{nd}f}"


def _checks(checks: Mapping[str, Any]) -> str:
    return ", ".join(f"{k} = {v:.3g}" if isinstance(v, float) else f"{k} = {v}"
                     for k, v in checks.items())


def variant_table(variant: Mapping[str, Any]) -> str:
    """Rows ``data set, method, final, mean, coverage95, mean NEES[, recovery, back]``
    (variant 5: the time until the error is back within tolerance to stay to the end, and
    until it first is for 20 steps; each the mean over the seeds that got back, and how
    many did)."""
    recovery = any("recovery_s" in m for d in variant["data"].values()
                   for m in d["methods"].values())
    head = ["data", "method", "final (m)", "mean (m)", "coverage95", "mean NEES"]
    extra = ["recovery, to stay (s)", "back, 20 s (s)"] if recovery else []
    rows = [head + extra]
    for ds, d in variant["data"].items():
        seeds = len(d.get("seeds") or [])
        for name, m in d["methods"].items():
            label = _label(name)
            if "status" in m:
                rows.append([ds, label, m["status"][:60], "", "", ""] + [""] * len(extra))
                continue
            row = [ds, label, _f(m["final_error_m"]), _f(m["mean_error_m"]),
                   _f(m["coverage95"]), _f(m["mean_nees"], 1)]
            for key, count in RETURN_TIMES if recovery else ():
                r, n = m.get(key), m.get(count)
                cell = "never" if r is None and name != "baseline-strongest" else _f(r, 0)
                if r is not None and n is not None and seeds > 1:
                    cell += f" ({n} of {seeds} seeds)"
                row.append(cell)
            rows.append(row)
    return markdown_table(rows)


def summary_table(report: Mapping[str, Any], dataset: str) -> str:
    """One row per variant run on ``dataset``, one column per method: ``mean error (m) /
    coverage95`` (``–`` where there is none)."""
    methods = [*report["filters"], "baseline-strongest"]
    rows = [["variant", *(_label(m) for m in methods)]]
    for vid, v in report["variants"].items():
        d = v["data"].get(dataset)
        if d is None:
            continue
        cells = []
        for m in methods:
            r = d["methods"].get(m, {})
            cells.append("n/a" if "status" in r else
                         f"{_f(r.get('mean_error_m'))} / {_f(r.get('coverage95'))}")
        rows.append([f"{vid} {v['name']}", *cells])
    return markdown_table(rows)


def clean_table(report: Mapping[str, Any], dataset: str) -> str:
    """One row per method, one column per perturbed variant run on ``dataset``: the final
    error against that of the unchanged data (variant :data:`CLEAN_VARIANT`, same seeds)
    — ``1.07×``, or ``+2.9 m`` for the variants of :data:`EXTRA_M_VARIANTS` — in bold when
    beyond :data:`CLEAN_RATIO` (or the margin); ``""`` without the unchanged data."""
    clean = report["variants"].get(CLEAN_VARIANT, {}).get("data", {}).get(dataset)
    if clean is None:
        return ""
    vids = [v for v, r in report["variants"].items()
            if v != CLEAN_VARIANT and dataset in r["data"]]
    if not vids:
        return ""
    rows = [["method", *(f"{v} {report['variants'][v]['name']}" for v in vids)]]
    for name, c in clean["methods"].items():
        f0 = c.get("final_error_m")
        if f0 is None:
            continue
        cells = []
        for v in vids:
            f = report["variants"][v]["data"][dataset]["methods"].get(name, {}).get(
                "final_error_m")
            if f is None:
                cells.append("–")
            elif v in EXTRA_M_VARIANTS:
                cell = f"{f - f0:+.1f} m"
                cells.append(cell if f <= f0 + EXTRA_M_VARIANTS[v] else f"**{cell}**")
            else:
                cell = f"{f / f0:.2f}×" if f0 > 0 else "–"
                cells.append(cell if f0 > 0 and f <= CLEAN_RATIO * f0 else f"**{cell}**")
        rows.append([_label(name), *cells])
    return markdown_table(rows) if len(rows) > 1 else ""


def seed_table(report: Mapping[str, Any]) -> str:
    """One row per (variant, data set, method) with per-seed final errors on data that
    are the same for every seed (logs: the filters' seeds alone differ; a simulated data
    set, ``seed_changes_data``, is simulated afresh from each seed and is left out): the
    seeds' final errors, their range (max − min), the allowed range (the larger of
    :data:`SEED_SPREAD_M` and :data:`SEED_SPREAD_FRACTION` × their median) and whether the
    range is within it; ``""`` when there is no such row."""
    rows = _seed_rows(report)
    head = ["variant", "data", "method", "final error by seed (m)", "range (m)",
            "allowed (m)", "stable"]
    return markdown_table([head, *rows]) if rows else ""


def _seed_rows(report: Mapping[str, Any]) -> list[list[str]]:
    import statistics

    rows = []
    for vid, v in report["variants"].items():
        for ds, d in v["data"].items():
            if d.get("seed_changes_data"):
                continue
            for name, m in d["methods"].items():
                finals = [f for f in m.get("final_error_m_by_seed") or [] if f is not None]
                if len(finals) < 2:
                    continue
                spread = max(finals) - min(finals)
                allowed = max(SEED_SPREAD_M, SEED_SPREAD_FRACTION * statistics.median(finals))
                rows.append([f"{vid} {v['name']}", ds, _label(name),
                             ", ".join(_f(f, 1) for f in finals), _f(spread),
                             _f(allowed), "yes" if spread <= allowed else "**no**"])
    return rows


def format_report(report: Mapping[str, Any], header: str = "") -> str:
    """The whole report: ``header``, the summaries, then one section per variant with
    its data checks and its table."""
    parts = [header] if header else []
    datasets = list(dict.fromkeys(ds for v in report["variants"].values() for ds in v["data"]))
    for ds in datasets:
        parts += [f"## Summary on {ds}: mean error (m) / coverage95\n",
                  summary_table(report, ds), ""]
    for ds in datasets:
        table = clean_table(report, ds)
        if table:
            extra = "; ".join(f"variant {v}: the unchanged final error + {m:g} m"
                              for v, m in EXTRA_M_VARIANTS.items())
            parts += [f"## Against the unchanged data on {ds}: final error / the unchanged "
                      f"data's (bold: beyond {CLEAN_RATIO:g}×; {extra})\n", table, ""]
    seeds = _seed_rows(report)
    if seeds:
        stable = sum(r[-1] == "yes" for r in seeds)
        parts += [f"## Seed stability: {stable} of {len(seeds)} stable (the same log, the "
                  f"filters' seeds differ; range of the final errors ≤ max({SEED_SPREAD_M:g} "
                  f"m, {SEED_SPREAD_FRACTION:.0%} of their median))\n", seed_table(report), ""]
    for vid, v in report["variants"].items():
        parts += [f"## {vid}. {v['name']}: {v['description']}\n"]
        for ds, d in v["data"].items():
            note = "" if d["status"] == "ok" else f" **{d['status']}**"
            parts.append(f"- {ds}: {_checks(d['checks'])}{note}")
        parts += ["", variant_table(v), ""]
    if report.get("failures"):
        parts += ["## Failed jobs\n", *(f"- {f}" for f in report["failures"]), ""]
    return "\n".join(parts)


def main(argv: list[str] | None = None) -> None:
    """``python -m gmfloc.studies.stress_report STRESS_JSON OUT_MD [INTRO_MD]``: write
    ``OUT_MD`` = the text of ``INTRO_MD`` (if given) + :func:`format_report`."""
    import json
    import sys
    from pathlib import Path

    args = sys.argv[1:] if argv is None else argv
    report = json.loads(Path(args[0]).read_text(encoding="utf-8"))
    intro = Path(args[2]).read_text(encoding="utf-8") if len(args) > 2 else ""
    Path(args[1]).write_text(format_report(report, intro) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
