"""The recordings started on the web console's page: ``[web] recordings``, a directory of
``navbridge-YYYYmmdd-HHMMSS.capture`` (and ``.tlog``) files made by capture/recording.py, listed,
downloaded and decoded to CSV exactly as ``navbridge decode`` does (offline/decode.py).
"""

from __future__ import annotations

import io
import time
from pathlib import Path

from navbridge.capture.recording import CannotRecord, Recorded, Recording
from navbridge.offline.decode import decode
from navbridge.offline.inputs import ToolError, read_capture
from navbridge.sizes import DEFAULT_MAX_BYTES
from navbridge.web.views import kind_of


class RecordingsDir:
    def __init__(self, path: Path) -> None:
        self.path = path

    def start(self, bridge: Recorded, tlog: bool) -> Recording:
        """A capture (and a tlog) named for the time now, attached to ``bridge``."""
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CannotRecord(f"{self.path}: {exc.strerror or exc}") from None
        stem = time.strftime("navbridge-%Y%m%d-%H%M%S", time.localtime(bridge.wall_clock()))
        recording = Recording(
            capture=self.path / f"{stem}.capture",
            capture_max_bytes=DEFAULT_MAX_BYTES,
            tlog=self.path / f"{stem}.tlog" if tlog else None,
            tlog_max_bytes=DEFAULT_MAX_BYTES,
        )
        recording.attach(bridge)
        return recording

    def entries(self) -> list[tuple[str, int, float]]:
        """(name, size, modified) of each recording in the directory."""
        out = []
        try:
            children = list(self.path.iterdir())
        except OSError:  # not made yet: nothing recorded
            return []
        for child in children:
            if kind_of(child.name) is None:
                continue
            try:
                if not child.is_file():
                    continue
                st = child.stat()
            except OSError:
                continue
            out.append((child.name, st.st_size, st.st_mtime))
        return out

    def find(self, name: str) -> Path | None:
        """The recording called ``name``, when the directory lists one by that name."""
        for listed, _, _ in self.entries():
            if listed == name:
                return self.path / listed
        return None


def csv_of(path: Path) -> str:
    """``navbridge decode --format csv PATH``'s output; ValueError when it cannot be read."""
    try:
        capture = read_capture(path)
    except ToolError as exc:
        raise ValueError(str(exc)) from None
    out = io.StringIO()
    try:
        decode([capture], "csv", out)
    except ImportError:  # numpy: navbridge[tools]
        raise ValueError("decoding needs numpy (pip install navbridge[tools])") from None
    return out.getvalue()
