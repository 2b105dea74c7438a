"""The README's code runs, and so does the quick-start example."""

from __future__ import annotations

import json
import re
import runpy
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("doc", ["README.md", "docs/radio.md", "docs/bound.md"])
def test_python_blocks_run(doc):
    text = (ROOT / doc).read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, f"{doc} has no python example"
    for block in blocks:
        exec(compile(block, doc, "exec"), {})


def test_quickstart_example_runs(capsys):
    runpy.run_path(str(ROOT / "examples" / "quickstart.py"), run_name="__main__")
    out = capsys.readouterr().out
    lines = {line.split()[0]: line.split() for line in out.splitlines()[1:]}
    assert set(lines) == {"ekf", "ukf", "gmf", "pf", "pgm-ds", "pgm-du"}
    assert float(lines["ekf"][1]) == 0.0 and float(lines["ukf"][1]) == 0.0


def test_ablation_variants_are_valid_gmf_options():
    import gmfloc

    ns = runpy.run_path(str(ROOT / "scripts" / "tricyclist_ablations.py"), run_name="mod")
    valid = gmfloc.filter_options("gmf")
    for opts in ns["VARIANTS"].values():
        assert set(opts) <= set(valid)


def test_committed_tricyclist_results_match_the_docs():
    """The numbers quoted in README and docs/results/tricyclist.md are those of results.json."""
    import json

    report = json.loads((ROOT / "docs/results/tricyclist/results.json").read_text())
    assert report["config"]["particles"] == 7000 and report["config"]["runs"] == 100
    readme = (ROOT / "README.md").read_text()
    doc = (ROOT / "docs/results/tricyclist.md").read_text()
    for name, label in [("gmf", "GMF"), ("pgm-ds", "PGM-DS"), ("pgm-du", "PGM-DU"), ("pf", "PF")]:
        f = report["filters"][name]
        assert len(report["rmse_m"][name]) == 283
        cells = f"{f['terminal_rmse_m']:.2f} | {f['armse_m']:.2f}"
        assert f"| {label} | {cells} |" in readme, name
        times = f"{f['time_per_run_s']:.2f} ({f['time_per_run_iqr_s']:.2f})"  # median (IQR)
        assert f"| {name} | {cells} | {times} |" in doc, name
        assert f"| {label} | {cells} | {f['time_per_run_s']:.2f} |" in readme, name


def test_committed_radio_results_match_the_docs():
    """The numbers in docs/results/radio.md are those of docs/results/radio.json."""
    import json

    report = json.loads((ROOT / "docs/results/radio.json").read_text())
    same = json.loads((ROOT / "docs/results/radio/results.json").read_text())
    assert report == same
    c = report["config"]
    assert c["particles"] == 3000 and c["runs"] >= 20 and c["scenarios"] == ["los", "nlos"]
    doc = (ROOT / "docs/results/radio.md").read_text()
    readme = (ROOT / "README.md").read_text()
    for s in ("los", "nlos"):
        for name, m in report["scenarios"][s]["filters"].items():
            cells = f"| {s} | {name} | {m['mean_error_m']:.2f} ± {m['std_error_m']:.2f} |"
            assert cells in doc, cells
            assert f"| {s} | {name} | {m['mean_error_m']:.2f} |" in readme, (s, name)


def test_committed_real_results_match_the_docs_and_meet_the_target():
    """docs/results/real.json is keyed by data set, holds each data set's committed
    evaluation, and the tables of real.md / README quote it; on every data set the
    GMF's time-averaged error beats the strongest-reading baseline (issue 5)."""
    import json

    from gmfloc.radio.datasets import DATASETS

    report = json.loads((ROOT / "docs/results/real.json").read_text())
    assert sorted(report) == sorted(DATASETS)
    doc = (ROOT / "docs/results/real.md").read_text()
    readme = (ROOT / "README.md").read_text()
    for ds, rep in report.items():
        saved = json.loads((ROOT / f"docs/results/real/{ds}/loo-offset/results.json").read_text())
        assert saved["summary"] == rep["summary"] and saved["dataset"] == ds
        assert rep["particles"] == 3000 and rep["estimate_offset"] and rep["protocol"] == "loo"
        s = rep["summary"]
        assert s["gmf"]["mean_error_m"] < s["baseline-strongest"]["mean_error_m"], ds
        for m in ("gmf", "pf", "pgm-ds", "pgm-du", "baseline-strongest", "batch-ls"):
            assert f"{s[m]['mean_error_m']:.2f} / {s[m]['final_error_m']:.2f}" in doc, (ds, m)
        cells = " | ".join(f"{s[m]['mean_error_m']:.2f}" for m in
                           ("gmf", "pf", "pgm-ds", "pgm-du", "baseline-strongest", "batch-ls"))
        assert f"| {ds} | {cells} |" in readme, ds
        for fig in ("map.png", "errors.png", "error_vs_time.png"):
            assert (ROOT / f"docs/results/real/{ds}/loo-offset/{fig}").stat().st_size > 10_000


