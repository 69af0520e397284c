"""How the frames arrive: the serial port opening and lost and the device's silence, found by
the device watch's ticks (core/device_watch.py) with their STATUSTEXTs, and the frame rate
(docs/mavlink-mapping.md, "STATUSTEXT, the link and silence")."""

from __future__ import annotations

import math

from navbridge.mavlink.dialect import MAVLinkMessage
from navbridge.mavlink.statustext import CRITICAL, NOTICE, statustext

# The frame rate: the frames after the one that opened a window of at least RATE_WINDOW, over
# the time from that frame to the one that closes it. Counting the frames between two moments
# instead counts N or N ± 1 by where the moments fall among the frames (a 10 Hz stream read 9 or
# 11 Hz). With no frame for RATE_IDLE (ticks tell) the rate is 0.
RATE_WINDOW = 1.0
RATE_IDLE = 2.0


class FrameRate:
    """Frames per second over the latest RATE_WINDOW."""

    __slots__ = ("_frames", "_start", "hz")

    def __init__(self) -> None:
        self.hz = 0.0
        self._start: float | None = None  # the frame that opened the window
        self._frames = 0  # frames since then

    def count(self, now: float) -> None:
        """A frame at ``now``."""
        start = self._start
        if start is None:  # the first frame, or the first after a silence: it opens the window
            self._start, self._frames = now, 0
            return
        self._frames += 1
        if now - start >= RATE_WINDOW:
            self.hz = self._frames / (now - start)
            self._start, self._frames = now, 0

    def idle(self) -> None:
        """No frame for RATE_IDLE."""
        self.hz = 0.0
        self._start = None


# The frames are counted over this long to tell whether they come often enough for a stream
# that needs them to (core/streams.py, frames_needed_hz): one frame more or less in 5 s is 4 %
# at 5 Hz, so a unit at a stream's floor is not misread as below it.
FLOOR_WINDOW = 5.0


class FrameFloor:
    """The frame rate over FLOOR_WINDOW against what a stream needs: news only when the frames
    fall short of it, and when they are enough again."""

    __slots__ = ("_frames", "_start", "short")

    def __init__(self) -> None:
        self._start: float | None = None
        self._frames = 0  # the frames seen by ``_start``
        self.short = False  # the frames fell short, and have not been enough since

    def restart(self) -> None:
        """Count afresh: after a silence the frames of before say nothing of the next ones."""
        self._start = None

    def look(self, now: float, frames: int, need_hz: float) -> float | None:
        """The rate of a window that closes at ``now`` when it changes ``short``, else None;
        ``frames``: every frame seen so far."""
        start = self._start
        if start is None:
            self._start, self._frames = now, frames
            return None
        if now - start < FLOOR_WINDOW:
            return None
        hz = (frames - self._frames) / (now - start)
        self._start, self._frames = now, frames
        if (hz < need_hz) is self.short:
            return None
        self.short = not self.short
        return hz


class Silence:
    """The serial port and the device's silence, as ticks find them."""

    __slots__ = ("_ref", "_tick", "connected", "port_opened", "silence_reported", "silent_timeout")

    def __init__(self, silent_timeout: float, boot_time: float) -> None:
        self.silent_timeout = silent_timeout
        self.connected = True
        # Whether the port has been seen open: one that never was cannot be lost, only awaited.
        self.port_opened = False
        self.silence_reported = False
        self._ref = boot_time  # silence is counted from here or the last frame
        self._tick = boot_time  # the latest tick

    def silence_since(self, last_frame_at: float | None) -> float:
        """Silence is counted from the latest frame, or from the port's opening if later."""
        return self._ref if last_frame_at is None else max(self._ref, last_frame_at)

    def tick(
        self,
        now: float,
        connected: bool,
        last_frame_at: float | None,
        heard: bool,
        out: list[MAVLinkMessage],
    ) -> bool:
        """The STATUSTEXTs of the port and of silence at ``now`` (``heard``: a frame has come);
        True when the device is to be taken as silent from now on."""
        self._tick = now
        silent = False
        if connected != self.connected:
            silent = self._on_connection_change(connected, now, heard, out)
        if connected:
            self.port_opened = True
        timeout = self.silent_timeout
        if (
            connected
            and not self.silence_reported
            and now - self.silence_since(last_frame_at) >= timeout
        ):
            self.silence_reported = True
            silent = True
            out.append(statustext(f"NAV: no data from device for {timeout:g} s", CRITICAL))
        return silent

    def resume(self, out: list[MAVLinkMessage]) -> None:
        """The first frame after a silence (or after a reconnection)."""
        if self.silence_reported:
            out.append(statustext("NAV: receiving device data", NOTICE))
        self.silence_reported = False

    def next_due(self, last_frame_at: float | None) -> float:
        """While the port is open, the moment the device counts as silent; while it is silent,
        a look every ``silent_timeout``: the frame that ends a silence wakes nobody, and if the
        device stops again its silence must still be reported on time (the look finds the new
        deadline). inf while the port is closed."""
        if not self.connected:
            return math.inf
        if not self.silence_reported:
            return self.silence_since(last_frame_at) + self.silent_timeout
        return self._tick + self.silent_timeout

    def _on_connection_change(
        self, connected: bool, now: float, heard: bool, out: list[MAVLinkMessage]
    ) -> bool:
        self.connected = connected
        if connected:
            # Give the device silent_timeout from now to start talking before calling it silent.
            self._ref = now
            self.silence_reported = False
            out.append(statustext("NAV: serial port open", NOTICE))
            return False
        self.silence_reported = True  # the port's loss says it all
        # A frame came through it, so it was open even if no tick saw it so.
        if self.port_opened or heard:
            out.append(statustext("NAV: serial port lost", CRITICAL))
        return True
