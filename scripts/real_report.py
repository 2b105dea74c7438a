"""Collect the committed real-data evaluations into docs/results/real.json and real.md.

The evaluations themselves are the commands printed in real.md (one per data set and
protocol, each writing docs/results/real/<dataset>/<protocol>/); this script only reads
their results.json files::

    python scripts/real_report.py [--results docs/results]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from gmfloc.radio.datasets import DATASETS
from gmfloc.studies.common import markdown_table
from gmfloc.studies.real import METHODS

#: the headline protocol first; the others are compared in one table
PROTOCOLS = {
    "loo-offset": "leave-one-out calibration + estimated offset",
    "loo": "leave-one-out calibration",
    "generic-offset": "generic model + estimated offset",
}
HEADLINE = "loo-offset"
LABEL = {"gmf": "GMF", "pf": "PF", "pgm-ds": "PGM-DS", "pgm-du": "PGM-DU", "ekf": "EKF",
         "baseline-strongest": "strongest reading (baseline)",
         "batch-ls": "batch LS (oracle-ish)"}



TEMPERING_NOTES = """\
**POWDER's coverage and the shadowing's correlation length.** POWDER's walks pass hundreds
of metres from the receivers, where the readings' errors (shadowing, and the leave-one-out
model's own error at those ranges) stay alike over tens of metres. With the tempering's
fixed 2 m cells (`gmfloc.radio.tempering`, `cell_angle = 0`) every 2 m of a long walk
counted as new information and the GMF / PF covered only 0.61 / 0.55 of the steps (mean
NEES 18 / 56). The cells now grow with the belief's range (`cell_angle = 0.15` rad: side
`max(2 m, 0.15 · d)`; readings whose paths to the source differ by less than ~9° share
its nearby obstacles), which leaves the indoor data sets as they were and makes POWDER's
beliefs honest at the same error: GMF 562 → 566 m, coverage 0.61 → 0.81; PF 556 → 564 m,
0.55 → 0.82. A fixed longer cell would have cost accuracy indoors (Daniş 5.53 → 6.35 m at
30 m cells). Sweeps of both (headline protocol, one process):
[real/tempering_cells.md](real/tempering_cells.md), `PYTHONPATH=src python
scripts/tempering_cells.py --cells 2 --angles 0,0.05,0.1,0.15,0.2,0.3 --filters gmf` (and
`pf`; `--cells 2,10,30,60,100 --angles 0` for the fixed cells).
"""

def _f(v: float | None, nd: int = 2) -> str:
    return "–" if v is None else f"{v:.{nd}f}"


def load(results: Path) -> dict[str, dict[str, dict]]:
    out: dict[str, dict[str, dict]] = {}
    for ds in DATASETS:
        for proto in PROTOCOLS:
            path = results / "real" / ds / proto / "results.json"
            if path.exists():
                out.setdefault(ds, {})[proto] = json.loads(path.read_text())
    return out


def _method_table(reports: dict[str, dict[str, dict]], header: str, cell) -> str:
    """One row per method, one column per data set: ``cell(summary[method])`` of the
    headline report (``–`` where the method did not run)."""
    rows = [["method", *(header.format(ds=ds) for ds in reports)]]
    for m in METHODS:
        summaries = (reports[ds][HEADLINE]["summary"].get(m) for ds in reports)
        rows.append([LABEL[m], *("–" if s is None else cell(s) for s in summaries)])
    return markdown_table(rows)


def headline_table(reports: dict[str, dict[str, dict]]) -> str:
    return _method_table(reports, "{ds} mean / final (m)",
                         lambda s: f"{_f(s['mean_error_m'])} / {_f(s['final_error_m'])}")


def honesty_table(reports: dict[str, dict[str, dict]]) -> str:
    """Coverage of the 95 % ellipse and mean NEES per filter and data set (``–`` for the
    references, which have no covariance, and for results written before these keys)."""
    return _method_table(reports, "{ds} coverage95 / mean NEES",
                         lambda s: f"{_f(s.get('coverage95'))} / {_f(s.get('mean_nees'), 1)}")


def ratio_table(reports: dict[str, dict[str, dict]]) -> str:
    return _method_table(reports, "{ds}: error / batch LS", lambda s: _f(s["vs_batch_ls"]))


def protocol_table(reports: dict[str, dict[str, dict]]) -> str:
    methods = ["gmf", "pf", "baseline-strongest", "batch-ls"]
    rows = [["data set", "protocol", *(LABEL[m] for m in methods)]]
    for ds, by_proto in reports.items():
        for proto, rep in by_proto.items():
            rows.append([ds, proto, *(_f(rep["summary"].get(m, {}).get("mean_error_m"))
                                      for m in methods)])
    return markdown_table(rows)


def time_table(reports: dict[str, dict[str, dict]]) -> str:
    rows = [["data set", "sources", "test runs", *(f"{LABEL[m]} (ms)" for m in METHODS[:4]),
             "evaluation (s)"]]
    for ds, by_proto in reports.items():
        rep = by_proto[HEADLINE]
        it = [rep["summary"].get(m, {}).get("iteration_time_s") for m in METHODS[:4]]
        rows.append([ds, str(len(rep["sources"])), ", ".join(rep["test_runs"]),
                     *(_f(None if v is None else 1e3 * v, 3) for v in it),
                     f"{rep['elapsed_s']:.0f}"])
    return markdown_table(rows)


def source_table(rep: dict) -> str:
    methods = list(rep["summary"])
    rows = [["source", *(LABEL[m] for m in methods)]]
    for sid, res in rep["sources"].items():
        best = min((res[m]["mean_error_m"] for m in methods[:-1]
                    if res[m]["mean_error_m"] is not None), default=None)
        rows.append([sid, *((f"**{_f(res[m]['mean_error_m'])}**"
                             if res[m]["mean_error_m"] == best else
                             _f(res[m]["mean_error_m"])) for m in methods)])
    return markdown_table(rows)


def write(results: Path) -> None:
    reports = load(results)
    missing = [ds for ds in DATASETS if HEADLINE not in reports.get(ds, {})]
    if missing:
        raise SystemExit(f"no {HEADLINE} results for {missing}: run the commands in real.md")
    doc = {ds: {**by[HEADLINE], "protocols": {p: r["summary"] for p, r in by.items()}}
           for ds, by in reports.items()}
    (results / "real.json").write_text(json.dumps(doc, indent=2) + "\n")
    parts = [INTRO, "## Headline: leave-one-out calibration + estimated offset, N = 3000\n",
             "Time-averaged / final position error, mean over sources (m):\n",
             headline_table(reports), "",
             "Where each method stands against the batch fit (time-averaged error divided by "
             "batch LS's; below 1 is better than the oracle-ish reference):\n",
             ratio_table(reports), "",
             "## Honest uncertainty\n",
             "How often the truth lies inside the filter's 95 % ellipse (`coverage95`, the "
             "fraction of steps with NEES ≤ χ²₂(0.95) = 5.991; 0.95 for a consistent filter) "
             "and the mean normalised estimation error squared (`mean_nees`, 2 for a "
             "consistent filter), mean over sources:\n",
             honesty_table(reports), "",
             TEMPERING_NOTES,
             "## The three protocols (time-averaged error, m)\n", protocol_table(reports), "",
             PROTOCOL_NOTES,
             "## Time\n",
             "Median wall time of one predict + update + estimate on the steps with a reading, "
             "and the whole evaluation (this 2-core machine, `--workers 2`). The machine's "
             "speed varies by day and by hour: the Daniş and POWDER rows were taken on "
             "2026-12-22 (Kolakowski's on 2026-12-25, re-run for the change test's sign gap, "
             "on a slower hour) with the "
             "range-grown tempering cells (13 nested cell levels a reading, ~18 µs), a fast "
             "day (the default test run took 4.0 min, against 8.7–14.7 min on "
             "2026-12-19/20); earlier that day the code before them took 16 / 17 / 59 s, "
             "and on the slow day 2026-12-20 41 / 48 / 145 s. Before/after comparisons, "
             "interleaved in one session, are in docs/results/performance.md:\n",
             time_table(reports), "", TIME_NOTES]
    for ds, by in reports.items():
        rep = by[HEADLINE]
        fig = f"real/{ds}/{HEADLINE}"
        parts += [f"## {ds}\n", DATASET_NOTES[ds], "",
                  f"{rep['citation']} Licence: {rep['licence']}.", "",
                  f"Dropped readings: {rep['dropped'] or 'none'}.", "",
                  "Time-averaged error per source (m; bold: the best online method):\n",
                  source_table(rep), "",
                  f"![map]({fig}/map.png)", "",
                  f"![errors]({fig}/errors.png) ![error vs time]({fig}/error_vs_time.png)", ""]
    parts.append(CAVEATS)
    (results / "real.md").write_text("\n".join(parts) + "\n")
    print(f"written {results / 'real.json'} and {results / 'real.md'}")


INTRO = """# Real data: three public signal-strength data sets