def test_committed_speed_report_is_the_one_in_performance_md():
    """docs/results/performance.md quotes the tables of docs/results/speed/speed.json."""
    import json

    from gmfloc.studies.speed import format_report

    report = json.loads((ROOT / "docs/results/speed/speed.json").read_text())
    doc = (ROOT / "docs/results/performance.md").read_text()
    lines = [ln for ln in format_report(report).splitlines() if ln.startswith("|")]
    assert len(lines) > 60
    for ln in lines:
        assert ln in doc, ln
    radio = {(r["filter"], r["N"]): r["median_s"] for r in report["results"]
             if r["model"] == "radio"}
    assert f"{1e3 * radio[('gmf', 3000)]:.3f} ms" in doc


def test_committed_search_results_match_the_docs():
    """The numbers in docs/results/search.md and the README are those of
    docs/results/search/results.json (the issue's study: 20 runs, 2 robots, N = 3000)."""
    import json

    report = json.loads((ROOT / "docs/results/search/results.json").read_text())
    c = report["config"]
    assert (c["particles"], c["runs"], c["robots"]) == (3000, 20, 2)
    assert c["scenarios"] == ["los", "nlos"] and c["policies"] == ["info", "greedy", "explore"]
    doc = (ROOT / "docs/results/search.md").read_text()
    readme = (ROOT / "README.md").read_text()
    for s in ("los", "nlos"):
        for p, m in report["scenarios"][s]["policies"].items():
            row = f"| {s} | {p} | {100 * m['success_rate']:.0f} % |"
            assert row in doc and row in readme, row


def _search_rows(report, label=""):
    """The leading cells of a search table's rows: ``| [label |] scenario | policy |
    success | median |`` per scenario and policy of ``report``."""
    for s in ("los", "nlos"):
        for p, m in report["scenarios"][s]["policies"].items():
            t = m["median_time_to_find_s"]
            yield (f"| {label + ' | ' if label else ''}{s} | {p} | "
                   f"{100 * m['success_rate']:.0f} % | {'–' if t is None else format(t, '.0f')} |")


def test_committed_walls_and_fused_search_results_match_the_docs():
    """The map-aware (``--walls``) and shared-readings (``--fuse``) rows of
    docs/results/search.md are those of their committed reports (20 runs, 2 robots,
    N = 3000)."""
    doc = (ROOT / "docs/results/search.md").read_text()
    for path, label, fuse, params in (
            ("search_walls", "", False, {"walls": True}),
            ("search_fused/paper", "paper", True, {}),
            ("search_fused/walls", "`--walls`", True, {"walls": True})):
        report = json.loads((ROOT / "docs/results" / path / "results.json").read_text())
        c = report["config"]
        assert (c["particles"], c["runs"], c["robots"]) == (3000, 20, 2)
        assert c["model_params"] == params and c.get("fuse", False) is fuse
        if params:
            assert c["options"]["gmf"]["bandwidth"] == 0.05
        for row in _search_rows(report, label):
            assert row in doc, row


