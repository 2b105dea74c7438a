"""The POWDER FRS walking data set: a walking transmitter heard by fixed campus receivers."""

from __future__ import annotations

import ast
import json
import math
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from gmfloc.radio.datasets.common import (
    Dataset,
    assemble,
    clean_rss,
    count_dropped,
    folder_file,
    lonlat_to_local,
    read_text,
    register_loader,
)
from gmfloc.radio.logs import LogFormatError

__all__: list[str] = []  # registers its loader with gmfloc.radio.datasets.common


_POWDER_RUNS = ("walking", "november_walking")
_POWDER_SENTINEL = -101.0


def _powder_samples(
    path: Path,
) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray, NDArray, NDArray]:
    """One POWDER JSON file → per reading (rss, lat, lon, receiver, sample index) and per
    sample (Unix time s, transmitter lat/lon (n, 2), NaN where the sample has not exactly
    one transmitter)."""
    try:
        data = json.loads(read_text(path))
    except json.JSONDecodeError as exc:
        raise LogFormatError(f"{path}:{exc.lineno}: not valid JSON: {exc.msg}") from None
    if not isinstance(data, dict) or not data:
        raise LogFormatError(f"{path}: expected a non-empty JSON object {{timestamp: sample}}")
    keys = list(data)
    try:
        stamps = np.array(keys, dtype="datetime64[s]")
    except ValueError:
        for k in keys:  # error path only: find the culprit
            try:
                np.datetime64(k, "s")
            except ValueError:
                raise LogFormatError(
                    f"{path}: sample {k!r}: time stamp is not 'YYYY-MM-DD HH:MM:SS'"
                ) from None
        raise  # pragma: no cover
    rss: list[float] = []
    lat: list[float] = []
    lon: list[float] = []
    name: list[str] = []
    sample: list[int] = []
    tx = np.full((len(keys), 2), np.nan)
    for i, (key, s) in enumerate(data.items()):  # one iteration per sample (JSON objects)
        try:
            rx, txc = s["rx_data"], s["tx_coords"]
            if not isinstance(rx, list) or not isinstance(txc, list):
                raise TypeError("rx_data and tx_coords must be lists")
            for e in rx:
                if not (isinstance(e, list) and len(e) == 4 and isinstance(e[3], str)):
                    raise TypeError(f"rx_data entry {e!r} is not [rss_dB, lat, lon, name]")
            vals = np.array([e[:3] for e in rx], dtype=float).reshape(-1, 3)
            if len(txc) == 1:
                tx[i] = np.asarray(txc[0], dtype=float).reshape(2)
        except (KeyError, TypeError, ValueError) as exc:
            raise LogFormatError(
                f"{path}: sample {key!r}: expected {{'rx_data': [[rss_dB, lat, lon, "
                f"receiver_name], …], 'tx_coords': [[lat, lon]]}}: {exc}"
            ) from None
        if not np.all(np.isfinite(vals[:, 1:])):
            raise LogFormatError(f"{path}: sample {key!r}: receiver lat/lon must be finite")
        rss.extend(vals[:, 0])
        lat.extend(vals[:, 1])
        lon.extend(vals[:, 2])
        name.extend(e[3] for e in rx)
        sample.extend([i] * len(rx))
    return (
        np.array(rss, dtype=float),
        np.array(lat, dtype=float),
        np.array(lon, dtype=float),
        np.array(name, dtype=str),
        np.array(sample, dtype=int),
        stamps.astype("int64").astype(float),
        tx,
    )


