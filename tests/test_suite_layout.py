"""The suite's own shape: what a test module may lean on."""

from __future__ import annotations

import ast
from pathlib import Path

TESTS = Path(__file__).resolve().parent


def imported_modules(path: Path) -> set[str]:
    """The top-level module names ``path`` imports, wherever in the file the import is."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.add(node.module.split(".")[0])
    return names


def test_no_test_module_imports_another() -> None:
    # What tests share lives in helpers.py (and conftest.py's fixtures), not in a test module.
    modules = {p.stem for p in TESTS.glob("test_*.py")}
    leaning = {
        p.name: sorted(imported_modules(p) & modules) for p in sorted(TESTS.glob("test_*.py"))
    }
    assert {name: found for name, found in leaning.items() if found} == {}
