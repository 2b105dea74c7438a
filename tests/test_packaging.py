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


def test_the_command_line_starts_without_the_heavy_libraries():
    """``gmfloc --help`` (and so every command before its work starts) and ``import gmfloc``
    load no SciPy, scikit-learn, matplotlib or numba: they are imported where used."""
    import subprocess
    import sys

    code = (
        "import sys\nfrom gmfloc.cli.main import build_parser\nbuild_parser().format_help()\n"
        "import gmfloc\n"
        "print(sorted({m.split('.')[0] for m in sys.modules} & "
        "{'scipy', 'sklearn', 'matplotlib', 'numba', 'dask', 'pyproj', 'PIL', 'mcap'}))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


def test_the_written_out_nees_bound_is_the_chi2_quantile():
    from scipy.special import chdtri

    from gmfloc.studies.tricyclist import NEES_BOUND

    assert NEES_BOUND == float(chdtri(7, 1e-4))
