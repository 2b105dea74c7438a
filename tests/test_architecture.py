"""The package's architecture rules that import-linter cannot state.

The layers and the absence of import cycles are import-linter contracts
(``pyproject.toml``, run by ``make test``). Here: no module of ``gmfloc`` uses a
private (``_x``) name of another module — neither ``from gmfloc.a import _x`` nor
``a._x`` on an imported gmfloc module — and no module is much longer than a
reader can hold, unless its docstring says why.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "gmfloc"
MAX_LINES = 600


def _module_name(path: Path) -> str:
    parts = path.relative_to(SRC).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _resolve(module: str, node: ast.ImportFrom) -> str:
    """The absolute module an ``ImportFrom`` names (relative imports resolved)."""
    if not node.level:
        return node.module or ""
    base = module.split(".") if _is_package(module) else module.split(".")[:-1]
    base = base[: len(base) - node.level + 1]
    return ".".join([*base, *([node.module] if node.module else [])])


def _is_package(module: str) -> bool:
    return (SRC / Path(*module.split(".")) / "__init__.py").is_file()


def private_uses(path: Path) -> list[str]:
    """Every use in ``path`` of another gmfloc module's private name, as ``"line: text"``."""
    module = _module_name(path)
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found: list[str] = []
    aliases: dict[str, str] = {}  # local name -> gmfloc module it is bound to
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            source = _resolve(module, node)
            if not source.startswith("gmfloc"):
                continue
            for alias in node.names:
                if source != module and _private(alias.name):
                    found.append(f"{node.lineno}: from {source} import {alias.name}")
                sub = f"{source}.{alias.name}"
                if (SRC / Path(*sub.split("."))).with_suffix(".py").is_file() or _is_package(sub):
                    aliases[alias.asname or alias.name] = sub
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("gmfloc"):
                    if any(_private(part) for part in alias.name.split(".")[1:]):
                        found.append(f"{node.lineno}: import {alias.name}")
                    aliases[alias.asname or alias.name.split(".")[0]] = (
                        alias.name if alias.asname else "gmfloc"
                    )
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Attribute)
            and _private(node.attr)
            and isinstance(node.value, ast.Name)
            and node.value.id in aliases
            and aliases[node.value.id] != module
        ):
            found.append(f"{node.lineno}: {node.value.id}.{node.attr}")
    return found


@pytest.mark.parametrize("path", _modules(), ids=lambda p: _module_name(p))
def test_no_module_uses_another_modules_private_names(path):
    assert private_uses(path) == []


@pytest.mark.parametrize("path", _modules(), ids=lambda p: _module_name(p))
def test_modules_stay_readable_or_say_why(path):
    text = path.read_text(encoding="utf-8")
    n = text.count("\n")
    if n <= MAX_LINES:
        return
    doc = ast.get_docstring(ast.parse(text)) or ""
    assert "longer than" in doc.lower(), (
        f"{_module_name(path)} has {n} lines (> {MAX_LINES}); split it, or say in its "
        "docstring why it is longer than that"
    )


def test_the_private_name_check_can_fail(tmp_path, monkeypatch):
    """The checker itself: it sees both forms of a private use, and accepts public ones."""
    pkg = tmp_path / "gmfloc"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def _helper():\n    return 1\n\ndef public():\n    return 2\n")
    (pkg / "b.py").write_text(
        "from gmfloc.a import _helper, public\n"
        "from gmfloc import a\n"
        "x = a._helper() + a.public() + _helper() + public()\n"
    )
    (pkg / "c.py").write_text(
        "from gmfloc.a import public\nimport gmfloc.a as aa\ny = aa.public()\n"
    )
    monkeypatch.setattr(sys.modules[__name__], "SRC", tmp_path)
    assert private_uses(pkg / "b.py") == ["1: from gmfloc.a import _helper", "3: a._helper"]
    assert private_uses(pkg / "c.py") == []