def test_committed_walls_fusion_results_match_the_docs():
    """docs/results/fusion.md's map-aware rows are those of fusion/{independent,
    walls_independent,walls_joint}/results.json."""
    def load(d):
        return json.loads((ROOT / f"docs/results/fusion/{d}/results.json").read_text())

    reports = [load(d) for d in ("independent", "walls_independent", "walls_joint")]
    assert reports[1]["config"]["model"]["walls"]["n_walls"] == 98
    assert reports[2]["config"]["fusion"]["mode"] == "joint"
    doc = (ROOT / "docs/results/fusion.md").read_text()
    for s in ("los", "nlos"):
        for f in ("gmf", "pf"):
            for src in ("s1", "s2", "all"):
                e = [r["scenarios"][s]["filters"][f]["mean_error_m"] if src == "all" else
                     r["scenarios"][s]["source_mean_error_m"][f][src] for r in reports]
                row = (f"| {s} | {f} | {src} | {e[0]:.2f} | {e[1]:.2f} | {e[2]:.2f} | "
                       f"{100 * (e[2] / e[1] - 1):+.1f} % |")
                assert row in doc, row


def test_bound_doc_quotes_bound_json():
    """docs/bound.md's table is docs/results/tricyclist/bound.json, whose filters are the
    committed study's (results.json) over the bound."""
    bound = json.loads((ROOT / "docs/results/tricyclist/bound.json").read_text())
    study = json.loads((ROOT / "docs/results/tricyclist/results.json").read_text())
    doc = (ROOT / "docs/bound.md").read_text()
    b = bound["bound"]
    assert f"**{b['terminal_m']:.3f}** | **{b['time_avg_m']:.3f}**" in doc
    for name, m in bound["filters"].items():
        s = study["filters"][name]
        assert m["terminal_rmse_m"] == s["terminal_rmse_m"] and m["armse_m"] == s["armse_m"]
        assert m["terminal_x_bound"] == pytest.approx(s["terminal_rmse_m"] / b["terminal_m"])
        assert (f"| {name} | {m['terminal_rmse_m']:.2f} | {m['armse_m']:.2f} | "
                f"{m['terminal_x_bound']:.2f} | {m['armse_x_bound']:.2f} |") in doc


def test_bound_doc_quotes_the_radio_bound_json():
    bound = json.loads((ROOT / "docs/results/radio/bound.json").read_text())
    doc = (ROOT / "docs/bound.md").read_text()
    for s, sc in bound["scenarios"].items():
        b = sc["bound"]
        assert f"| {s} | **PCRB** | **{b['terminal_m']:.2f}** | **{b['time_avg_m']:.2f}** |" in doc
        for name, m in sc["filters"].items():
            assert (f"| {s} | {name} | {m['terminal_rmse_m']:.2f} | {m['armse_m']:.2f} | "
                    f"{m['terminal_x_bound']:.2f} | {m['armse_x_bound']:.2f} |") in doc


def test_committed_80_run_search_blocks_match_the_docs():
    """docs/results/search.md's 80-run `los` table (info and explore per block of 20 runs)
    is that of docs/results/search_80/results.json, whose first 20 runs are the study's."""
    import numpy as np

    report = json.loads((ROOT / "docs/results/search_80/results.json").read_text())
    study = json.loads((ROOT / "docs/results/search/results.json").read_text())
    c = report["config"]
    assert (c["runs"], c["seed"], c["robots"], c["particles"]) == (80, 1, 2, 3000)
    doc = (ROOT / "docs/results/search.md").read_text()
    assert c["command"] in " ".join(doc.replace("\\\n", " ").split())
    pol = report["scenarios"]["los"]["policies"]

    def median(times):  # the study's: the lower median, a source not found counts as inf
        t = np.sort([np.inf if v is None else v for v in times])
        return t[(t.size - 1) // 2]

    for p in ("info", "explore"):  # runs 0-19 are the 20-run study's
        assert pol[p]["times_to_find_s"][:40] == \
            study["scenarios"]["los"]["policies"][p]["times_to_find_s"]
    for label, sl in (("0–19 (the study above)", slice(0, 40)), ("20–39", slice(40, 80)),
                      ("40–59", slice(80, 120)), ("60–79", slice(120, 160)),
                      ("all 80 (160 sources)", slice(0, 160))):
        mi, me = (median(pol[p]["times_to_find_s"][sl]) for p in ("info", "explore"))
        assert f"| {label} | {mi:.0f} | {me:.0f} | {mi / me:.2f} × |" in doc, label
