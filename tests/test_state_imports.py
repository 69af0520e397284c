"""The observers of the device's state depend on the core, not on the daemon: no import cycle
among the daemon, health, MQTT and the metrics, and the core imports no I/O.

Every import counts, those under TYPE_CHECKING and inside functions too: a cycle hidden from the
interpreter is still one for whoever has to change the code.
"""

from __future__ import annotations

import ast
from pathlib import Path

import navbridge

PACKAGE = Path(navbridge.__file__).parent


def _module(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports() -> dict[str, set[str]]:
    """module -> every module it imports (of any package), however guarded."""
    graph: dict[str, set[str]] = {}
    for path in PACKAGE.rglob("*.py"):
        name = _module(path)
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                found.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*anchor, base] if base else anchor)
                found.add(base)
                # "from navbridge.mqtt import service" imports a module.
                found.update(f"{base}.{alias.name}" for alias in node.names)
        graph[name] = found
    # The package's own modules, and the rest (asyncio, pydantic...) by name.
    return {
        m: {i for i in found if i != m and (i in graph or not i.startswith("navbridge"))}
        for m, found in graph.items()
    }


DAEMON = ("navbridge.daemon", "navbridge.state_watch", "navbridge.lifecycle")
OBSERVERS = ("navbridge.adapters.health", "navbridge.adapters.metrics")


def _watched(module: str) -> bool:
    return (
        module in DAEMON
        or module in OBSERVERS
        or module.startswith(("navbridge.mqtt", "navbridge.core"))
        or module == "navbridge.adapters.mqtt"
    )


def _cycle(graph: dict[str, set[str]], nodes: set[str]) -> list[str] | None:
    """A cycle among ``nodes`` (as a path), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node] & nodes):
            if state.get(nxt) == 1:
                return [*stack[stack.index(nxt) :], nxt]
            if nxt not in state and (found := visit(nxt)) is not None:
                return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(nodes):
        if node not in state and (found := visit(node)) is not None:
            return found
    return None


def test_no_import_cycle_among_the_daemon_and_the_observers_of_its_state() -> None:
    graph = _imports()
    watched = {m for m in graph if m.startswith("navbridge") and _watched(m)}
    assert {"navbridge.daemon", "navbridge.adapters.health", "navbridge.core.state"} <= watched
    assert _cycle(graph, watched) is None, " -> ".join(_cycle(graph, watched) or [])


def test_the_observers_do_not_import_the_daemon() -> None:
    graph = _imports()
    for module in (*OBSERVERS, "navbridge.state_watch", "navbridge.mqtt.service"):
        assert not graph[module] & {"navbridge.daemon", "navbridge.lifecycle"}, module


def test_the_core_imports_no_io_no_pydantic_and_no_adapter() -> None:
    graph = _imports()
    core = [m for m in graph if m.startswith("navbridge.core")]
    assert "navbridge.core.state" in core and "navbridge.core.output" in core
    banned = ("asyncio", "pydantic", "socket", "navbridge.adapters", *DAEMON)
    for module in core:
        bad = sorted(i for i in graph[module] if i.startswith(banned))
        assert not bad, f"{module} imports {bad}"