Every filter localises every surveyed radio of three public data sets from the moving
platform's track (how the loaders, calibration and offset work:
[../radio.md](../radio.md#real-logs-calibration-and-unknown-transmit-power)). The
protocol is honest: nothing measured of the source under test is used. Its model is
calibrated on the *other* sources (leave-one-out), and its own reference power — unknown
for a hidden radio — is estimated online as an extra state (`--estimate-offset`). Two
references sit beside the filters: the position of the strongest reading so far (naive,
online), and a batch least-squares fit of the source position and its own path-loss line to
*all* its readings at once (oracle-ish: offline, self-calibrated on the test source; not a
competitor, a yardstick). Errors are the time average of `‖ŝ_k − s‖` over each run (mean over
runs, then over sources), and the last step's error.

Commands (each writes `docs/results/real/<dataset>/<protocol>/`: `results.json` and
`table.md`, and for the headline protocol `map.png`, `error_vs_time.png`, `errors.png`),
then this page:

```sh
for ds in kolakowski-ble-flat danis-ble-tracks powder-frs-walking; do
  gmfloc radio evaluate $ds --estimate-offset --workers 2 --out docs/results/real/$ds/loo-offset
  gmfloc radio evaluate $ds --filters gmf,pf --workers 2 --out docs/results/real/$ds/loo \\
      --no-figures
  gmfloc radio evaluate $ds --filters gmf,pf --protocol generic --estimate-offset \\
      --workers 2 --out docs/results/real/$ds/generic-offset --no-figures
done
python scripts/real_report.py        # real.json (keyed by data set) and this page
```

Settings: N = 3000, seed 1, the radio benchmark's filter presets (GMF `resample="ess"`,
`mean_noise=False`, `weight_cov="S"`; PGM `eps = 1`, `minPts = 4`, the paper's UT, DBSCAN's
noise points as one more component), the
prior `N(c, σ² I)` from the run's track bounding box (centre; half-diagonal as σ), the
source's random walk `0.5 m²/s` × the run's median time step, the offset's random walk 0.01
dB² per step and prior `N(0, σ_b²)` with `σ_b` the spread of the other sources' intercepts.

