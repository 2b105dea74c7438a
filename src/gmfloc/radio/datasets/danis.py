"""The Daniş BLE data set: a moving receiver, twelve beacons, three AR-annotated tracks."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from gmfloc.radio.datasets.common import (
    Dataset,
    assemble,
    clean_rss,
    count_dropped,
    folder_file,
    parse_floats,
    read_rows,
    read_text,
    register_loader,
)
from gmfloc.radio.logs import LogFormatError

__all__: list[str] = []  # registers its loader with gmfloc.radio.datasets.common


_DANIS_RUNS = ("straight_05", "rectangular_without_rotation", "zigzagging_without_rotation")


def _tetam_section(path: Path, text: str, key: str, required: bool) -> dict[str, Any]:
    """The JSON object after ``key:`` on its own line of ``tetam.dev``."""
    for lineno, line in enumerate(text.splitlines(), start=1):
        if line.strip().startswith(key + ":"):
            body = line.split(":", 1)[1]
            try:
                obj = json.loads(body)
            except json.JSONDecodeError as exc:
                raise LogFormatError(f"{path}:{lineno}: {key}: not valid JSON: {exc}") from None
            if not isinstance(obj, dict):
                raise LogFormatError(f"{path}:{lineno}: {key}: expected a JSON object")
            return obj
    if required:
        raise LogFormatError(f"{path}: no line starting with {key + ':'!r}")
    return {}


@register_loader("danis-ble-tracks")
def _load_danis(folder: Path) -> Dataset:
    """A BLE beacon carried along tracks, heard by 12 fixed sensors (Raspberry Pi dongles).

    F. S. Daniş, A. T. Cemgil and C. Ersoy, "Adaptive Sequential Monte Carlo Filter for
    Indoor Positioning and Tracking With Bluetooth Low Energy Beacons", IEEE Access 9,
    37022-37038 (2021), https://doi.org/10.1109/ACCESS.2021.3062818 (the data set's README
    asks to cite this or Daniş et al., "An Indoor Localization Dataset and Data Collection
    Framework with High Precision Position Annotation", Pervasive and Mobile Computing);
    data: https://github.com/philotuxo/Position-Annotated-BLE-RSSI-Dataset. Licence CC0 1.0.

    Runs: ``straight_05``, ``rectangular_without_rotation``, ``zigzagging_without_rotation``
    (``<run>_all_sensors.mbd``, rows ``unix_time (s), sensor_mac, beacon_mac, rssi (dBm),
    x, y, z (m, beacon position from the AR annotation), r11 … r33``). Sources are the
    sensors of ``tetam.dev`` (``Dongles: {mac: [[x, y, z], colour, name]}``), named by
    their ``name`` (``sensor10`` …); ``meta["source_mac"]`` maps names to MACs. The files
    hold a single beacon (``beacon1``); were there several, each beacon's rows would form a
    run of their own, ``<run>~<beacon name>``. Rows from a sensor not in ``tetam.dev`` are
    dropped (``"unknown sensor"``).
    """
    dropped: dict[str, int] = {}
    dev = folder_file(folder, "tetam.dev")
    text = read_text(dev)
    dongles = _tetam_section(dev, text, "Dongles", required=True)
    beacons = _tetam_section(dev, text, "Beacons", required=False)
    sources: dict[str, list[float]] = {}
    heights: dict[str, float] = {}
    name_of: dict[str, str] = {}
    for mac, entry in dongles.items():
        try:
            (x, y, z), _colour, name = entry
            x, y, z = float(x), float(y), float(z)
            ok = isinstance(name, str) and all(map(math.isfinite, (x, y, z)))
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise LogFormatError(
                f"{dev}: Dongles: sensor {mac!r}: expected [[x, y, z], colour, name], got {entry!r}"
            )
        if name in sources:
            raise LogFormatError(f"{dev}: Dongles: sensor name {name!r} used twice")
        name_of[mac.lower()] = name
        sources[name] = [x, y]
        heights[name] = z
    beacon_name = {
        mac.lower(): (e[2] if isinstance(e, list) and len(e) == 3 else mac)
        for mac, e in beacons.items()
    }
    frame: dict[str, Any] = {
        "type": "local room frame of the AR annotation system (tetam.par), m",
    }
    par = folder / "tetam.par"
    if par.is_file():
        try:
            frame["tetam.par"] = json.loads(read_text(par))
        except json.JSONDecodeError as exc:
            raise LogFormatError(f"{par}: not valid JSON: {exc}") from None

    macs = np.array(list(name_of), dtype=str)
    mac_names = np.array(list(name_of.values()), dtype=str)
    order_m = np.argsort(macs)
    parts = []
    beacons_seen: dict[str, list[str]] = {}
    for run in _DANIS_RUNS:
        path = folder_file(folder, f"{run}_all_sensors.mbd")
        _, cells, lines = read_rows(path, header=False)
        if cells.shape[1] != 16:
            raise LogFormatError(
                f"{path}:{lines[0]}: expected 16 fields (unix_time, sensor_mac, beacon_mac, "
                f"rssi, x, y, z, r11 … r33), got {cells.shape[1]}"
            )
        num = parse_floats(path, cells[:, [0, 3, 4, 5]], ("unix_time", "rssi", "x", "y"), lines)
        sensor = np.char.lower(np.char.strip(cells[:, 1]))
        beacon = np.char.lower(np.char.strip(cells[:, 2]))
        pos = np.searchsorted(macs[order_m], sensor).clip(0, macs.size - 1)
        known = macs[order_m][pos] == sensor
        count_dropped(dropped, "unknown sensor", int((~known).sum()))
        ubeacons = list(dict.fromkeys(beacon[known].tolist()))
        beacons_seen[run] = [beacon_name.get(b, b) for b in ubeacons]
        run_col = np.full(sensor.shape, run, dtype=object)
        if len(ubeacons) > 1:
            for b in ubeacons:
                run_col[beacon == b] = f"{run}~{beacon_name.get(b, b)}"
        parts.append((
            run_col[known].astype(str),
            mac_names[order_m][pos][known],
            num[known, 0],
            num[known][:, 2:4],
            num[known, 1],
        ))
    run_a, src_a, t_a, xy_a, rss_a = (np.concatenate(p) for p in zip(*parts, strict=True))
    rss_a = clean_rss(rss_a, dropped)
    return assemble(
        name="danis-ble-tracks",
        run=run_a,
        source=src_a,
        t_abs=t_a,
        xy=xy_a,
        rss=rss_a,
        sources=sources,
        dropped=dropped,
        frame=frame,
        citation=(
            "F. S. Daniş, A. T. Cemgil and C. Ersoy, \"Adaptive Sequential Monte Carlo Filter "
            "for Indoor Positioning and Tracking With Bluetooth Low Energy Beacons\", IEEE "
            "Access, vol. 9, pp. 37022-37038, 2021, https://doi.org/10.1109/ACCESS.2021.3062818; "
            "data set: Position Annotated BLE RSSI Dataset for Indoor Localization, "
            "https://github.com/philotuxo/Position-Annotated-BLE-RSSI-Dataset"
        ),
        licence="CC0 1.0",
        url="https://github.com/philotuxo/Position-Annotated-BLE-RSSI-Dataset",
        extra={
            "source_z": heights,
            "source_mac": {n: m for m, n in name_of.items()},
            "beacons": beacons_seen,
            "units": {"snr": "dBm", "t": "s", "xy": "m"},
        },
    )
