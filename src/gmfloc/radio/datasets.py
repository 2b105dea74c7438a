"""Real signal-strength data sets as :class:`~gmfloc.radio.logs.RadioLog` s.

Three public data sets of *measured* signal strength with surveyed radio positions, turned
into the one generic form every gmfloc tool reads (:mod:`gmfloc.radio.logs`)::

    from gmfloc.radio.datasets import DATASETS, load_dataset

    ds = load_dataset("kolakowski-ble-flat")      # reads ../shared/data/real by default
    ds.runs(), ds.sources()                       # ['test_robot', 'calibration'], ['anchor1', …]
    tr = ds.track("test_robot", "anchor3")        # a Track: t (s), xy (m), snr (dBm)
    ds.log                                        # the whole data set as one RadioLog

**One robot per (run, source).** Every "robot" id is ``"<run>/<source>"``: the path of the
moving platform during one run, with the readings of one radio at a fixed, surveyed position;
``log.meta["assignment"][robot]`` is that source and ``log.meta["sources"][source]`` its
position ``[x, y]`` (m). Two of the data sets have a moving *transmitter* heard by fixed
*receivers*; path loss is reciprocal, so each fixed receiver is a source to localise and the
transmitter's track is the robot path. (In the Kolakowski set the tag on the robot is heard by
six anchors — the same arrangement.)

Per track, rows are sorted by time; ``t`` is in seconds from the data set's first time stamp
(``ds.frame["t0"]``, Unix s), ``xy`` is the moving platform's position (m, the data set's
local frame, see ``ds.frame``) and ``snr`` the received signal strength (dBm, or uncalibrated
relative dB for POWDER) with NaN where there is no reading. Invalid readings — a sentinel, a
non-finite value or one outside :data:`RSS_RANGE` — are never used: they become NaN and are
counted by reason in ``ds.dropped``.

=======================  =======  ==========================  =========================
name                     sources  runs                        frame (m)
=======================  =======  ==========================  =========================
``kolakowski-ble-flat``  6        test_robot, calibration     LiDAR-SLAM map of a flat
``danis-ble-tracks``     12       three tracks                AR-annotated room
``powder-frs-walking``   29       walking, november_walking   equirectangular, campus
=======================  =======  ==========================  =========================

The folder holding the data (one sub-folder per data set, files unchanged from their
publishers) is :func:`data_root`: the environment variable ``GMFLOC_REAL_DATA`` or
``<repository>/../shared/data/real``. A missing folder, a missing column or a truncated or
malformed file is a :class:`~gmfloc.radio.logs.LogFormatError` naming the file, the line and the
problem. Cite each data set as given by :attr:`Dataset.citation` wherever results on it are
shown, and keep its licence (:attr:`Dataset.licence`).
"""

from __future__ import annotations

import ast
import json
import math
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gmfloc.errors import GmflocError
from gmfloc.radio.logs import LogFormatError, RadioLog, Track

__all__ = [
    "DATASETS",
    "EARTH_RADIUS_M",
    "ENV_VAR",
    "RSS_RANGE",
    "Dataset",
    "data_root",
    "load_dataset",
    "lonlat_to_local",
]

#: environment variable naming the folder with the data sets
ENV_VAR = "GMFLOC_REAL_DATA"
#: mean Earth radius (IUGG), m
EARTH_RADIUS_M = 6371008.8
#: plausible received signal strength (dBm or dB), inclusive; anything else is dropped
RSS_RANGE = (-150.0, 0.0)


# --------------------------------------------------------------------------- public API


