"""The core (nav/, mavlink/, core/) is built from plain values: it imports neither the
configuration's pydantic models nor pydantic, and the configuration imports no tool (capture/,
offline/, clients/, cli/).
Imports are read from the source, those inside functions and under TYPE_CHECKING included."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "navbridge"
CORE = ("nav", "mavlink", "core")
TOOLS = tuple(f"navbridge.{part}" for part in ("capture", "offline", "clients", "cli"))


def is_tool(name: str) -> bool:
    return any(name == tool or name.startswith(f"{tool}.") for tool in TOOLS)


def imports(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module)
    return found


@pytest.mark.parametrize(
    "path",
    sorted(p for part in CORE for p in (PACKAGE / part).rglob("*.py")),
    ids=lambda p: p.relative_to(PACKAGE).as_posix(),
)
def test_the_core_takes_plain_values(path: Path) -> None:
    bad = {
        name
        for name in imports(path)
        if name in ("navbridge.config", "navbridge.config_errors", "navbridge.daemon")
        or name.split(".")[0] == "pydantic"
        or is_tool(name)
    }
    assert not bad


@pytest.mark.parametrize("module", ["config.py", "config_errors.py", "addresses.py"])
def test_the_configuration_imports_no_tool(module: str) -> None:
    assert not {n for n in imports(PACKAGE / module) if is_tool(n)}
