"""The Kolakowski BLE data set: a tag on a LiDAR-SLAM robot heard by six anchors in a flat."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gmfloc.radio.datasets.common import (
    Dataset,
    assemble,
    clean_rss,
    folder_file,
    read_csv,
    register_loader,
)
from gmfloc.radio.logs import LogFormatError

__all__: list[str] = []  # registers its loader with gmfloc.radio.datasets.common


@register_loader("kolakowski-ble-flat")
def _load_kolakowski(folder: Path) -> Dataset:
    """BLE tag on a LiDAR-SLAM robot heard by 6 anchors in a furnished flat.

    Kolakowski, M., "Automated Calibration of RSS Fingerprinting Based Systems Using a
    Mobile Robot and Machine Learning", Sensors 21, 6270 (2021),
    https://doi.org/10.3390/s21186270; data: Zenodo https://doi.org/10.5281/zenodo.5457591.
    Licence CC BY 4.0.

    Runs ``test_robot`` (``test_robot_df.csv``) and ``calibration`` (``calibration_df.csv``):
    ``ts`` (ns, Unix epoch), tag position ``x``, ``y`` (m, the SLAM map frame of
    ``layout.csv``), ``rssi_i`` (dBm, empty = no reading) as heard by the anchor with
    ``id`` i in ``anchors.csv`` (x, y, z in m) — source ``anchor<i>``. ``walls`` holds
    the flat's outline from ``layout.csv``.
    """
    dropped: dict[str, int] = {}
    apath = folder_file(folder, "anchors.csv")
    anchors, _ = read_csv(apath, ("id", "x", "y", "z"))
    ids = anchors["id"]
    if not np.all(ids == np.round(ids)) or np.unique(ids).size != ids.size:
        raise LogFormatError(f"{apath}: anchor ids must be distinct integers, got {ids.tolist()}")
    ids = ids.astype(int)
    names = [f"anchor{i}" for i in ids]
    sources = {n: [float(x), float(y)] for n, x, y in zip(names, anchors["x"], anchors["y"],
                                                          strict=True)}
    heights = {n: float(z) for n, z in zip(names, anchors["z"], strict=True)}
    rssi_cols = [f"rssi_{i}" for i in ids]
    parts = []
    for run, fname in (("test_robot", "test_robot_df.csv"), ("calibration", "calibration_df.csv")):
        path = folder_file(folder, fname)
        cols, _ = read_csv(path, ("ts", "x", "y", *rssi_cols), allow_empty=rssi_cols)
        K, S = cols["ts"].size, len(names)
        rss = np.column_stack([cols[c] for c in rssi_cols])  # (K, S)
        parts.append((
            np.full(K * S, run),
            np.repeat(names, K),
            np.tile(cols["ts"] / 1e9, S),
            np.tile(np.column_stack([cols["x"], cols["y"]]), (S, 1)),
            rss.T.reshape(-1),
        ))
    run_a, src_a, t_a, xy_a, rss_a = (np.concatenate(p) for p in zip(*parts, strict=True))
    rss_a = clean_rss(rss_a, dropped)
    lpath = folder_file(folder, "layout.csv")
    layout, _ = read_csv(lpath, ("x", "y"), allow_empty=("x", "y"))
    walls = np.column_stack([layout["x"], layout["y"]])
    return assemble(
        name="kolakowski-ble-flat",
        run=run_a,
        source=src_a,
        t_abs=t_a,
        xy=xy_a,
        rss=rss_a,
        sources=sources,
        dropped=dropped,
        frame={
            "type": "LiDAR-SLAM map frame of the flat (layout.csv), m",
            "x": "map x",
            "y": "map y",
        },
        citation=(
            'M. Kolakowski, "Automated Calibration of RSS Fingerprinting Based Systems Using '
            'a Mobile Robot and Machine Learning", Sensors, vol. 21, 6270, Sep. 2021, '
            "https://doi.org/10.3390/s21186270; data set: Zenodo, "
            "https://doi.org/10.5281/zenodo.5457591"
        ),
        licence="CC BY 4.0",
        url="https://doi.org/10.5281/zenodo.5457591",
        walls=walls,
        extra={"source_z": heights, "units": {"snr": "dBm", "t": "s", "xy": "m"}},
    )
