"""Packaging facts a user relies on: one version, typed, citable."""

from __future__ import annotations

import importlib.metadata
import re
from pathlib import Path

import gmfloc

ROOT = Path(__file__).resolve().parents[1]


def test_one_version_everywhere():
    assert re.fullmatch(r"\d+\.\d+\.\d+", gmfloc.__version__)
    assert importlib.metadata.version("gmfloc") == gmfloc.__version__  # pyproject: dynamic
    cff = (ROOT / "CITATION.cff").read_text(encoding="utf-8")
    assert re.search(r"^version: (\S+)$", cff, re.M).group(1) == gmfloc.__version__
    assert "version =" not in (ROOT / "pyproject.toml").read_text().split("[tool.setuptools")[0]


def test_the_package_says_it_is_typed():
    assert (ROOT / "src" / "gmfloc" / "py.typed").is_file()
    assert '"py.typed"' in (ROOT / "pyproject.toml").read_text()