@dataclass(frozen=True, eq=False)
class Dataset:
    """One loaded data set.

    ``log`` holds every (run, source) track (robot id ``"<run>/<source>"``);
    ``citation``, ``licence`` and ``url`` (DOI or repository) say whom to credit;
    ``dropped`` counts the readings dropped by reason (e.g. ``{"sentinel -101": 12}``);
    ``walls`` is the floor plan as polylines ``(M, 2)`` m with NaN rows between
    polylines (Kolakowski only, else ``None``); ``frame`` says how the local metric
    frame was built and holds ``t0``, the Unix time (s) that ``t = 0`` stands for.
    """

    name: str
    log: RadioLog
    citation: str
    licence: str
    url: str
    dropped: dict[str, int] = field(default_factory=dict)
    walls: NDArray | None = None
    frame: dict[str, Any] = field(default_factory=dict)

    def sources(self) -> list[str]:
        """Source ids (fixed radios at surveyed positions), in the data set's order."""
        return list(self.log.meta["sources"])

    def runs(self) -> list[str]:
        """Run ids in order of first appearance."""
        return list(dict.fromkeys(run for run, _ in self.pairs()))

    def pairs(self) -> list[tuple[str, str]]:
        """Every (run, source) with a track, in the log's order."""
        run_of, source_of = self.log.meta["run"], self.log.meta["assignment"]
        return [(run_of[r], source_of[r]) for r in self.log.robots()]

    def track(self, run: str, source: str) -> Track:
        """The track of ``source`` heard during ``run`` (a :class:`~gmfloc.radio.logs.Track`)."""
        robot = robot_id(run, source)
        if robot not in self.log.meta["run"]:
            raise GmflocError(
                f"track: {self.name} has no track for run {run!r} and source {source!r}; "
                f"runs: {self.runs()}, sources: {self.sources()}"
            )
        return self.log.track(robot)


def robot_id(run: str, source: str) -> str:
    """The robot id of one (run, source) pair: ``"<run>/<source>"``."""
    return f"{run}/{source}"


def data_root() -> Path:
    """The folder holding the data sets.

    ``$GMFLOC_REAL_DATA`` when set, else ``<repository root>/../shared/data/real`` (the
    repository root is the nearest parent of this file with a ``pyproject.toml``), else
    ``<current directory>/../shared/data/real``.
    """
    env = os.environ.get(ENV_VAR, "").strip()
    if env:
        return Path(env).expanduser()
    fallback = Path.cwd().parent / "shared" / "data" / "real"
    for parent in Path(__file__).resolve().parents:
        if (parent / "pyproject.toml").is_file():
            found = parent.parent / "shared" / "data" / "real"
            return found if found.is_dir() or not fallback.is_dir() else fallback
    return fallback


def load_dataset(name: str, root: str | os.PathLike | None = None) -> Dataset:
    """Load the data set ``name`` (one of :data:`DATASETS`) from ``root`` (default
    :func:`data_root`). Raises :class:`GmflocError` for an unknown name and
    :class:`LogFormatError` for a missing or malformed file."""
    loader = _LOADERS.get(name)
    if loader is None:
        raise GmflocError(f"load_dataset: unknown data set {name!r}; expected one of {DATASETS}")
    base = Path(root) if root is not None else data_root()
    folder = base / name
    if not folder.is_dir():
        raise LogFormatError(
            f"{folder}: data set folder not found (set {ENV_VAR} to the folder holding "
            f"{', '.join(DATASETS)})"
        )
    return loader(folder)


def lonlat_to_local(lat: Any, lon: Any, lat0: float, lon0: float) -> NDArray:
    """Latitude/longitude (degrees) → local metric coordinates ``(N, 2)`` m, east and north.

    Equirectangular projection about the origin ``(lat0, lon0)``::

        x = R · (λ − λ0) · cos φ0,    y = R · (φ − φ0),

    with φ, λ the latitude and longitude in radians (λ − λ0 wrapped to [−π, π)) and
    R = :data:`EARTH_RADIUS_M` = 6 371 008.8 m. Over a few kilometres the error against a
    conformal projection is far below a metre (0.001° of latitude is 111.19 m).
    """
    phi = np.radians(np.asarray(lat, dtype=float).reshape(-1))
    lam = np.radians(np.asarray(lon, dtype=float).reshape(-1))
    if phi.shape != lam.shape:
        raise GmflocError(f"lonlat_to_local: lat {phi.shape} and lon {lam.shape} differ in shape")
    dlam = (lam - math.radians(lon0) + math.pi) % (2 * math.pi) - math.pi
    x = EARTH_RADIUS_M * dlam * math.cos(math.radians(lat0))
    y = EARTH_RADIUS_M * (phi - math.radians(lat0))
    return np.column_stack([x, y])


