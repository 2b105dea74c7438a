"""The README's code runs, and so does the quick-start example."""

from __future__ import annotations

import re
import runpy
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_readme_python_blocks_run():
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "README has no python example"
    for block in blocks:
        exec(compile(block, "README.md", "exec"), {})


def test_quickstart_example_runs(capsys):
    runpy.run_path(str(ROOT / "examples" / "quickstart.py"), run_name="__main__")
    out = capsys.readouterr().out
    lines = {line.split()[0]: line.split() for line in out.splitlines()[1:]}
    assert set(lines) == {"ekf", "ukf", "gmf", "pf", "pgm-ds", "pgm-du"}
    assert float(lines["ekf"][1]) == 0.0 and float(lines["ukf"][1]) == 0.0


def test_ablation_variants_are_valid_gmf_options():
    import gmfloc

    ns = runpy.run_path(str(ROOT / "benchmarks" / "tricyclist_ablations.py"), run_name="mod")
    valid = gmfloc.filter_options("gmf")
    for opts in ns["VARIANTS"].values():
        assert set(opts) <= set(valid)
