"""Figures of the evaluation on real data sets: three PNGs written, input checked.

Uses the Danis BLE data set (skipped without it, required where GMFLOC_REQUIRE_REAL_DATA=1, as
tests/radio/test_datasets.py) with two
sources and two small filters, so that it stays fast.
"""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.image import imread

from gmfloc.errors import GmflocError
from gmfloc.radio.datasets import load_dataset
from gmfloc.studies import real_plots as rpl
from gmfloc.studies.real import evaluate_dataset

pytestmark = pytest.mark.real_data

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def danis():
    ds = load_dataset("danis-ble-tracks")
    report = evaluate_dataset(ds, ["gmf", "pf"], 100, sources=["sensor10", "sensor20"],
                              keep_tracks=True)
    return report, ds


def assert_png(path, min_px: int = 300):
    assert path.is_file() and path.stat().st_size > 0
    assert path.read_bytes()[:8] == PNG
    img = imread(path)
    assert img.ndim == 3 and img.shape[0] > min_px and img.shape[1] > min_px
    assert np.ptp(img[..., :3]) > 0.5  # something drawn, not a blank canvas


def test_plot_dataset_writes_three_pngs(danis, tmp_path):
    report, ds = danis
    out = tmp_path / "figs" / "danis"
    paths = rpl.plot_dataset(report, ds, out)
    assert [p.name for p in paths] == list(rpl.FIGURES)
    for p in paths:
        assert p.parent == out
        assert_png(p)
    assert sorted(f.name for f in out.iterdir()) == sorted(rpl.FIGURES)  # no temp files left


def test_each_figure_alone_and_time_axis(danis, tmp_path):
    report, _ds = danis
    assert_png(rpl.plot_map(report, None, tmp_path / "map_no_dataset.png"))
    assert_png(rpl.plot_error_vs_time(report, tmp_path / "t.png", axis="time"))
    assert_png(rpl.plot_summary_bars(report, tmp_path / "bars.png"))
    with pytest.raises(GmflocError, match="axis"):
        rpl.plot_error_vs_time(report, tmp_path / "bad.png", axis="hours")


def test_map_draws_every_method_and_source(danis):
    report, ds = danis
    fig = rpl._draw_map(report, ds)
    labels = [t.get_text() for t in fig.axes[1].get_legend().get_texts()]
    for m in ("gmf", "pf", "baseline-strongest", "batch-ls"):
        assert any(lab.startswith(f"{m} final estimate") for lab in labels)
    texts = {t.get_text() for t in fig.axes[0].texts}
    assert set(ds.sources()) <= {part for t in texts for part in t.split(" / ")}


def test_missing_tracks_is_a_clear_error(danis, tmp_path):
    report, ds = danis
    bare = {k: v for k, v in report.items() if k != "tracks"}
    for call in (lambda: rpl.plot_dataset(bare, ds, tmp_path / "x"),
                 lambda: rpl.plot_map(bare, ds, tmp_path / "m.png"),
                 lambda: rpl.plot_error_vs_time(bare, tmp_path / "e.png"),
                 lambda: rpl.plot_summary_bars(bare, tmp_path / "b.png")):
        with pytest.raises(GmflocError, match="keep_tracks=True"):
            call()
    assert not (tmp_path / "x").exists()
    with pytest.raises(GmflocError, match="report"):
        rpl.plot_map([1, 2], ds, tmp_path / "m.png")