# --------------------------------------------------------------------------- registry

_LOADERS: dict[str, Callable[[Path], Dataset]] = {}


def _register(name: str) -> Callable[[Callable[[Path], Dataset]], Callable[[Path], Dataset]]:
    def deco(fn: Callable[[Path], Dataset]) -> Callable[[Path], Dataset]:
        _LOADERS[name] = fn
        return fn

    return deco


# --------------------------------------------------------------------------- file reading


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise LogFormatError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise LogFormatError(f"{path}: cannot read: {exc}") from None


def _read_rows(path: Path, *, header: bool) -> tuple[list[str], NDArray, NDArray]:
    """A comma-separated file (no quoting) → (header, cells (N, C) str, line numbers (N,)).

    Blank lines are skipped; every row must have as many fields as the first one (or the
    header)."""
    lines = _read_text(path).splitlines()
    head: list[str] = []
    start = 0
    if header:
        if not lines or not lines[0].strip():
            raise LogFormatError(f"{path}: empty file (expected a header line)")
        head = [c.strip() for c in lines[0].split(",")]
        start = 1
    numbers = [i + 1 for i in range(start, len(lines)) if lines[i].strip()]
    rows = [lines[i - 1].split(",") for i in numbers]
    if not rows:
        raise LogFormatError(f"{path}: no data rows")
    width = len(head) if header else len(rows[0])
    lengths = np.fromiter(map(len, rows), dtype=int, count=len(rows))
    bad = np.flatnonzero(lengths != width)
    if bad.size:
        i = int(bad[0])
        raise LogFormatError(
            f"{path}:{numbers[i]}: expected {width} comma-separated fields, got {lengths[i]}"
            + (" (truncated row?)" if lengths[i] < width else "")
        )
    return head, np.array(rows, dtype=str), np.array(numbers)


def _floats(
    path: Path, cells: NDArray, names: Iterable[str], lines: NDArray, *, allow_empty: bool = False
) -> NDArray:
    """Cells (N, k) → floats (N, k). An empty cell is NaN when ``allow_empty``; otherwise
    an empty, non-numeric or (unless ``allow_empty``) non-finite cell is a LogFormatError."""
    names = list(names)
    text = np.char.strip(cells)
    if allow_empty:
        text = np.where(text == "", "nan", text)
    try:
        out = text.astype(float)
    except ValueError:
        for (i, j), s in np.ndenumerate(text):  # error path only: find the culprit
            try:
                float(s)
            except ValueError:
                what = "is empty" if s == "" else f"is not a number: {str(s)!r}"
                raise LogFormatError(f"{path}:{lines[i]}: {names[j]} {what}") from None
        raise  # pragma: no cover - astype and float agree
    if not allow_empty:
        bad = np.argwhere(~np.isfinite(out))
        if bad.size:
            i, j = bad[0]
            raise LogFormatError(
                f"{path}:{lines[i]}: {names[j]} must be finite, got {str(text[i, j])!r}"
            )
    return out


def _read_csv(
    path: Path, columns: Iterable[str], *, allow_empty: Iterable[str] = ()
) -> tuple[dict[str, NDArray], NDArray]:
    """Named float columns of a CSV file with a header, and the line number of each row."""
    head, cells, lines = _read_rows(path, header=True)
    columns, allow_empty = list(columns), set(allow_empty)
    missing = [c for c in columns if c not in head]
    if missing:
        raise LogFormatError(
            f"{path}:1: missing column(s) {', '.join(missing)}; the header has {', '.join(head)}"
        )
    out = {}
    for c in columns:
        j = head.index(c)
        out[c] = _floats(path, cells[:, [j]], [c], lines, allow_empty=c in allow_empty)[:, 0]
    return out, lines


