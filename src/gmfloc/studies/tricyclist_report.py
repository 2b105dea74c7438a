"""The report folder of a blind-tricyclist study: JSON, the table, two figures.

:func:`write_report` writes into ``out``:

- ``results.json`` — the report of :func:`gmfloc.studies.tricyclist.run_tricyclist_study`;
- ``table.md`` — the table (:func:`gmfloc.studies.tricyclist.format_table`) with the
  NEES bound, the command that produced it and the failed runs, if any;
- ``rmse.png`` — position RMSE against time, one line per filter (and the posterior
  Cramér–Rao bound, dashed, when the report has it);
- ``nees.png`` — NEES median and exceedance fraction against time.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from gmfloc.files import atomic_write
from gmfloc.models.tricyclist import DT
from gmfloc.studies.tricyclist import NEES_BOUND
from gmfloc.studies.tricyclist_plots import plot_nees, plot_rmse

__all__ = ["write_report"]


def _text(path: Path, text: str) -> None:
    atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))


def write_report(out: str | Path, report: Mapping[str, Any], table: str, command: str) -> Path:
    """Write the report folder (see the module docstring); return its path."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _text(out / "results.json", json.dumps(report, indent=2, allow_nan=False) + "\n")
    c = report["config"]
    md = (
        f"# Blind tricyclist: {report['n_runs_ok']} of {c['runs']} Monte Carlo runs, "
        f"N = {c['particles']}\n\n{table}\n\n"
        f"NEES bound: χ²⁻¹(0.9999, 7) = {NEES_BOUND:.3f}. "
        f"Times: filter loop only.\n\n"
        f"Produced by:\n\n```sh\n{command}\n```\n"
    )
    if report["failed_runs"]:
        md += "\nFailed runs:\n\n" + "".join(
            f"- run {f['run']} (seed {f['seed']}): {f['error']}\n" for f in report["failed_runs"]
        )
    _text(out / "table.md", md)
    m = report["n_runs_ok"]
    plot_rmse(
        report["rmse_m"], out / "rmse.png", dt=DT,
        title=f"Blind tricyclist: position RMSE ({m} runs, N = {c['particles']})",
        bound=report["bound"]["rmse_m"] if report.get("bound") else None,
    )
    stats = {
        name: {"median": p["nees_median_k"], "exceed_frac": p["nees_exceed_frac_k"],
               "nan_frac": p["nees_nan_frac"]}
        for name, p in report["per_filter"].items()
    }
    plot_nees(
        stats, out / "nees.png", bound=NEES_BOUND, dof=7, dt=DT,
        title=f"Blind tricyclist: NEES ({m} runs, N = {c['particles']})",
    )
    return out
