"""The radio study's figures on a two-run study: the error-over-time figure counts the
tracks it averages in its legend and draws their 25–75 % band."""

from __future__ import annotations

import numpy as np
from matplotlib.collections import PolyCollection

from gmfloc.radio import plots as rp
from gmfloc.studies import radio_report
from gmfloc.studies.radio import format_table, run_radio_bench


def test_two_run_study_error_figure_has_the_run_counts_and_the_band(tmp_path, monkeypatch):
    report, captures = run_radio_bench(["nlos"], ["gmf", "pf"], n_particles=60, n_runs=2,
                                       seed=3, workers=1, progress=False)
    drawn = []

    def capture(errors, path, **kw):
        drawn.append((rp.draw_error_vs_time(errors, **kw), errors, kw))
        return path

    monkeypatch.setattr(radio_report.rp, "plot_error_vs_time", capture)
    monkeypatch.setattr(radio_report.rp, "plot_belief_snapshots", lambda *a, **k: a[1])
    monkeypatch.setattr(radio_report.rp, "animate_belief", lambda *a, **k: a[1])
    radio_report.write_report(tmp_path, report, captures, format_table(report), "gmfloc t")
    ((fig, errors, kw),) = drawn
    n_tracks = len(report["scenarios"]["nlos"]["pairs"])
    assert n_tracks == 4  # 2 runs × 2 robots
    assert "2 runs × 2 robots = 4 tracks" in kw["title"]
    (ax,) = fig.axes
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert len(legend) == 2 and all(text.endswith("4 tracks)") for text in legend), legend
    for name in ("gmf", "pf"):
        E = np.asarray(errors[name], dtype=float)
        assert E.shape[0] == 4
        np.testing.assert_allclose(  # the mean line is the mean of the tracks
            np.nanmean(E, axis=0),
            report["scenarios"]["nlos"]["detail"][name]["error_mean_k"], rtol=1e-12)
    bands = [c for c in ax.collections if isinstance(c, PolyCollection)]
    assert len(bands) == 2
    for band, name in zip(bands, ("gmf", "pf"), strict=True):  # the tracks' 25–75 % band
        lo, hi = np.nanpercentile(np.asarray(errors[name], dtype=float), [25, 75], axis=0)
        assert np.nanmax(hi - lo) > 0.1  # the four tracks differ: a band of some width
        ys = band.get_paths()[0].vertices[:, 1]
        assert np.nanmin(ys) == np.nanmin(lo) and np.nanmax(ys) == np.nanmax(hi)


def test_the_simulated_study_keeps_the_papers_pgm_and_the_caller_can_override_it():
    """The los/nlos study is the paper's experiment: PGM drops DBSCAN's noise points (the
    paper's rule) although the radio presets for logs keep them; an explicit option wins."""
    from gmfloc.radio.localize import DEFAULT_OPTIONS

    assert DEFAULT_OPTIONS["pgm-ds"]["noise"] == "component"
    report, _ = run_radio_bench(["los"], ["pgm-ds", "gmf"], n_particles=40, n_runs=1,
                                seed=2, workers=1, progress=False)
    opts = report["config"]["options"]
    assert opts["pgm-ds"]["noise"] == "drop" and "noise" not in opts["gmf"]
    assert opts["pgm-ds"]["eps"] == 1.0  # the rest of the preset is kept
    report, _ = run_radio_bench(["los"], ["pgm-ds"], n_particles=40, n_runs=1, seed=2,
                                workers=1, progress=False,
                                options={"pgm-ds": {"noise": "component"}})
    assert report["config"]["options"]["pgm-ds"]["noise"] == "component"