def _folder_file(folder: Path, name: str) -> Path:
    path = folder / name
    if not path.is_file():
        raise LogFormatError(f"{path}: file not found")
    return path


# --------------------------------------------------------------------------- assembly


def _clean_rss(rss: NDArray, dropped: dict[str, int], sentinel: float | None = None) -> NDArray:
    """Replace invalid readings by NaN, counting them in ``dropped`` by reason.

    NaN stays NaN (no reading). A ``sentinel`` value, ±inf and finite values outside
    :data:`RSS_RANGE` are dropped."""
    rss = np.array(rss, dtype=float)
    lo, hi = RSS_RANGE
    reasons = []
    if sentinel is not None:
        reasons.append((f"sentinel {sentinel:g}", rss == sentinel))
    reasons.append(("non-finite", np.isinf(rss)))
    finite = np.isfinite(rss)
    reasons.append(("out of range", finite & ((rss < lo) | (rss > hi)) & (rss != sentinel)))
    for reason, sel in reasons:
        n = int(sel.sum())
        if n:
            dropped[reason] = dropped.get(reason, 0) + n
            rss[sel] = np.nan
    return rss


def _count(dropped: dict[str, int], reason: str, n: int) -> None:
    if n:
        dropped[reason] = dropped.get(reason, 0) + int(n)


def _assemble(
    *,
    name: str,
    run: NDArray,
    source: NDArray,
    t_abs: NDArray,
    xy: NDArray,
    rss: NDArray,
    sources: dict[str, list[float]],
    dropped: dict[str, int],
    frame: dict[str, Any],
    citation: str,
    licence: str,
    url: str,
    walls: NDArray | None = None,
    extra: dict[str, Any] | None = None,
) -> Dataset:
    """Rows (one per reading attempt) → a :class:`Dataset`: sorted by run (in order of
    first appearance) then time, ``t`` relative to the earliest time stamp."""
    run = np.asarray(run, dtype=str)
    source = np.asarray(source, dtype=str)
    t_abs = np.asarray(t_abs, dtype=float)
    if t_abs.size == 0:
        raise LogFormatError(f"{name}: no readings left after dropping invalid rows")
    t0 = float(t_abs.min())
    run_names, first = np.unique(run, return_index=True)
    run_rank = np.argsort(np.argsort(first))  # rank of each run by first appearance
    run_idx = run_rank[np.searchsorted(run_names, run)]
    order = np.lexsort((t_abs, run_idx))
    run, source, t_abs = run[order], source[order], t_abs[order]
    robot = np.char.add(np.char.add(run, "/"), source)
    robots, idx = np.unique(robot, return_index=True)
    frame = {**frame, "t0": t0}
    meta: dict[str, Any] = {
        "dataset": name,
        "sources": sources,
        "assignment": {str(r): str(source[i]) for r, i in zip(robots, idx, strict=True)},
        "run": {str(r): str(run[i]) for r, i in zip(robots, idx, strict=True)},
        "frame": frame,
        "dropped": dict(dropped),
        "citation": citation,
        "licence": licence,
        "url": url,
        **(extra or {}),
    }
    log = RadioLog(t=t_abs - t0, robot=robot, xy=np.asarray(xy)[order], snr=rss[order], meta=meta)
    return Dataset(
        name=name,
        log=log,
        citation=citation,
        licence=licence,
        url=url,
        dropped=dict(dropped),
        walls=walls,
        frame=frame,
    )


# --------------------------------------------------------------------------- Kolakowski