Every protocol of every data set gives these numbers on the code of this page's commit
(`--workers 2`; the headline protocol was re-run after the PGM change below; the other two
run GMF and PF only, whose numbers the later speed-ups leave identical to the last digit):
the recovery rule of [../radio.md](../radio.md) (a
suspicion or a change re-draws half the components with 5 % of the weight, doubling while
the firings follow one another) and DBSCAN variants that give identical labels. The PGM
filters now keep DBSCAN's noise points as one more component (`noise="component"`,
[../filters.md](../filters.md)): with the paper's rule (drop them) and `eps = 1` m, a few
dense spots of a wide cloud took the whole belief. Headline PGM-DS / PGM-DU, paper's rule →
now: coverage95 Kolakowski 0.92 / 0.88 → 1.00 / 0.97, Daniş 0.41 / 0.42 → 0.94 / 0.61,
POWDER 0.20 / 0.12 → 0.23 / 0.17 (mean NEES 1.2·10⁶ / 5.9·10¹¹ → 80 / 312); time-averaged
error Kolakowski 2.58 / 2.99 → 2.73 / 2.73 m, Daniş 6.95 / 6.81 → 5.99 / 6.55 m, POWDER
677 / 758 → 628 / 732 m (the Kolakowski figures before the change test's sign gap, next).

**The change test's sign gap.** The Kolakowski rows were re-run on 2026-12-25 after the
tempering's change test began to count successive signs at one place only 5 s apart
([../radio.md](../radio.md), "The change test"): the BLE robot's readings, correlated
over seconds while it stands, had fired the test 8 times on the 6 sources (each firing
re-draws components); now never. Headline protocol before → after: GMF 3.11 → 2.93 m,
PF 2.95 → 2.86 m, PGM-DS 2.73 → 2.80 m, PGM-DU 2.73 → 3.02 m (the PGM filters had
gained from the re-draws); `loo` GMF / PF 3.09 / 3.09 → 2.82 / 2.92 m, `generic-offset`
3.78 / 3.81 → 3.48 / 3.55 m. Daniş and POWDER never fired it: their rows are unchanged.
"""

PROTOCOL_NOTES = """- `loo`: calibrated on the other sources, no offset state — each radio's
  own power is then a bias the filter cannot see.
- `loo-offset`: the same model calibrated on the other sources' readings *after* removing
  each source's own intercept, plus the offset state.
- `generic-offset`: no calibration at all — slope −25 dB/decade (a textbook path-loss exponent
  of 2.5), `R = 36` dB², the offset *and* the slope estimated online (state `(x, y, a, b)`,
  `gmfloc.radio.calibrate.unknown_radio`; what `gmfloc radio localize --model generic`
  runs), the offset's prior centred on the first five readings' median. With the slope in
  the state (before: the offset only, centred on the first reading alone) GMF / PF went
  3.91 / 3.92 → 3.78 / 3.81 m (Kolakowski, before the change test's sign gap: now 3.48 /
  3.55 m), 6.20 / 6.31 → 6.24 / 6.25 m (Daniş), 581.73 / 586.98 → 568.67 / 552.00 m
  (POWDER).
"""

TIME_NOTES = """Loading `walking.json` (the largest file) and localising all its 25
sources with GMF at N = 3000 (`gmfloc radio evaluate powder-frs-walking --filters gmf
--estimate-offset --runs walking`) takes 22 s wall-clock here, calibration and batch fits
included (target: under a minute).
"""

DATASET_NOTES = {
    "kolakowski-ble-flat": (
        "A BLE tag on a LiDAR-SLAM robot in a furnished flat, heard by 6 anchors "
        "(distances 0.5–9 m). Test run: `test_robot` (719 rows, ≈ 4 min); the data set's "
        "`calibration` run (the robot parked at survey points for 2.7 h) is used only to "
        "calibrate — as the other anchors' data, leave-one-out."),
    "danis-ble-tracks": (
        "A BLE beacon carried along three tracks in a 20.7 m × 17.6 m area, heard by 12 "
        "fixed sensors; each sensor is a source to localise (roles swapped). All three "
        "runs are test runs."),
    "powder-frs-walking": (
        "A 462.7 MHz handheld carried on foot across the University of Utah campus, heard "
        "by ≈ 25 fixed SDR receivers (distances 15 m–1.9 km, uncalibrated relative dB per "
        "receiver); each fixed receiver is a source to localise (roles swapped), the moving "
        "bus receivers are dropped."),
}

CAVEATS = """## What the numbers say, and what to keep in mind

- **POWDER is hard for everyone**: most receivers are hundreds of metres from any walked
  point, readings carry ≈ 7 dB of scatter about a −30 dB/decade line (one reading pins the
  distance only to a factor ≈ 1.7), and the receivers' gains differ. Even the batch fit on
  all readings is off by hundreds of metres for the far receivers. The paper's ≈ 20 m
  errors were for robots driving near their sources.
- POWDER's `walking` run joins two walks 2.5 months apart (2022-04-25 and 2022-07-11) and
  its receiver sets differ; each (run, receiver) is one track. Seven sites have two
  receivers at the same position.
- Kolakowski: in both runs `rssi_4` correlates better with the distance to anchor 6 than to
  anchor 4 and vice versa, so anchors 4 and 6 may be swapped in the published
  `anchors.csv` (or it is multipath). We keep the publisher's mapping (`rssi_i` ↔ anchor
  `i`, as in its own loader).
- Errors of a few metres in a 9 m flat are not small; the strongest-reading baseline is
  strong where the platform passes close to the source (Danis sensors on its tracks).
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", default="docs/results", type=Path)
    write(ap.parse_args().results)


if __name__ == "__main__":
    main()
