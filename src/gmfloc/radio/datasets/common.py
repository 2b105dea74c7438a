"""What the real data sets share: :class:`Dataset`, the registry and the file reading.

:func:`load_dataset` finds a data set's folder under :func:`data_root` and calls the
loader its module registered (:func:`register_loader`); the loaders turn their
publishers' files into rows with :func:`read_csv` / :func:`read_rows` /
:func:`parse_floats`, drop invalid readings with :func:`clean_rss` and build the
:class:`Dataset` with :func:`assemble`.
"""

from __future__ import annotations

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
    "EARTH_RADIUS_M",
    "ENV_VAR",
    "RSS_RANGE",
    "Dataset",
    "assemble",
    "cache_root",
    "clean_rss",
    "count_dropped",
    "data_root",
    "folder_file",
    "load_dataset",
    "lonlat_to_local",
    "parse_floats",
    "read_csv",
    "read_rows",
    "read_text",
    "register_loader",
    "registered",
    "robot_id",
]

#: environment variable naming the folder with the data sets
ENV_VAR = "GMFLOC_REAL_DATA"
#: mean Earth radius (IUGG), m
EARTH_RADIUS_M = 6371008.8
#: plausible received signal strength (dBm or dB), inclusive; anything else is dropped
RSS_RANGE = (-150.0, 0.0)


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

    def tracks_of(self, source: str) -> list[Track]:
        """Every track that hears ``source`` (one per run, walker or tag: the "robots"
        of the source), what joint fusion runs on (:mod:`gmfloc.radio.fusion`)."""
        return self.log.tracks_of(source)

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


def cache_root() -> Path:
    """Where ``gmfloc data fetch`` puts the data sets: ``$XDG_CACHE_HOME/gmfloc/real``
    (default ``~/.cache/gmfloc/real``)."""
    base = os.environ.get("XDG_CACHE_HOME", "").strip() or "~/.cache"
    return Path(base).expanduser() / "gmfloc" / "real"


def data_root() -> Path:
    """The folder holding the data sets, the first of:

    1. ``$GMFLOC_REAL_DATA`` when set;
    2. the data folder beside the repository: ``shared/data/real`` in the parent folder of
       the repository root (the nearest parent of this file with a ``pyproject.toml``),
       or in the current directory's parent folder, whichever exists;
    3. the user cache that ``gmfloc data fetch`` fills (:func:`cache_root`) — also when
       it does not exist yet (the loaders then name the command).
    """
    env = os.environ.get(ENV_VAR, "").strip()
    if env:
        return Path(env).expanduser()
    candidates = [Path.cwd().parent / "shared" / "data" / "real"]
    for parent in Path(__file__).resolve().parents:
        if (parent / "pyproject.toml").is_file():
            candidates.insert(0, parent.parent / "shared" / "data" / "real")
            break
    for folder in candidates:
        if folder.is_dir():
            return folder
    return cache_root()


def load_dataset(name: str, root: str | os.PathLike | None = None) -> Dataset:
    """Load the data set ``name`` (one of :func:`registered`) from ``root`` (default
    :func:`data_root`). Raises :class:`GmflocError` for an unknown name and
    :class:`LogFormatError` for a missing or malformed file."""
    loader = _LOADERS.get(name)
    if loader is None:
        raise GmflocError(
            f"load_dataset: unknown data set {name!r}; expected one of {registered()}"
        )
    base = Path(root) if root is not None else data_root()
    folder = base / name
    if not folder.is_dir():
        raise LogFormatError(
            f"{folder}: data set folder not found (run 'gmfloc data fetch {name}', or set "
            f"{ENV_VAR} to the folder holding {', '.join(registered())})"
        )
    return loader(folder)


