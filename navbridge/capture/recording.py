"""The recording a running daemon makes (``navbridge run --record/--tlog``, the [record] keys).

- the capture: a :class:`Recorder` on the Bridge's serial input (``Bridge.serial_taps``), so the
  capture holds exactly the bytes the daemon decoded, stamped on the Bridge's clocks;
- the telemetry log: a :class:`TlogWriter` among the Bridge's sinks, rotating like the recorder.

A replay (``--replay FILE``) is not attached here: it is the Bridge's byte source (replay.py).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from navbridge.capture.recorder import Recorder
from navbridge.capture.tlog import TlogWriter
from navbridge.sizes import DEFAULT_MAX_BYTES


class CannotRecord(Exception):
    """A recording file cannot be created; ``str()`` is one line naming it."""


class Recorded(Protocol):
    """What a recording uses of the daemon's Bridge."""

    serial: Any  # its baud goes in the capture's header
    clock: Callable[[], float]
    wall_clock: Callable[[], float]
    serial_taps: list[Callable[[bytes], None]]
    sinks: list[Callable[[bytes, Any], None]]


@dataclass(slots=True)
class Recording:
    capture: Path | None = None
    capture_max_bytes: int = DEFAULT_MAX_BYTES
    tlog: Path | None = None
    tlog_max_bytes: int = DEFAULT_MAX_BYTES
    recorder: Recorder | None = field(default=None, init=False)
    tlog_writer: TlogWriter | None = field(default=None, init=False)

    def attach(self, bridge: Recorded) -> None:
        """Open the files and hang them on ``bridge``; CannotRecord when one cannot be made."""
        try:
            if self.capture is not None:
                self.recorder = Recorder(
                    self.capture,
                    self.capture_max_bytes,
                    bridge.serial.baud,
                    clock=bridge.clock,
                    wall_clock=bridge.wall_clock,
                )
                bridge.serial_taps.append(self.recorder.write)
            if self.tlog is not None:
                self.tlog_writer = TlogWriter(
                    self.tlog, self.tlog_max_bytes, wall_clock=bridge.wall_clock
                )
                bridge.sinks.append(self.tlog_writer)
        except OSError as exc:
            self.close()
            name = exc.filename or self.capture or self.tlog
            raise CannotRecord(f"{name}: {exc.strerror or exc}") from None

    def reopen(self) -> bool:
        """Go on recording in new files (SIGHUP); whether there is a recording to do so."""
        if self.recorder is not None:
            self.recorder.reopen()
        if self.tlog_writer is not None:
            self.tlog_writer.reopen()
        return self.recorder is not None or self.tlog_writer is not None

    def detach(self, bridge: Recorded) -> None:
        """Take the files off ``bridge`` and close them (a recording stopped while running)."""
        if self.recorder is not None and self.recorder.write in bridge.serial_taps:
            bridge.serial_taps.remove(self.recorder.write)
        if self.tlog_writer is not None and self.tlog_writer in bridge.sinks:
            bridge.sinks.remove(self.tlog_writer)
        self.close()

    def files(self) -> list[Path]:
        """The files written so far (a rotation adds one)."""
        out: list[Path] = []
        if self.recorder is not None:
            out += self.recorder.files
        if self.tlog_writer is not None:
            out.append(self.tlog_writer.path)
        return out

    def close(self) -> None:
        if self.recorder is not None:
            self.recorder.close()
        if self.tlog_writer is not None:
            self.tlog_writer.close()
