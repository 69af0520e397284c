"""The optional dependencies of the tools (``pip install 'navbridge[tools]'``), imported late.

The daemon never needs numpy or matplotlib; a tool that does asks for them here and, when one is
missing, the user reads one line that says what to install instead of a traceback.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from navbridge.exits import EX_UNAVAILABLE
from navbridge.offline.inputs import ToolError

INSTALL_HINT = "pip install 'navbridge[tools]'"


class MissingExtra(ToolError):
    """An optional dependency is not installed; the message is one line for the user."""

    def __init__(self, message: str) -> None:
        super().__init__(message, EX_UNAVAILABLE)


def require(module: str) -> ModuleType:
    """``import module``, or MissingExtra saying how to install it."""
    try:
        return importlib.import_module(module)
    except ImportError:
        package = module.partition(".")[0]
        raise MissingExtra(f"{package} is not installed: {INSTALL_HINT}") from None
