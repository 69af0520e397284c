"""What the byte stream says about the line's baud rate. No I/O, no clock: time passed in.

A UART at the wrong rate does not go quiet: it delivers bytes, all garbage. So "bytes keep
arriving but no frame decodes" is the sign of a unit set to another rate (or of a line that is
not a NAV unit at all). Two parts watch for it, both fed the decoder's counters at every tick:

- :class:`WrongBaudDetector`, for a fixed ``serial.baud``: says so once per episode (re-armed by
  the next decoded frame or a reconnect), so the log gets one line, not one per tick.
- :class:`BaudHunter`, for ``serial.baud = "auto"``: tries the rates of :data:`BAUD_RATES` in
  turn, as gpsd does, until frames decode. It starts at the factory default (115200) and moves on
  from a rate that has had its chance: either :data:`PROOF_BYTES` bytes without one frame (a
  correct-rate stream that long must hold a whole frame), or :data:`DWELL` seconds with some
  bytes but no frame (a slow garbage trickle; the device's slowest output, 1 Hz, gives a frame a
  second). It locks on :data:`LOCK_FRAMES` good frames, since one 16-bit checksum can pass on
  garbage by chance. A rate that stops working (the unit was reconfigured) is hunted from again.
  No bytes at all is a silent or absent unit, not a wrong rate: the hunt waits.

The rate found is remembered in memory, so a reconnect (an unplugged adapter, a power-cycled
unit) starts there and is normally locked within two frames. It is not written to a file: that
would need a state directory and a writable disk, for a search that costs at most
``len(BAUD_RATES) * DWELL`` seconds at start; the log line that reports the rate found suggests
setting it in the configuration instead.
"""

from __future__ import annotations

from dataclasses import dataclass

from navbridge.nav.decoder import DecoderStats
from navbridge.nav.framing import MAX_FRAME_LENGTH

# What gpsd hunts over, slowest first; the NAV units' configurable rates are among them.
BAUD_RATES = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600)
FACTORY_BAUD = 115200

PROOF_BYTES = 2 * MAX_FRAME_LENGTH  # bytes that must hold a whole frame at the right rate
DWELL = 2.0  # seconds a rate is given when bytes trickle in without a frame
LOCK_FRAMES = 2
# The fixed-rate detector: this long with at least this many bytes and no frame.
WRONG_BAUD_WINDOW = 3.0
WRONG_BAUD_MIN_BYTES = 16


@dataclass(frozen=True, slots=True)
class LineNote:
    """Something to tell the user about the line; ``warning``: a problem, not progress."""

    message: str
    warning: bool = False


class _Window:
    """Bytes and frames since a point in time."""

    __slots__ = ("bytes", "frames", "start")

    def __init__(self, stats: DecoderStats, now: float) -> None:
        self.start = now
        self.bytes = stats.bytes_received
        self.frames = stats.frames_decoded

    def counts(self, stats: DecoderStats) -> tuple[int, int]:
        return stats.bytes_received - self.bytes, stats.frames_decoded - self.frames


class WrongBaudDetector:
    """For a fixed rate (``baud``, never changed): one note when bytes arrive but no frame
    decodes; see the module docstring."""

    def __init__(
        self,
        baud: int,
        window: float = WRONG_BAUD_WINDOW,
        min_bytes: int = WRONG_BAUD_MIN_BYTES,
    ) -> None:
        self.baud = baud
        self.window = window
        self.min_bytes = min_bytes
        self._since: _Window | None = None  # None while disconnected
        self._reported = False

    def tick(self, now: float, stats: DecoderStats, connected: bool) -> LineNote | None:
        if not connected:
            self._since = None
            return None
        since = self._since
        if since is None:
            self._since = _Window(stats, now)
            self._reported = False
            return None
        nbytes, frames = since.counts(stats)
        if frames:
            # Frames flow: the rate is right. Watch the next stretch from here.
            self._since = _Window(stats, now)
            self._reported = False
            return None
        if self._reported or now - since.start < self.window or nbytes < self.min_bytes:
            return None
        self._reported = True
        return LineNote(
            f"{nbytes} bytes in {now - since.start:.0f} s at {self.baud} baud but no valid frame:"
            f" the unit is probably set to another baud rate; try --baud auto"
            f' (serial.baud = "auto")',
            warning=True,
        )


class BaudHunter:
    """For ``serial.baud = "auto"``: the rate to use now (``baud``), changed by :meth:`tick`."""

    def __init__(
        self,
        rates: tuple[int, ...] = BAUD_RATES,
        first: int = FACTORY_BAUD,
        dwell: float = DWELL,
        proof_bytes: int = PROOF_BYTES,
        lock_frames: int = LOCK_FRAMES,
    ) -> None:
        if first not in rates:
            raise ValueError(f"{first} is not one of the rates hunted over")
        self.rates = rates
        self.baud = first
        self.dwell = dwell
        self.proof_bytes = proof_bytes
        self.lock_frames = lock_frames
        self.good: int | None = None  # the last rate frames decoded at
        self.locked = False
        self.switches = 0
        self._window: _Window | None = None  # None while disconnected
        self._silent_since: _Window | None = None  # while locked: since the last frame

    def _next(self) -> int:
        return self.rates[(self.rates.index(self.baud) + 1) % len(self.rates)]

    def tick(self, now: float, stats: DecoderStats, connected: bool) -> LineNote | None:
        if not connected:
            if self._window is not None and self.good is not None:
                # Reopen at the rate that worked: most reconnects are the same unit.
                self.baud = self.good
            self._window = None
            self.locked = False
            return None
        window = self._window
        if window is None:
            self._window = _Window(stats, now)
            return None
        nbytes, frames = window.counts(stats)
        elapsed = now - window.start
        if self.locked:
            return self._watch_locked(now, stats)
        if frames >= self.lock_frames:
            self.locked = True
            self.good = self.baud
            self._silent_since = _Window(stats, now)
            return LineNote(
                f"NAV frames at {self.baud} baud; set serial.baud = {self.baud} to skip the search"
            )
        gave_its_chance = (frames == 0 and nbytes >= self.proof_bytes) or (
            elapsed >= self.dwell and nbytes > 0 and (frames == 0 or elapsed >= 3 * self.dwell)
        )
        if not gave_its_chance:
            return None
        old = self.baud
        self.baud = self._next()
        self.switches += 1
        self._window = _Window(stats, now)
        return LineNote(f"no NAV frames at {old} baud, trying {self.baud}")

    def _watch_locked(self, now: float, stats: DecoderStats) -> LineNote | None:
        assert self._silent_since is not None
        nbytes, frames = self._silent_since.counts(stats)
        if frames:
            self._silent_since = _Window(stats, now)
            return None
        if now - self._silent_since.start < WRONG_BAUD_WINDOW or nbytes < WRONG_BAUD_MIN_BYTES:
            return None
        # Garbage where frames were: the unit changed its rate. Hunt again, from the next one.
        self.locked = False
        old = self.baud
        self.baud = self._next()
        self.switches += 1
        self._window = _Window(stats, now)
        return LineNote(
            f"NAV frames stopped at {old} baud (only garbage); trying {self.baud}", warning=True
        )
