"""The CLI package's shape (who imports whom, no private names across modules, size) and
its one ``--option`` parser."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import gmfloc.cli
from gmfloc.cli.common import UsageError, filter_options_from_cli

CLI = Path(gmfloc.cli.__file__).parent

#: the cli modules each cli module may import (nothing else of gmfloc.cli)
ALLOWED = {
    "__init__": set(),
    "common": set(),
    "radio_inputs": {"common"},
    "bench": {"common"},
    "tricyclist": {"common"},
    "radio_study": {"common", "radio_inputs"},
    "radio_stress": {"common"},
    "radio_fusion": {"common"},
    "radio_search": {"common", "radio_inputs"},
    "radio_mcap": {"common"},
    "radio": {"common", "radio_inputs", "radio_study", "radio_stress", "radio_fusion",
              "radio_search", "radio_mcap"},
    "data": {"common"},
    "main": {"common", "tricyclist", "radio", "radio_study", "bench", "data"},
}


def _imports(path: Path) -> list[tuple[str, list[str]]]:
    """``(module, imported names)`` of every ``from gmfloc… import`` / ``import gmfloc…``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("gmfloc"):
            out.append((node.module, [a.name for a in node.names]))
        elif isinstance(node, ast.Import):
            out += [(a.name, []) for a in node.names if a.name.startswith("gmfloc")]
    return out


def test_the_cli_modules_form_a_tree_and_share_only_public_names():
    modules = {p.stem for p in CLI.glob("*.py")}
    assert modules == set(ALLOWED), "a new cli module: add it to ALLOWED"
    for path in sorted(CLI.glob("*.py")):
        used = set()
        for module, names in _imports(path):
            private = [n for n in names if n.startswith("_") and not n.startswith("__")]
            assert not private, f"{path.name} imports private {private} from {module}"
            if module == "gmfloc.cli":
                used |= set(names)  # "from gmfloc.cli import radio"
            elif module.startswith("gmfloc.cli."):
                used.add(module.split(".")[2])
        assert used <= ALLOWED[path.stem], f"{path.name} imports {used - ALLOWED[path.stem]}"
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):  # no "module._x" reach into another cli module
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
                assert not (node.value.id in ALLOWED and node.attr.startswith("_")), (
                    f"{path.name}: {node.value.id}.{node.attr}")
        n_lines = len(path.read_text(encoding="utf-8").splitlines())
        assert n_lines <= 620, f"{path.name}: {n_lines} lines"


def test_filter_options_from_cli():
    """Parsed and typed by each filter's one option declaration (the registry)."""
    f = filter_options_from_cli
    assert f([]) == {}
    assert f(["gmf.mi_bound=project", "pf.ess_threshold=0.5", "gmf.bandwidth=null"]) == {
        "gmf": {"mi_bound": "project", "bandwidth": None}, "pf": {"ess_threshold": 0.5}}
    assert f(["gmf.ess_threshold=0.3", "gmf.ess_threshold=0.6", " pf . ess_threshold = 1"]) == {
        "gmf": {"ess_threshold": 0.6}, "pf": {"ess_threshold": 1}}
    assert f(["gmf.mean_noise=false"]) == {"gmf": {"mean_noise": False}}
    for bad in ("gmf", "gmf.=1", ".a=1", "a=1"):
        with pytest.raises(UsageError, match=r"^--option: option '.*': expected FILTER.KEY=VALUE"):
            f([bad])
    with pytest.raises(UsageError, match=r"gmf has no option 'x'; valid: \['bandwidth'"):
        f(["gmf.x=1"])
    with pytest.raises(UsageError, match=r"gmf.mi_bound: expected one of"):
        f(["gmf.mi_bound=sideways"])
    with pytest.raises(UsageError, match=r"unknown filter 'nope'"):
        f(["nope.a=1"])
    # one filter: KEY=VALUE is for it, FILTER.KEY=VALUE must name it
    assert f([], default_filter="gmf") == {"gmf": {}}
    assert f(["mi_bound=project", "gmf.branches=split"], default_filter="gmf") == {
        "gmf": {"mi_bound": "project", "branches": "split"}}
    with pytest.raises(
        UsageError, match=r"^--option: 'pf.ess_threshold=1' is for filter 'pf', not 'gmf'$"
    ):
        f(["pf.ess_threshold=1"], default_filter="gmf")
    with pytest.raises(UsageError, match=r"expected FILTER.KEY=VALUE or KEY=VALUE"):
        f(["oops"], default_filter="gmf")
