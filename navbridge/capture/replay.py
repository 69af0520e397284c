"""A capture as the daemon's byte source: ``navbridge run --replay FILE [--speed X|--max-speed]``.

:class:`Replay` is handed to the Bridge at construction in the serial link's place
(``Bridge(config, source=...)``): it has what the Bridge uses of :class:`SerialPort` (``run()``,
``write()``, ``drain()``, ``connected``, ``port``, ``baud`` and the counters). It feeds each
recorded chunk to ``on_data`` at its recorded time, ``speed`` times as fast, or as fast as the
event loop allows (``speed=None``).

Time: the replay also keeps the *capture's* clocks, and the Bridge runs on them
(:meth:`Replay.clock`, :meth:`Replay.wall_clock`). The translator's rate limiters,
the device's silences, ``time_boot_ms`` and the GPS week resolved against the host's date then
see what the live daemon saw, at any speed: a replay sends the same messages with the same
values, and a tlog written from it carries the times of the recording. The source calls
``on_tick`` (the Bridge's periodic work) every ``tick_interval`` of capture time between chunks,
since at a high speed the Bridge's own scheduler would see whole seconds of capture pass between
two ticks.

A raw byte dump has no times: it is fed at the baud rate (10 bits a byte), in small chunks.
Commands the Bridge writes to the device go nowhere and are counted in ``writes_dropped``.
When the capture ends the source calls ``on_end`` (the daemon stops) and ``run()`` returns.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable, Iterator

from navbridge.capture.navcap import Capture
from navbridge.nav.framing import BITS_PER_BYTE

log = logging.getLogger("navbridge.replay")

RAW_CHUNK = 64  # bytes per chunk of a raw dump: about what a UART's FIFO hands over at once
DEFAULT_BAUD = 115200
_YIELD_EVERY = 64  # events between yields to the event loop at full speed
# The pace at which a replay ticks the Bridge on the capture's clock, which the scheduler's
# real-time sleeps cannot follow at other speeds.
TICK_INTERVAL = 0.05


class Replay:
    """See the module docstring."""

    def __init__(
        self,
        capture: Capture,
        port: str,
        speed: float | None = 1.0,
        baud: int = DEFAULT_BAUD,
        tick_interval: float = TICK_INTERVAL,
        real_clock: Callable[[], float] = time.monotonic,
        real_wall_clock: Callable[[], float] = time.time,
    ) -> None:
        if speed is not None and not speed > 0:
            raise ValueError(f"a replay speed must be more than 0, not {speed}")
        self.capture = capture
        self.port = port
        self.baud = capture.baud or baud
        self.speed = speed
        self.tick_interval_us = max(1, round(tick_interval * 1e6))
        self._real_clock = real_clock
        # The capture's monotonic time is laid over ours from now on; its UNIX time is its own
        # (or, for a raw dump, ours from now on).
        self._mono_base = real_clock()
        self._unix_base_us = (
            capture.start_unix_us
            if capture.start_unix_us is not None
            else round(real_wall_clock() * 1e6)
        )
        self._now_us = 0  # capture time reached, µs since its start
        self.on_data: Callable[[bytes], None] = lambda _data: None
        self.on_tick: Callable[[], None] = lambda: None
        self.on_end: Callable[[], None] = lambda: None
        self.connected = False
        self.connects = 0
        self.finished = False
        self.bytes_read = 0
        self.bytes_written = 0
        self.writes_dropped = 0

    # -- the clocks the Bridge runs on ---------------------------------------------------------

    def clock(self) -> float:
        """Monotonic seconds on the capture's time line."""
        return self._mono_base + self._now_us / 1e6

    def wall_clock(self) -> float:
        """UNIX seconds of the capture's time line."""
        return (self._unix_base_us + self._now_us) / 1e6

    # -- SerialPort's interface ----------------------------------------------------------------

    def write(self, data: bytes) -> bool:
        """The recorded device does not listen: the bytes are counted and dropped."""
        self.writes_dropped += 1
        return False

    async def drain(self, timeout: float) -> bool:
        """Nothing written is ever waiting (:meth:`write` drops it)."""
        return True

    def chunks(self) -> Iterator[tuple[int, bytes]]:
        """(µs since the start, bytes) for every chunk; a raw dump paced at the baud rate."""
        if self.capture.timed:
            for offset, chunk in self.capture.chunks:
                yield offset or 0, chunk
            return
        sent = 0
        for _, data in self.capture.chunks:
            for i in range(0, len(data), RAW_CHUNK):
                part = data[i : i + RAW_CHUNK]
                sent += len(part)
                # A chunk arrives when its last byte has been on the wire.
                yield round(sent * BITS_PER_BYTE / self.baud * 1e6), part

    async def run(self) -> None:
        """Feed the capture through, then call ``on_end``."""
        self.connected = True
        self.connects += 1
        log.info("replaying %s (%s)", self.port, self._pace())
        real_start = self._real_clock()
        next_tick = 0
        events = 0
        try:
            for offset, data in self.chunks():
                while next_tick <= offset:
                    await self._advance(next_tick, real_start)
                    self.on_tick()
                    next_tick += self.tick_interval_us
                    events += 1
                await self._advance(offset, real_start)
                self.bytes_read += len(data)
                self.on_data(data)
                events += 1
                if self.speed is None and events % _YIELD_EVERY == 0:
                    await asyncio.sleep(0)  # let the endpoints and the other tasks run
            self.on_tick()
        finally:
            self.connected = False
        self.finished = True
        log.info(
            "replay finished: %d bytes, %.1f s of capture in %.1f s",
            self.bytes_read,
            self._now_us / 1e6,
            self._real_clock() - real_start,
        )
        self.on_end()

    async def _advance(self, offset_us: int, real_start: float) -> None:
        """Wait (at ``speed``) until capture time ``offset_us``, then be there."""
        if self.speed is not None:
            delay = real_start + offset_us / 1e6 / self.speed - self._real_clock()
            if delay > 0:
                await asyncio.sleep(delay)
        self._now_us = max(self._now_us, offset_us)

    def _pace(self) -> str:
        timing = "recorded times" if self.capture.timed else f"paced at {self.baud} baud"
        speed = "as fast as possible" if self.speed is None else f"{self.speed:g}x"
        return f"{timing}, {speed}"
