"""``gmfloc data fetch``: pooch downloads with SHA-256 checks into the user cache, from a
local ``file://`` mirror (never a real download), and where the loaders look."""

from __future__ import annotations

import hashlib
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("pooch", reason="the optional extra gmfloc[data] is not installed")

from gmfloc.errors import GmflocError
from gmfloc.radio import datasets
from gmfloc.radio.datasets import common
from gmfloc.radio.datasets.fetch import SOURCES, Source, fetch_dataset, sha256
from support import run_cli


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


@pytest.fixture
def mirror(tmp_path):
    """A mirror of two plain files and a zip archive with a top folder."""
    remote = tmp_path / "remote"
    (remote / "sub").mkdir(parents=True)
    (remote / "a.txt").write_bytes(b"alpha\n")
    (remote / "sub" / "b.csv").write_bytes(b"1,2\n")
    with zipfile.ZipFile(remote / "arch.zip", "w") as zf:
        zf.writestr("top-v1/x.csv", b"x\n")
        zf.writestr("top-v1/deep/y.csv", b"y\n")
    plain = Source("plain", remote.as_uri() + "/", {
        "a.txt": ("a.txt", _digest(b"alpha\n")),
        "b.csv": ("sub/b.csv", _digest(b"1,2\n")),
    })
    arch = Source("arch", "", {
        "x.csv": ("x.csv", _digest(b"x\n")),
        "y.csv": ("deep/y.csv", _digest(b"y\n")),
    }, archive=(remote / "arch.zip").as_uri())
    return remote, {"plain": plain, "arch": arch}


def test_fetch_checks_every_file_and_does_not_download_twice(mirror, tmp_path):
    remote, sources = mirror
    lines = []
    folder = fetch_dataset("plain", tmp_path / "cache", sources, log=lines.append)
    assert folder == tmp_path / "cache" / "plain"
    assert (folder / "a.txt").read_bytes() == b"alpha\n"
    assert (folder / "b.csv").read_bytes() == b"1,2\n"
    assert lines == ["plain/a.txt: fetched, SHA-256 ok", "plain/b.csv: fetched, SHA-256 ok"]
    (remote / "a.txt").unlink()  # already there: not asked for again
    lines.clear()
    fetch_dataset("plain", tmp_path / "cache", sources, log=lines.append)
    assert lines == ["plain/a.txt: already there, SHA-256 ok",
                     "plain/b.csv: already there, SHA-256 ok"]


def test_a_changed_file_is_refused_and_removed(mirror, tmp_path):
    remote, sources = mirror
    (remote / "sub" / "b.csv").write_bytes(b"1,3\n")
    with pytest.raises(GmflocError, match=r"b\.csv") as info:
        fetch_dataset("plain", tmp_path / "cache", sources)
    assert "\n" not in str(info.value)
    assert not (tmp_path / "cache" / "plain" / "b.csv").exists()


def test_archive_members_are_extracted_and_checked(mirror, tmp_path):
    remote, sources = mirror
    folder = fetch_dataset("arch", tmp_path / "cache", sources)
    assert (folder / "x.csv").read_bytes() == b"x\n" and (folder / "y.csv").read_bytes() == b"y\n"
    assert not (folder / ".download").exists()
    bad = Source("arch", "", {"x.csv": ("x.csv", "0" * 64)}, archive=(remote / "arch.zip").as_uri())
    with pytest.raises(GmflocError, match="SHA-256"):
        fetch_dataset("arch", tmp_path / "c2", {"arch": bad})


def test_unknown_name_and_missing_mirror_file_are_one_line_errors(mirror, tmp_path):
    remote, sources = mirror
    with pytest.raises(GmflocError, match="unknown data set 'nope'"):
        fetch_dataset("nope", tmp_path, sources)
    (remote / "a.txt").unlink()
    with pytest.raises(GmflocError, match=r"a\.txt"):
        fetch_dataset("plain", tmp_path / "cache", sources)
    rc, _, err = run_cli(["data", "fetch", "nope"])
    assert rc == 2 and err.startswith("gmfloc: error: data fetch: unknown data set(s) nope")


def test_the_sources_name_every_file_the_loaders_read():
    assert set(SOURCES) == set(datasets.DATASETS)
    assert SOURCES["kolakowski-ble-flat"].base == "doi:10.5281/zenodo.5457591/"
    assert "mhrafi66/wireless_localization_frs_uofu" in SOURCES["powder-frs-walking"].base
    assert "philotuxo/Position-Annotated-BLE-RSSI-Dataset" in SOURCES["danis-ble-tracks"].base
    for src in SOURCES.values():
        for _, digest in src.files.values():
            assert len(digest) == 64 and int(digest, 16) >= 0


@pytest.mark.real_data
def test_the_recorded_hashes_are_those_of_the_data_the_loaders_read(tmp_path):
    """A mirror laid out as each public source (the Zenodo archive as a zip with a top
    folder) from the data folder: every file fetched, checked and loadable."""
    root = datasets.data_root()
    mirrored = {}
    for name, src in SOURCES.items():
        base = tmp_path / "mirror" / name
        if src.archive is not None:
            base.mkdir(parents=True)
            with zipfile.ZipFile(base / "a.zip", "w") as zf:
                for local, (remote, _) in src.files.items():
                    zf.write(root / name / local, f"record-v1/{remote}")
            mirrored[name] = Source(name, "", src.files, archive=(base / "a.zip").as_uri())
        else:
            for local, (remote, _) in src.files.items():
                (base / remote).parent.mkdir(parents=True, exist_ok=True)
                (base / remote).write_bytes((root / name / local).read_bytes())
            mirrored[name] = Source(name, base.as_uri() + "/", src.files)
    cache = tmp_path / "cache"
    for name in SOURCES:
        folder = fetch_dataset(name, cache, mirrored)
        for local, (_, digest) in SOURCES[name].files.items():
            assert sha256(folder / local) == digest
        assert len(datasets.load_dataset(name, cache).sources()) > 0


def test_the_loaders_look_in_the_environment_then_beside_the_repo_then_the_cache(
        tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert common.cache_root() == tmp_path / "xdg" / "gmfloc" / "real"
    monkeypatch.setenv(datasets.ENV_VAR, str(tmp_path / "env"))
    assert datasets.data_root() == tmp_path / "env"
    monkeypatch.delenv(datasets.ENV_VAR)
    beside = Path(common.__file__).resolve().parents[5] / "shared" / "data" / "real"
    if beside.is_dir():
        assert datasets.data_root() == beside
    monkeypatch.setattr(common, "__file__", str(tmp_path / "a" / "b" / "c.py"))
    monkeypatch.chdir(tmp_path)
    assert datasets.data_root() == tmp_path / "xdg" / "gmfloc" / "real"
    with pytest.raises(GmflocError, match="gmfloc data fetch kolakowski-ble-flat"):
        datasets.load_dataset("kolakowski-ble-flat")
