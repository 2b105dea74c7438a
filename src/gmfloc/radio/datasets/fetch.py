"""``gmfloc data fetch [NAME]``: the real data sets from their public sources.

A fresh clone has no ``../shared`` beside it; :func:`fetch_dataset` downloads each data set
with ``pooch`` into the user cache (:func:`~gmfloc.radio.datasets.common.cache_root`,
``~/.cache/gmfloc/real/<name>/``), where :func:`~gmfloc.radio.datasets.data_root` finds it
when neither ``$GMFLOC_REAL_DATA`` nor ``../shared/data/real`` exists. Every file is checked
against the SHA-256 in :data:`SOURCES` (those of the files the project was developed on) and
kept under the name the loaders read; a file whose hash differs is removed and the fetch
fails, naming it. Files already in the cache with the right hash are not downloaded again.

=======================  =====================================================================
data set                 public source
=======================  =====================================================================
kolakowski-ble-flat      Zenodo, DOI 10.5281/zenodo.5457591 (the record's archive, read by
                         ``pooch``'s DOI support; the archive checked by Zenodo's own hash,
                         each file taken from it by ours)
danis-ble-tracks         GitHub philotuxo/Position-Annotated-BLE-RSSI-Dataset (the published
                         archive of Daniş et al., IEEE Access 2021), at a fixed commit
powder-frs-walking       GitHub mhrafi66/wireless_localization_frs_uofu, at a fixed commit
=======================  =====================================================================

Needs the optional package ``pooch`` (``pip install 'gmfloc[data]'``). A source URL may
also be ``file://…`` (a local mirror; the tests use one): the file is copied, and checked
the same way.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote, urlparse

from gmfloc.errors import GmflocError
from gmfloc.radio.datasets.common import cache_root

__all__ = ["SOURCES", "Source", "fetch_dataset", "sha256"]

_DANIS = ("https://raw.githubusercontent.com/philotuxo/Position-Annotated-BLE-RSSI-Dataset/"
          "0de0aa1f177a2c3aea4c53090c026058c1c331cb/")
_POWDER = ("https://raw.githubusercontent.com/mhrafi66/wireless_localization_frs_uofu/"
           "{commit}/")
_POWDER_SPLIT = "Separated_Dataset_JSON/train_test_splits/transportation_split/"


@dataclass(frozen=True)
class Source:
    """Where one data set comes from: ``files`` maps each local file name to ``(remote
    path, sha256)``; the remote path is relative to ``base`` (a URL ending in ``/``), or,
    with ``archive`` (a zip: a ``doi:`` or ``file://`` URL), the path of a member of the
    archive (matched by its ending, the archive's top folder aside)."""

    name: str
    base: str
    files: dict[str, tuple[str, str]]
    archive: str | None = None
    licence: str = ""
    bases: dict[str, str] = field(default_factory=dict)  # per-file base overrides


SOURCES: dict[str, Source] = {
    "kolakowski-ble-flat": Source(
        "kolakowski-ble-flat", "doi:10.5281/zenodo.5457591/", archive="zenodo",
        licence="CC BY 4.0",
        files={
            "anchors.csv": (
                "anchors.csv",
                "debf6ce6d821ec1726b357f8bb71966b0875498aa83d5a686a8b0bafbc72950b"),
            "layout.csv": (
                "layout.csv",
                "b706554704bc6d28ef049cbd557e4728550f35faaec5daabcc3cc6ee42532992"),
            "test_robot_df.csv": (
                "tests/test_robot_df.csv",
                "3c49cddf3a090e6ceeef997164f6f183d9c6a2d95c4c5e40f933cc52fa8abd9c"),
            "calibration_df.csv": (
                "calibration/calibration_df.csv",
                "70016148cec0c10f320ee7078c7635d7614cb029f0a7a5142fda20fad059c50b"),
        },
    ),
    "danis-ble-tracks": Source(
        "danis-ble-tracks", _DANIS, licence="CC0 1.0",
        files={
            "tetam.dev": (
                "cnf/tetam.dev",
                "0a888eb25c7059fcebd8c0c159e37537087914bc8098754317ffec029bbd9bee"),
            "tetam.par": (
                "cnf/tetam.par",
                "c1e2b8570ceca0eeba2bdddbc5859d886bdfb8605ab6544877ba1f59fc9359e4"),
            "straight_05_all_sensors.mbd": (
                "trk/straight_05_all_sensors.mbd",
                "bbe4118ea3bfe2e2548057767d9604d7abba578e40faec49e5e63dce98b0d314"),
            "rectangular_without_rotation_all_sensors.mbd": (
                "trk/rectangular_without_rotation_all_sensors.mbd",
                "8f8bb71ccaeffac130303e5ec5955fdab362fabfde11c7b6a0a8adb193f390c7"),
            "zigzagging_without_rotation_all_sensors.mbd": (
                "trk/zigzagging_without_rotation_all_sensors.mbd",
                "5117f7efba28c3ed583ff63da90057f8ac3a451a8f6d231b3168d59ea1754b88"),
        },
    ),
    "powder-frs-walking": Source(
        "powder-frs-walking", _POWDER.format(commit="9c25b59512a581b3bd1a76cf8208ca3cc4ea0fbf"),
        licence="MIT",
        files={
            "walking.json": (
                _POWDER_SPLIT + "walking.json",
                "191e41e0f25f43b62e1c8605af12038ab03037e4611c3d5fbdbdc3b002382954"),
            "november_walking.json": (
                _POWDER_SPLIT + "november_walking.json",
                "36b05b8329dbcb455da851c6464847fa0e68907dbb7e4dfd00d8604544bbe6f5"),
            "location_coordinates.txt": (
                "Separated_Dataset_CSV/location_coordinates.json",
                "56618428f6b100a0b9f796e4f3d23d89934ef56024942cfc67376e2d0b5acf5e"),
        },
        bases={"location_coordinates.txt": _POWDER.format(
            commit="1b29c4d9b367bbfc8456f7a1fc5eb2161a0271d5")},
    ),
}


def sha256(path: str | os.PathLike) -> str:
    """The SHA-256 of a file, hex."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _pooch():
    try:
        import pooch
    except ImportError:
        raise GmflocError("data fetch: needs the optional package pooch "
                          "(pip install 'gmfloc[data]')") from None
    return pooch


def _file_url(url: str) -> Path | None:
    parsed = urlparse(url)
    return Path(unquote(parsed.path)) if parsed.scheme == "file" else None


def _copy_downloader(url: str, output_file: str, _pooch: object) -> None:
    """A ``pooch`` downloader for ``file://`` URLs (a local mirror)."""
    src = _file_url(url)
    if src is None or not src.is_file():
        raise GmflocError(f"data fetch: {url}: no such file")
    shutil.copyfile(src, output_file)


def _retrieve(url: str, known_hash: str | None, folder: Path, fname: str) -> Path:
    pooch = _pooch()
    downloader = _copy_downloader if _file_url(url) is not None else None
    try:
        return Path(pooch.retrieve(url, known_hash=known_hash, fname=fname, path=folder,
                                   downloader=downloader, progressbar=False))
    except ValueError as exc:  # pooch: hash mismatch (the file is removed)
        raise GmflocError(f"data fetch: {url}: {' '.join(str(exc).split())}") from None
    except OSError as exc:  # network, disk
        raise GmflocError(f"data fetch: {url}: {exc}") from None


def _archive(source: Source, folder: Path) -> Path:
    """The source's zip archive in ``folder/.download`` (Zenodo: found through the DOI)."""
    down = folder / ".download"
    if source.archive != "zenodo":
        return _retrieve(source.archive or "", None, down, "archive.zip")
    pooch = _pooch()
    try:
        repo = pooch.create(path=down, base_url=source.base, registry=None)
        repo.load_registry_from_doi()  # file names and Zenodo's checksums
        zips = [n for n in repo.registry if n.endswith(".zip")]
        if len(zips) != 1:
            raise GmflocError(f"data fetch: {source.base}: expected one zip archive, "
                              f"found {sorted(repo.registry)}")
        return Path(repo.fetch(zips[0], progressbar=False))
    except (ValueError, OSError) as exc:
        raise GmflocError(f"data fetch: {source.base}: {' '.join(str(exc).split())}") from None


def _extract(source: Source, archive: Path, folder: Path) -> None:
    with zipfile.ZipFile(archive) as zf:
        members = [m for m in zf.namelist() if not m.endswith("/")]
        for local, (remote, _) in source.files.items():
            hits = [m for m in members if m == remote or m.endswith("/" + remote)]
            if not hits:
                raise GmflocError(f"data fetch: {archive.name}: no member {remote!r}")
            with zf.open(min(hits, key=len)) as src, open(folder / local, "wb") as dst:
                shutil.copyfileobj(src, dst)


def fetch_dataset(name: str, cache: str | os.PathLike | None = None,
                  sources: dict[str, Source] | None = None,
                  log: Callable[[str], None] | None = None) -> Path:
    """Download the data set ``name`` into ``cache/name`` (default
    :func:`~gmfloc.radio.datasets.common.cache_root`) and check every file's SHA-256;
    return the folder. ``sources`` replaces :data:`SOURCES` (a mirror); ``log`` gets one
    line per file."""
    table = SOURCES if sources is None else sources
    source = table.get(name)
    if source is None:
        raise GmflocError(f"data fetch: unknown data set {name!r}; expected one of "
                          f"{', '.join(table)}")
    folder = Path(cache if cache is not None else cache_root()) / name
    folder.mkdir(parents=True, exist_ok=True)
    say = log or (lambda _line: None)
    todo = {f: v for f, v in source.files.items()
            if not ((folder / f).is_file() and sha256(folder / f) == v[1])}
    if todo and source.archive is not None:
        _extract(Source(source.name, source.base, todo), _archive(source, folder), folder)
    for local, (remote, digest) in source.files.items():
        path = folder / local
        if local in todo and source.archive is None:
            base = source.bases.get(local, source.base)
            _retrieve(base + remote, f"sha256:{digest}", folder, local)
        got = sha256(path)
        if got != digest:
            path.unlink()
            raise GmflocError(f"data fetch: {name}/{local}: SHA-256 {got} differs from the "
                              f"expected {digest} (removed)")
        say(f"{name}/{local}: {'fetched' if local in todo else 'already there'}, "
            "SHA-256 ok")
    shutil.rmtree(folder / ".download", ignore_errors=True)
    return folder
