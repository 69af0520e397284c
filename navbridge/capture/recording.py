"""What ``navbridge run --record/--tlog/--replay`` attaches to the daemon's Bridge.

- ``--record FILE``: a :class:`Recorder` on the Bridge's serial input (``Bridge.serial_taps``),
  so the capture holds exactly the bytes the daemon decoded, stamped on the Bridge's clocks.
- ``--tlog FILE``: a :class:`TlogWriter` among the Bridge's sinks, rotating like the recorder.
- ``--replay FILE``: a :class:`ReplayLink` in the serial link's place; the Bridge runs on the
  capture's clocks, and the daemon stops when the capture ends.
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from navbridge.tools.inputs import EX_CANTCREAT, ToolError, read_capture
from navbridge.tools.record import Recorder
from navbridge.tools.rotation import DEFAULT_MAX_BYTES

if TYPE_CHECKING:
    from navbridge.app import Bridge
    from navbridge.config import Config
    from navbridge.tools.capture import Capture
    from navbridge.tools.tlog import TlogWriter


@dataclass(slots=True)
class RunTools:
    record: Path | None = None
    record_max_bytes: int = DEFAULT_MAX_BYTES
    replay: Path | None = None
    speed: float | None = 1.0  # None: as fast as possible
    tlog: Path | None = None
    tlog_max_bytes: int = DEFAULT_MAX_BYTES
    recorder: Recorder | None = field(default=None, init=False)
    tlog_writer: TlogWriter | None = field(default=None, init=False)
    _capture: Capture | None = field(default=None, init=False)

    def load(self) -> None:
        """Read the capture to replay now, so that a bad file fails before anything opens."""
        if self.replay is not None and self._capture is None:
            self._capture = read_capture(self.replay)

    def bridge(self, config: Config, stop: asyncio.Event) -> Bridge:
        """The Bridge with the tools attached; ``stop`` is set when a replay ends."""
        from navbridge.app import TICK_INTERVAL, Bridge

        if self.replay is not None:
            from navbridge.tools.replay import ReplayLink

            self.load()
            assert self._capture is not None
            link = ReplayLink(
                self._capture,
                str(self.replay),
                self.speed,
                config.serial.start_baud,
                tick_interval=TICK_INTERVAL,
            )
            bridge = Bridge(config, clock=link.clock, wall_clock=link.wall_clock)
            link.on_data = bridge.on_serial_data
            link.on_tick = bridge.tick
            link.on_end = stop.set
            bridge.serial = link  # type: ignore[assignment]  (SerialLink's interface)
        else:
            bridge = Bridge(config)
        try:
            if self.record is not None:
                self.recorder = Recorder(
                    self.record,
                    self.record_max_bytes,
                    bridge.serial.baud,
                    clock=bridge.clock,
                    wall_clock=bridge.wall_clock,
                )
                bridge.serial_taps.append(self.recorder.write)
            if self.tlog is not None:
                from navbridge.tools.tlog import TlogWriter

                self.tlog_writer = TlogWriter(
                    self.tlog, self.tlog_max_bytes, wall_clock=bridge.wall_clock
                )
                bridge.sinks.append(self.tlog_writer)
        except OSError as exc:
            self.close()
            name = exc.filename or self.record or self.tlog
            raise ToolError(f"{name}: {exc.strerror or exc}", EX_CANTCREAT) from None
        return bridge

    def reopen(self) -> bool:
        """Go on recording in new files (SIGHUP); whether there is a recording to do so."""
        if self.recorder is not None:
            self.recorder.reopen()
        if self.tlog_writer is not None:
            self.tlog_writer.reopen()
        return self.recorder is not None or self.tlog_writer is not None

    def close(self) -> None:
        if self.recorder is not None:
            self.recorder.close()
        if self.tlog_writer is not None:
            self.tlog_writer.close()