@register_loader("powder-frs-walking")
def _load_powder(folder: Path) -> Dataset:
    """A 462.7 MHz FRS handheld carried on foot, heard by the POWDER testbed's receivers.

    POWDER testbed, University of Utah: "Wireless Device Localization Dataset",
    https://github.com/mhrafi66/wireless_localization_frs_uofu. Licence MIT.

    Runs ``walking`` (``walking.json``: two sessions, 2022-04-25 and 2022-07-11) and
    ``november_walking`` (2022-11-23). Each sample ``{"YYYY-MM-DD HH:MM:SS": {"rx_data":
    [[rss_dB, lat, lon, receiver_name], …], "tx_coords": [[lat, lon]]}}`` — the time stamp
    is naive wall-clock time, taken as UTC only to turn it into seconds. RSS is uncalibrated
    relative dB per receiver; −101 means no reading (dropped, ``"sentinel -101"``), as do
    ``-Infinity`` values (``"non-finite"``). Sources are the FIXED receivers (names not
    starting with ``bus-``: the buses move and are skipped, ``"moving receiver (bus-*)"``),
    placed by ``location_coordinates.txt`` (a Python literal); a fixed receiver missing from
    it takes its lat/lon from ``rx_data`` if constant there (``meta["position_from_rx_data"]``),
    else is dropped (``"no surveyed position"``). A track has rows only at the samples where
    its receiver took part. Lat/lon → m by :func:`lonlat_to_local` about the mean position
    of the sources (``frame``).
    """
    dropped: dict[str, int] = {}
    lpath = folder_file(folder, "location_coordinates.txt")
    try:
        surveyed = ast.literal_eval(read_text(lpath))
    except (SyntaxError, ValueError) as exc:
        line = getattr(exc, "lineno", None)
        raise LogFormatError(
            f"{lpath}{':' + str(line) if line else ''}: not a Python literal: {exc}"
        ) from None
    if not isinstance(surveyed, dict):
        raise LogFormatError(f"{lpath}: expected a dict {{receiver_name: (lat, lon) or None}}")
    for k, v in surveyed.items():
        ok = v is None or (
            isinstance(v, tuple | list)
            and len(v) == 2
            and all(isinstance(c, int | float) and math.isfinite(c) for c in v)
        )
        if not ok:
            raise LogFormatError(f"{lpath}: receiver {k!r}: expected (lat, lon) or None, got {v!r}")

    runs = []
    for run in _POWDER_RUNS:
        path = folder_file(folder, f"{run}.json")
        rss, lat, lon, name, sample, tsec, tx = _powder_samples(path)
        bus = np.char.startswith(name, "bus-")
        count_dropped(dropped, "moving receiver (bus-*)", int(bus.sum()))
        no_tx = ~np.isfinite(tx[sample, 0])
        count_dropped(dropped, "not exactly one transmitter", int((no_tx & ~bus).sum()))
        keep = ~bus & ~no_tx
        runs.append((run, rss[keep], lat[keep], lon[keep], name[keep], tsec[sample[keep]],
                     tx[sample[keep]]))

    # positions of the fixed receivers: surveyed, else constant lat/lon in rx_data
    all_name = np.concatenate([r[4] for r in runs])
    all_ll = np.concatenate([np.column_stack([r[2], r[3]]) for r in runs])
    src_ll: dict[str, tuple[float, float]] = {}
    from_rx: list[str] = []
    for n in dict.fromkeys(all_name.tolist()):  # loop over receivers
        v = surveyed.get(n)
        if v is not None:
            src_ll[n] = (float(v[0]), float(v[1]))
            continue
        ll = all_ll[all_name == n]
        if np.all(ll == ll[0]):
            src_ll[n] = (float(ll[0, 0]), float(ll[0, 1]))
            from_rx.append(n)
    names = sorted(src_ll)
    ll = np.array([src_ll[n] for n in names])
    lat0, lon0 = float(ll[:, 0].mean()), float(ll[:, 1].mean())
    sxy = lonlat_to_local(ll[:, 0], ll[:, 1], lat0, lon0)
    sources = {n: [float(x), float(y)] for n, (x, y) in zip(names, sxy, strict=True)}

    parts = []
    for run, rss, _lat, _lon, name, t, tx in runs:
        known = np.isin(name, names)
        count_dropped(dropped, "no surveyed position", int((~known).sum()))
        parts.append((
            np.full(int(known.sum()), run),
            name[known],
            t[known],
            lonlat_to_local(tx[known, 0], tx[known, 1], lat0, lon0),
            rss[known],
        ))
    run_a, src_a, t_a, xy_a, rss_a = (np.concatenate(p) for p in zip(*parts, strict=True))
    rss_a = clean_rss(rss_a, dropped, sentinel=_POWDER_SENTINEL)
    return assemble(
        name="powder-frs-walking",
        run=run_a,
        source=src_a,
        t_abs=t_a,
        xy=xy_a,
        rss=rss_a,
        sources=sources,
        dropped=dropped,
        frame={
            "projection": "transverse Mercator, WGS84 (pyproj)",
            "lat0": lat0,
            "lon0": lon0,
            "x": "east, m",
            "y": "north, m",
            "origin": "mean lat/lon of the fixed receivers",
            "time": "naive wall-clock time stamps, converted as if UTC",
        },
        citation=(
            "POWDER testbed, University of Utah, \"Wireless Device Localization Dataset\" "
            "(462.7 MHz FRS RSS), https://github.com/mhrafi66/wireless_localization_frs_uofu"
        ),
        licence="MIT",
        url="https://github.com/mhrafi66/wireless_localization_frs_uofu",
        extra={
            "source_latlon": {n: list(src_ll[n]) for n in names},
            "position_from_rx_data": from_rx,
            "units": {"snr": "relative dB (uncalibrated)", "t": "s", "xy": "m"},
        },
    )
