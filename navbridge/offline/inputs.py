"""Reading the tools' input files, with every failure a one-line :class:`ToolError`."""

from __future__ import annotations

from pathlib import Path

from navbridge.capture.navcap import Capture, CaptureError, parse
from navbridge.exits import EX_DATAERR, EX_NOINPUT


class ToolError(Exception):
    """What the user did cannot be done; ``str()`` is one line, ``status`` the exit status."""

    def __init__(self, message: str, status: int) -> None:
        super().__init__(message)
        self.status = status


def no_frames(name: str, size: int, tool: str, wanted: str = "NAV frames") -> ToolError:
    """The decoder found nothing in the input: one line and EX_DATAERR, as a bad capture gets.

    An empty CSV or a page of empty panels with exit 0 would pass for a successful run."""
    return ToolError(f"{name}: no {wanted} in {size} bytes: nothing to {tool}", EX_DATAERR)


def read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError as exc:
        raise ToolError(f"{path}: {exc.strerror or exc}", EX_NOINPUT) from None


def read_capture(path: Path) -> Capture:
    """A capture file, or a raw byte dump, as chunks."""
    try:
        return parse(read_bytes(path))
    except CaptureError as exc:
        raise ToolError(f"{path}: {exc}", EX_DATAERR) from None