def lonlat_to_local(lat: Any, lon: Any, lat0: float, lon0: float) -> NDArray:
    """Latitude/longitude (degrees, WGS84) → local metric coordinates ``(N, 2)`` m, east and
    north of the origin ``(lat0, lon0)``.

    A transverse Mercator projection on the WGS84 ellipsoid centred on the origin (scale 1
    on its meridian), by ``pyproj`` (PROJ): conformal, and its scale error at a distance
    ``d`` from the central meridian is ``d² / 2R²`` — 1.2·10⁻⁸ (12 µm per km) at 1 km, so
    distances across a campus agree with the geodesic ones to well below a millimetre. (The
    equirectangular approximation on a sphere erred by up to 3 m over POWDER's 1.9 × 1.7 km.)
    Needs the optional package ``pyproj`` (``pip install 'gmfloc[data]'``).
    """
    phi = np.asarray(lat, dtype=float).reshape(-1)
    lam = np.asarray(lon, dtype=float).reshape(-1)
    if phi.shape != lam.shape:
        raise GmflocError(f"lonlat_to_local: lat {phi.shape} and lon {lam.shape} differ in shape")
    try:
        from pyproj import Transformer
    except ImportError:
        raise GmflocError("lonlat_to_local: needs the optional package pyproj "
                          "(pip install 'gmfloc[data]')") from None
    to_local = Transformer.from_crs(
        "EPSG:4326",
        f"+proj=tmerc +lat_0={float(lat0)!r} +lon_0={float(lon0)!r} +k=1 +x_0=0 +y_0=0 "
        "+ellps=WGS84 +units=m",
        always_xy=True,
    )
    x, y = to_local.transform(lam, phi)
    return np.column_stack([np.asarray(x, dtype=float), np.asarray(y, dtype=float)])


# --------------------------------------------------------------------------- registry

#: the loaders by data set name, filled by :func:`register_loader` (the data set modules)
_LOADERS: dict[str, Callable[[Path], Dataset]] = {}


def register_loader(
    name: str,
) -> Callable[[Callable[[Path], Dataset]], Callable[[Path], Dataset]]:
    """Decorator: register ``fn(folder) -> Dataset`` as the loader of data set ``name``."""

    def deco(fn: Callable[[Path], Dataset]) -> Callable[[Path], Dataset]:
        _LOADERS[name] = fn
        return fn

    return deco


def registered() -> tuple[str, ...]:
    """Names of the registered data sets, in registration order."""
    return tuple(_LOADERS)


# --------------------------------------------------------------------------- file reading


def read_text(path: Path) -> str:
    """The UTF-8 text of ``path``; :class:`LogFormatError` when missing or unreadable."""
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise LogFormatError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise LogFormatError(f"{path}: cannot read: {exc}") from None


def read_rows(path: Path, *, header: bool) -> tuple[list[str], NDArray, NDArray]:
    """A comma-separated file (no quoting) → (header, cells (N, C) str, line numbers (N,)).

    Blank lines are skipped; every row must have as many fields as the first one (or the
    header)."""
    lines = read_text(path).splitlines()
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


def parse_floats(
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


def read_csv(
    path: Path, columns: Iterable[str], *, allow_empty: Iterable[str] = ()
) -> tuple[dict[str, NDArray], NDArray]:
    """Named float columns of a CSV file with a header, and the line number of each row."""
    head, cells, lines = read_rows(path, header=True)
    columns, allow_empty = list(columns), set(allow_empty)
    missing = [c for c in columns if c not in head]
    if missing:
        raise LogFormatError(
            f"{path}:1: missing column(s) {', '.join(missing)}; the header has {', '.join(head)}"
        )
    out = {}
    for c in columns:
        j = head.index(c)
        out[c] = parse_floats(path, cells[:, [j]], [c], lines, allow_empty=c in allow_empty)[:, 0]
    return out, lines


def folder_file(folder: Path, name: str) -> Path:
    """``folder / name``, which must be a file (:class:`LogFormatError` otherwise)."""
    path = folder / name
    if not path.is_file():
        raise LogFormatError(f"{path}: file not found")
    return path


# --------------------------------------------------------------------------- assembly


def clean_rss(rss: NDArray, dropped: dict[str, int], sentinel: float | None = None) -> NDArray:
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


def count_dropped(dropped: dict[str, int], reason: str, n: int) -> None:
    """Add ``n`` readings dropped for ``reason`` to ``dropped`` (nothing when ``n`` is 0)."""
    if n:
        dropped[reason] = dropped.get(reason, 0) + int(n)


def assemble(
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