@_register("kolakowski-ble-flat")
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
    apath = _folder_file(folder, "anchors.csv")
    anchors, _ = _read_csv(apath, ("id", "x", "y", "z"))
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
        path = _folder_file(folder, fname)
        cols, _ = _read_csv(path, ("ts", "x", "y", *rssi_cols), allow_empty=rssi_cols)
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
    rss_a = _clean_rss(rss_a, dropped)
    lpath = _folder_file(folder, "layout.csv")
    layout, _ = _read_csv(lpath, ("x", "y"), allow_empty=("x", "y"))
    walls = np.column_stack([layout["x"], layout["y"]])
    return _assemble(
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


# --------------------------------------------------------------------------- Daniş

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


@_register("danis-ble-tracks")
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
    dev = _folder_file(folder, "tetam.dev")
    text = _read_text(dev)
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
            frame["tetam.par"] = json.loads(_read_text(par))
        except json.JSONDecodeError as exc:
            raise LogFormatError(f"{par}: not valid JSON: {exc}") from None

    macs = np.array(list(name_of), dtype=str)
    mac_names = np.array(list(name_of.values()), dtype=str)
    order_m = np.argsort(macs)
    parts = []
    beacons_seen: dict[str, list[str]] = {}
    for run in _DANIS_RUNS:
        path = _folder_file(folder, f"{run}_all_sensors.mbd")
        _, cells, lines = _read_rows(path, header=False)
        if cells.shape[1] != 16:
            raise LogFormatError(
                f"{path}:{lines[0]}: expected 16 fields (unix_time, sensor_mac, beacon_mac, "
                f"rssi, x, y, z, r11 … r33), got {cells.shape[1]}"
            )
        num = _floats(path, cells[:, [0, 3, 4, 5]], ("unix_time", "rssi", "x", "y"), lines)
        sensor = np.char.lower(np.char.strip(cells[:, 1]))
        beacon = np.char.lower(np.char.strip(cells[:, 2]))
        pos = np.searchsorted(macs[order_m], sensor).clip(0, macs.size - 1)
        known = macs[order_m][pos] == sensor
        _count(dropped, "unknown sensor", int((~known).sum()))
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
    rss_a = _clean_rss(rss_a, dropped)
    return _assemble(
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


# --------------------------------------------------------------------------- POWDER

_POWDER_RUNS = ("walking", "november_walking")
_POWDER_SENTINEL = -101.0


def _powder_samples(
    path: Path,
) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray, NDArray, NDArray]:
    """One POWDER JSON file → per reading (rss, lat, lon, receiver, sample index) and per
    sample (Unix time s, transmitter lat/lon (n, 2), NaN where the sample has not exactly
    one transmitter)."""
    try:
        data = json.loads(_read_text(path))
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


@_register("powder-frs-walking")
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
    lpath = _folder_file(folder, "location_coordinates.txt")
    try:
        surveyed = ast.literal_eval(_read_text(lpath))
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
        path = _folder_file(folder, f"{run}.json")
        rss, lat, lon, name, sample, tsec, tx = _powder_samples(path)
        bus = np.char.startswith(name, "bus-")
        _count(dropped, "moving receiver (bus-*)", int(bus.sum()))
        no_tx = ~np.isfinite(tx[sample, 0])
        _count(dropped, "not exactly one transmitter", int((no_tx & ~bus).sum()))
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
        _count(dropped, "no surveyed position", int((~known).sum()))
        parts.append((
            np.full(int(known.sum()), run),
            name[known],
            t[known],
            lonlat_to_local(tx[known, 0], tx[known, 1], lat0, lon0),
            rss[known],
        ))
    run_a, src_a, t_a, xy_a, rss_a = (np.concatenate(p) for p in zip(*parts, strict=True))
    rss_a = _clean_rss(rss_a, dropped, sentinel=_POWDER_SENTINEL)
    return _assemble(
        name="powder-frs-walking",
        run=run_a,
        source=src_a,
        t_abs=t_a,
        xy=xy_a,
        rss=rss_a,
        sources=sources,
        dropped=dropped,
        frame={
            "projection": "equirectangular",
            "lat0": lat0,
            "lon0": lon0,
            "R": EARTH_RADIUS_M,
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


#: names of the data sets :func:`load_dataset` knows
DATASETS: tuple[str, ...] = tuple(_LOADERS)
