"""gmfloc.radio.datasets on the three real data sets (in data_root()).

Without the data these tests are skipped with the command that fetches them (``gmfloc data
fetch``); with ``GMFLOC_REQUIRE_REAL_DATA=1`` (set by CI) they fail instead, so CI cannot
pass silently without the real data (tests/conftest.py).
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import spearmanr

from gmfloc.errors import GmflocError
from gmfloc.radio import datasets
from gmfloc.radio.datasets import DATASETS, data_root, load_dataset, lonlat_to_local
from gmfloc.radio.logs import LogFormatError, read_log, write_log

ROOT = data_root()
pytestmark = pytest.mark.real_data


@pytest.fixture(scope="module")
def loaded():
    return {n: load_dataset(n) for n in DATASETS}


# expected (sources, runs, rows, readings, dropped) per data set
EXPECTED = {
    "kolakowski-ble-flat": (
        6, ["test_robot", "calibration"], (719 + 4104) * 6, 26591, {},
    ),
    "danis-ble-tracks": (
        12, ["straight_05", "rectangular_without_rotation", "zigzagging_without_rotation"],
        3465 + 1949 + 2203, 7615, {"out of range": 2},
    ),
    "powder-frs-walking": (
        29, ["walking", "november_walking"], 15029, 15014,
        {"moving receiver (bus-*)": 1891, "non-finite": 15},
    ),
}


def _distance(log):
    src = np.array([log.source_of(r) for r in log.robots()])
    idx = {r: i for i, r in enumerate(log.robots())}
    s = src[np.array([idx[r] for r in log.robot])]
    return np.linalg.norm(log.xy - s, axis=1)


@pytest.mark.parametrize("name", DATASETS)
def test_counts(loaded, name):
    ds = loaded[name]
    n_src, runs, rows, readings, dropped = EXPECTED[name]
    assert ds.name == name
    assert len(ds.sources()) == n_src
    assert ds.runs() == runs
    assert len(ds.log) == rows
    assert int(np.isfinite(ds.log.snr).sum()) == readings
    assert ds.dropped == dropped
    assert ds.log.meta["dropped"] == dropped
    assert ds.citation and ds.licence and ds.url
    pairs = ds.pairs()
    assert len(pairs) == len(set(pairs)) == len(ds.log.robots())
    assert {s for _, s in pairs} == set(ds.sources())
    for run, source in pairs:
        robot = f"{run}/{source}"
        assert ds.log.meta["assignment"][robot] == source
        assert ds.log.meta["run"][robot] == run


def test_pairs_per_data_set(loaded):
    assert len(loaded["kolakowski-ble-flat"].pairs()) == 2 * 6
    assert len(loaded["danis-ble-tracks"].pairs()) == 3 * 12
    # the receivers listening differ between the walking sessions
    assert len(loaded["powder-frs-walking"].pairs()) == 48


@pytest.mark.parametrize("name", DATASETS)
def test_tracks_time_sorted_from_zero(loaded, name):
    ds = loaded[name]
    assert ds.log.t.min() == 0.0
    assert math.isfinite(ds.frame["t0"]) and ds.frame["t0"] > 1.5e9  # Unix s, 2017 or later
    for run, source in ds.pairs():
        tr = ds.track(run, source)
        assert len(tr) > 0
        assert np.all(np.diff(tr.t) >= 0), (run, source)
        np.testing.assert_array_equal(tr.source_xy, ds.log.meta["sources"][source])


def test_positions_in_a_sensible_metric_range(loaded):
    k = loaded["kolakowski-ble-flat"]
    assert np.all((k.log.xy > 0) & (k.log.xy < 15))
    src = np.array(list(k.log.meta["sources"].values()))
    assert np.all((src >= 0) & (src < 15))
    assert k.walls is not None and k.walls.shape == (38, 2)
    np.testing.assert_allclose(np.nanmax(k.walls, axis=0), [9.07, 7.1])

    d = loaded["danis-ble-tracks"]
    lo, hi = np.zeros(2), np.array([20.7, 17.7])
    assert np.all((d.log.xy >= lo) & (d.log.xy <= hi))
    src = np.array(list(d.log.meta["sources"].values()))
    assert np.all((src >= lo) & (src <= hi))
    assert d.walls is None

    p = loaded["powder-frs-walking"]
    assert np.linalg.norm(p.log.xy, axis=1).max() < 2000.0
    src = np.array(list(p.log.meta["sources"].values()))
    assert np.linalg.norm(src, axis=1).max() < 2000.0
    np.testing.assert_allclose(src.mean(axis=0), 0.0, atol=1.0)  # origin: mean of receivers
    assert p.frame["projection"] == "transverse Mercator, WGS84 (pyproj)"
    assert 40.7 < p.frame["lat0"] < 40.8 and -111.9 < p.frame["lon0"] < -111.8


@pytest.mark.parametrize("name", DATASETS)
def test_rss_falls_with_distance_to_the_surveyed_source(loaded, name):
    """Proves roles and positions are wired right: pooled and per source."""
    log = loaded[name].log
    d = _distance(log)
    ok = np.isfinite(log.snr)
    rho = spearmanr(log.snr[ok], np.log10(np.maximum(d[ok], 0.01))).statistic
    assert rho < -0.3, rho
    src = np.array([log.meta["assignment"][r] for r in log.robot])
    for s in loaded[name].sources():
        sel = ok & (src == s)
        assert spearmanr(log.snr[sel], d[sel]).statistic < 0, s


def test_kolakowski_rssi_column_i_is_anchor_i(loaded):
    """Mapping rssi_i ↔ anchor id i (as in the publisher's loader): RSS correlates with
    the distance to its own anchor far more than with the distance to the others.

    (Indoors, multipath blurs single anchors — e.g. rssi_1 correlates with the distance to
    anchor 4 about as well as with its own — so the check is on all six together.)"""
    ds = loaded["kolakowski-ble-flat"]
    srcs = ds.sources()
    assert srcs == [f"anchor{i}" for i in range(1, 7)]
    pos = np.array([ds.log.meta["sources"][s] for s in srcs])
    for run in ds.runs():
        rho = np.empty((6, 6))  # rho[j, k]: RSS of column j vs distance to anchor k
        for j, s in enumerate(srcs):
            tr = ds.track(run, s)
            ok = np.isfinite(tr.snr)
            for k, p in enumerate(pos):
                d = np.linalg.norm(tr.xy[ok] - p, axis=1)
                rho[j, k] = spearmanr(tr.snr[ok], d).statistic
        own, other = np.diag(rho).mean(), rho[~np.eye(6, dtype=bool)].mean()
        assert own < -0.4 and other > -0.15, (run, own, other)


def test_invalid_readings_dropped_and_counted(loaded):
    d = loaded["danis-ble-tracks"]
    assert np.nanmax(d.log.snr) < 0  # the two +42 / +29 dBm rows are gone
    p = loaded["powder-frs-walking"]
    assert not np.any(np.isinf(p.log.snr))
    assert all(not s.startswith("bus-") for s in p.sources())
    for ds in loaded.values():
        snr = ds.log.snr[np.isfinite(ds.log.snr)]
        assert np.all((snr >= -150) & (snr <= 0))


def _small_powder(tmp_path: Path, sentinel_at: int = 0) -> Path:
    """A small POWDER folder (first 20 samples of each run), with a -101 injected."""
    src = ROOT / "powder-frs-walking"
    dst = tmp_path / "powder-frs-walking"
    dst.mkdir(parents=True)
    shutil.copy(src / "location_coordinates.txt", dst)
    for run in ("walking", "november_walking"):
        data = json.loads((src / f"{run}.json").read_text())
        small = dict(list(data.items())[:20])
        first = next(iter(small.values()))
        fixed = [e for e in first["rx_data"] if not e[3].startswith("bus-")]
        fixed[sentinel_at][0] = -101
        (dst / f"{run}.json").write_text(json.dumps(small))
    return dst


def test_powder_sentinel_minus_101_dropped(tmp_path):
    folder = _small_powder(tmp_path)
    ds = load_dataset("powder-frs-walking", root=folder.parent)
    assert ds.dropped["sentinel -101"] == 2  # one per run
    assert not np.any(ds.log.snr == -101)
    assert set(ds.runs()) == {"walking", "november_walking"}


@pytest.mark.parametrize("lat0", [40.7646, -33.9, 0.0])  # POWDER's campus, others
def test_lonlat_to_local_keeps_geodesic_distances_on_a_campus(lat0):
    """Pairwise distances in the local frame equal the WGS84 geodesic ones to a millimetre
    over 2 km (the equirectangular sphere erred by metres)."""
    from pyproj import Geod

    rng = np.random.default_rng(5)
    lon0 = -111.8424
    lat = lat0 + rng.uniform(-0.009, 0.009, 40)  # ± 1 km
    lon = lon0 + rng.uniform(-0.012, 0.012, 40)
    xy = lonlat_to_local(lat, lon, lat0, lon0)
    i, j = np.triu_indices(40, 1)
    _, _, geodesic = Geod(ellps="WGS84").inv(lon[i], lat[i], lon[j], lat[j])
    euclid = np.hypot(*(xy[i] - xy[j]).T)
    assert np.max(np.abs(euclid - geodesic)) < 1e-3
    north = lonlat_to_local([lat0 + 0.01], [lon0], lat0, lon0)[0]
    assert abs(north[0]) < 1e-6 and north[1] > 1100  # north is +y
    east = lonlat_to_local([lat0], [lon0 + 0.01], lat0, lon0)[0]
    assert east[0] > 800 and abs(east[1]) < 0.1  # east is +x (a parallel curves: cm)


def test_lonlat_to_local_shapes():
    np.testing.assert_allclose(lonlat_to_local(40.0, -111.0, 40.0, -111.0), [[0.0, 0.0]],
                               atol=1e-9)
    assert lonlat_to_local([1.0, 2.0], [3.0, 4.0], 0, 0).shape == (2, 2)
    with pytest.raises(GmflocError, match="differ in shape"):
        lonlat_to_local([1.0, 2.0], [3.0], 0, 0)


def test_round_trip_through_the_csv_log(loaded, tmp_path):
    ds = loaded["danis-ble-tracks"]
    path, _ = write_log(tmp_path / "danis.csv", ds.log)
    back = read_log(path)
    assert back.robots() == ds.log.robots()
    np.testing.assert_allclose(back.xy, ds.log.xy)
    np.testing.assert_allclose(back.snr, ds.log.snr)
    assert back.meta["sources"] == ds.log.meta["sources"]


def test_unknown_name_and_track():
    with pytest.raises(GmflocError, match=r"unknown data set 'nope'.*kolakowski-ble-flat"):
        load_dataset("nope")
    ds = load_dataset("danis-ble-tracks")
    with pytest.raises(GmflocError, match="no track for run 'straight_05' and source 'x'"):
        ds.track("straight_05", "x")


def test_data_root_from_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv(datasets.ENV_VAR, str(tmp_path))
    assert data_root() == tmp_path
    with pytest.raises(LogFormatError, match="data set folder not found"):
        load_dataset("kolakowski-ble-flat")
    monkeypatch.delenv(datasets.ENV_VAR)
    assert data_root() == ROOT


# --------------------------------------------------------------------------- bad input


def _copy(tmp_path: Path, name: str) -> Path:
    dst = tmp_path / name
    shutil.copytree(ROOT / name, dst)
    for f in dst.iterdir():
        f.chmod(0o644)
    return dst


def _edit_line(path: Path, lineno: int, fn) -> None:
    lines = path.read_text().splitlines()
    lines[lineno - 1] = fn(lines[lineno - 1])
    path.write_text("\n".join(lines) + "\n")


def _set_field(line: str, i: int, value: str) -> str:
    fields = line.split(",")
    fields[i] = value
    return ",".join(fields)


def test_kolakowski_truncated_row(tmp_path):
    d = _copy(tmp_path, "kolakowski-ble-flat")
    f = d / "test_robot_df.csv"
    f.write_text(f.read_text()[:5000])  # cut inside a row
    with pytest.raises(LogFormatError, match=r"test_robot_df\.csv:\d+: expected 11 .*truncated"):
        load_dataset("kolakowski-ble-flat", root=tmp_path)


def test_kolakowski_missing_column(tmp_path):
    d = _copy(tmp_path, "kolakowski-ble-flat")
    f = d / "calibration_df.csv"
    _edit_line(f, 1, lambda s: s.replace("rssi_4", "rssi_x"))
    with pytest.raises(LogFormatError, match=r"calibration_df\.csv:1: missing column\(s\) rssi_4"):
        load_dataset("kolakowski-ble-flat", root=tmp_path)


def test_kolakowski_non_numeric_field(tmp_path):
    d = _copy(tmp_path, "kolakowski-ble-flat")
    _edit_line(d / "test_robot_df.csv", 7, lambda s: _set_field(s, 1, "abc"))
    with pytest.raises(LogFormatError, match=r"test_robot_df\.csv:7: ts is not a number: 'abc"):
        load_dataset("kolakowski-ble-flat", root=tmp_path)


def test_kolakowski_empty_position_and_missing_file(tmp_path):
    d = _copy(tmp_path, "kolakowski-ble-flat")
    _edit_line(d / "anchors.csv", 3, lambda s: "2,,6.75,2.62")
    with pytest.raises(LogFormatError, match=r"anchors\.csv:3: x is empty"):
        load_dataset("kolakowski-ble-flat", root=tmp_path)
    (d / "anchors.csv").unlink()
    with pytest.raises(LogFormatError, match=r"anchors\.csv: file not found"):
        load_dataset("kolakowski-ble-flat", root=tmp_path)


def test_danis_bad_rows(tmp_path):
    d = _copy(tmp_path, "danis-ble-tracks")
    f = d / "straight_05_all_sensors.mbd"
    _edit_line(f, 10, lambda s: ",".join(s.split(",")[:5]))
    with pytest.raises(LogFormatError, match=r"straight_05_all_sensors\.mbd:10: expected 16"):
        load_dataset("danis-ble-tracks", root=tmp_path)
    shutil.copy(ROOT / "danis-ble-tracks" / f.name, f)
    f.chmod(0o644)
    _edit_line(f, 12, lambda s: s.replace(",-7", ",minus7", 1))
    with pytest.raises(LogFormatError, match=r"mbd:12: rssi is not a number: 'minus7"):
        load_dataset("danis-ble-tracks", root=tmp_path)


def test_danis_bad_sensor_file(tmp_path):
    d = _copy(tmp_path, "danis-ble-tracks")
    dev = d / "tetam.dev"
    dev.write_text(dev.read_text().replace("Dongles:{", "Dongles:{{", 1))
    with pytest.raises(LogFormatError, match=r"tetam\.dev:1: Dongles: not valid JSON"):
        load_dataset("danis-ble-tracks", root=tmp_path)
    dev.write_text("Beacons:{}\n")
    with pytest.raises(LogFormatError, match=r"tetam\.dev: no line starting with 'Dongles:'"):
        load_dataset("danis-ble-tracks", root=tmp_path)


def test_powder_bad_files(tmp_path):
    folder = _small_powder(tmp_path)
    walking = folder / "walking.json"
    text = walking.read_text()
    walking.write_text(text[: len(text) // 2])  # truncated
    with pytest.raises(LogFormatError, match=r"walking\.json:1: not valid JSON"):
        load_dataset("powder-frs-walking", root=tmp_path)
    data = json.loads(text)
    key = next(iter(data))
    data[key]["rx_data"][2] = [-70.0, 40.7, "west"]
    walking.write_text(json.dumps(data))
    with pytest.raises(LogFormatError, match=rf"walking\.json: sample '{key}': expected"):
        load_dataset("powder-frs-walking", root=tmp_path)
    data = json.loads(text)
    data["25/04/2022 14:12"] = data.pop(key)
    walking.write_text(json.dumps(data))
    with pytest.raises(LogFormatError, match=r"sample '25/04/2022 14:12': time stamp"):
        load_dataset("powder-frs-walking", root=tmp_path)
    walking.write_text(text)
    (folder / "location_coordinates.txt").write_text("{'a': (1, 2),")
    with pytest.raises(LogFormatError, match=r"location_coordinates\.txt.*not a Python literal"):
        load_dataset("powder-frs-walking", root=tmp_path)


def test_every_track_that_hears_a_source_is_attached_to_it(loaded):
    for name, ds in loaded.items():
        for sid in ds.sources():
            tracks = ds.tracks_of(sid)
            runs = [run for run, s in ds.pairs() if s == sid]
            assert [t.robot for t in tracks] == [f"{r}/{sid}" for r in runs], name
            assert all(np.array_equal(t.source_xy, tracks[0].source_xy) for t in tracks)
    assert {len(loaded["danis-ble-tracks"].tracks_of(s))
            for s in loaded["danis-ble-tracks"].sources()} == {3}
