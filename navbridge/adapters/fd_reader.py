"""How a device path is read on the event loop (SerialPort's sessions, adapters/serial.py):
once per frame, however many pieces a USB adapter hands it over in (docs/service.md, "Reading
the port").

The kernel waits for the frame. With termios ``VTIME`` 0 and ``VMIN`` N > 0, Linux's tty layer
(n_tty: USB adapters and ptys alike) polls a port readable only once N bytes are in, and a
non-blocking read still returns whatever is there. So ``VMIN`` is set to the bytes the frame
begun still needs, or to a whole frame's length when none is begun: the loop runs once a frame,
as soon as its last byte is in, with no timer and so no guess of how late the adapter is.
The kernel still wakes the process for each piece to look (n_tty wakes its readers at every
piece and epoll asks it again), but that wake-up goes back to sleep inside epoll_wait: the loop,
the reads and the decoding run once.

Nothing may be held for ever by a count that is never reached: a frame cut off for good, an
answer shorter than the frame awaited while the stream is stopped, bytes taken by another
reader of the port. A fallback read is due when ``VMIN`` bytes, and a margin, should long have
come after the last read; its timer is not moved at each read (that cost more than the read on
the benchmark's machine): when it comes due with reads since, it is due again that long after
the last one, the margin doubled up to a second. A fallback read that finds
nothing reads byte by byte (``VMIN`` 1) until bytes come.

Each VMIN change is a tcsetattr, which the kernel passes to the adapter's driver: one that
takes long three times in a row (a driver that tells its chip) leaves VMIN at 1 for the session.

``[serial] max_latency`` reads on a timer instead, at most that often; ``VMIN`` is then left as
pyserial set it.
"""

from __future__ import annotations

import asyncio
import functools
import logging
import os
import select
import termios
import time
from collections.abc import Callable
from typing import Any, Protocol

import serial

from navbridge.nav.decoder import FROM_DEVICE
from navbridge.nav.framing import BITS_PER_BYTE, HEADER, MIN_FRAME_LENGTH

log = logging.getLogger("navbridge.serial")

# How much one read may return; a 200 Hz stream of 134-byte frames is ~27 kB/s.
READ_SIZE = 4096
# Reads in a row that return nothing from a port that has not hung up (see _read()).
MAX_EMPTY_READS = 1000
# The longest frame the unit sends (NAV with the second attitude): VMIN is never more, whatever
# length a false header claims.
LONGEST_FRAME = max(length for kind in FROM_DEVICE.values() for length in kind.lengths)
_HEADER_0, _HEADER_1 = HEADER
# The event loop's timers wake up to a millisecond late (epoll's timeout is in milliseconds).
_TIMER_GRAIN = 0.001
# n_tty hands a read over in pieces of this many bytes when VMIN is more (kernels 5.11 on): a
# read that returns exactly that much is followed by another.
_TTY_PIECE = 64
# The fallback read's margin beyond VMIN's time on the line, after the last read: at first, and
# at most (doubled each time it comes due with reads since, so that a steady stream meets it
# seldom; back to the first when it finds bytes held).
QUIET_FIRST = 0.010
QUIET_MOST = 1.0
# A VMIN change that takes this long (a driver that sends each termios change to its chip), this
# many times in a row: VMIN is left at 1 for the session (reading as bytes come, as before).
SLOW_TERMIOS = 0.0005
SLOW_TERMIOS_IN_A_ROW = 3


class _PortWatch:
    """The loop's watch of a device's descriptor, turned on and off around ``max_latency``'s
    waits.

    On Linux through an epoll of the port's own, given to the loop once: turning the watch off
    and on is then one epoll_ctl each, where the loop's remove_reader and add_reader cost about
    100 µs a frame more on the benchmark's machine (docs/performance.md, "Reading the port,
    before and after").
    A watch that is off still tells a hang-up (epoll always reports EPOLLHUP and EPOLLERR).
    Elsewhere (kqueue) it is the loop's add_reader and remove_reader.
    """

    def __init__(
        self, loop: asyncio.AbstractEventLoop, fd: int, readable: Callable[[], None]
    ) -> None:
        self._loop = loop
        self._fd = fd
        self._readable = readable
        self._epoll = select.epoll() if hasattr(select, "epoll") else None
        if self._epoll is not None:
            self._epoll.register(fd, 0)
            loop.add_reader(self._epoll.fileno(), readable)
        self._on = False

    def on(self) -> None:
        if self._on:
            return
        if self._epoll is not None:
            self._epoll.modify(self._fd, select.EPOLLIN)
        else:
            self._loop.add_reader(self._fd, self._readable)
        self._on = True

    def off(self) -> None:
        if not self._on:
            return
        if self._epoll is not None:
            self._epoll.modify(self._fd, 0)
        else:
            self._loop.remove_reader(self._fd)
        self._on = False

    def close(self) -> None:
        if self._epoll is not None:
            self._loop.remove_reader(self._epoll.fileno())
            self._epoll.close()
        elif self._on:
            self._loop.remove_reader(self._fd)
        self._on = False


class Owner(Protocol):
    """What a reader takes from its SerialPort (adapters/serial.py), and counts on it."""

    port: str
    baud: int
    max_latency: float
    empty_reads: int
    needed: Callable[[], int] | None
    shared_logged: bool

    def received(self, data: bytes) -> None: ...


class FdReader:
    """One session's reads of a device path's descriptor, each handed to ``owner.received``;
    ``lost`` is given why the session is over. ``start()`` once, ``close()`` at the end."""

    def __init__(
        self,
        owner: Owner,
        loop: asyncio.AbstractEventLoop,
        port: serial.Serial,
        lost: asyncio.Future[str],
    ) -> None:
        self._owner = owner
        self._loop = loop
        self._port = port
        self._fd = port.fileno()
        self._lost = lost
        self._needed = owner.needed
        self._baud = owner.baud
        hold = owner.max_latency
        self._hold = max(hold - _TIMER_GRAIN, _TIMER_GRAIN) if hold else 0.0
        self._empty_reads = 0  # in a row, of a port that has not hung up
        self._timer: asyncio.TimerHandle | None = None
        # The port said it is readable: _pull(polled=True), with no call of ours between.
        self._watch = _PortWatch(loop, self._fd, functools.partial(self._pull, True))
        # VMIN's bookkeeping, when it is ours to set (a paced tty without max_latency): the
        # port's termios (changed in VMIN only), the VMIN set, a whole frame's length as last
        # seen, what the frame begun needed after the last read, the bytes of a next frame's
        # header that read ended with (its length is the third byte), and the fallback's margin.
        self._attrs: list[Any] | None = None
        self._vmin = 0
        self._frame = 0
        self._rest = 0
        self._carry = b""
        self._quiet = QUIET_FIRST
        self._armed = self._last_read = 0.0  # loop times: the fallback armed, the last bytes read
        self._slow = 0  # VMIN changes in a row that took SLOW_TERMIOS or longer
        if self._needed is not None and not self._hold:
            self._attrs = self._termios()

    def _termios(self) -> list[Any] | None:
        try:
            attrs = termios.tcgetattr(self._fd)
        except termios.error:
            return None  # not a tty: read as it announces bytes
        attrs[6][termios.VTIME] = 0
        return attrs

    def start(self) -> None:
        self._set_vmin(1)
        self._watch.on()

    def close(self) -> None:
        self._watch.close()
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None

    def apply_baud(self, baud: int) -> None:
        """pyserial's baud setter writes the port's termios anew (VMIN 0): VMIN again after."""
        self._port.baudrate = baud
        self._baud = baud
        if self._attrs is not None:
            self._attrs = self._termios()
            vmin, self._vmin = self._vmin, 0
            self._set_vmin(vmin)

    # -- the reads ---------------------------------------------------------------------------

    def _woken(self) -> None:
        self._timer = None
        if self._attrs is not None and self._last_read > self._armed:
            # Reads came since it was armed: nothing was held. Due again that long after the
            # last read, and later each time while the port reads (a timer moved at every
            # read costs more than the read on the benchmark's machine).
            self._quiet = min(self._quiet * 2, QUIET_MOST)
            self._arm(self._last_read)
            return
        self._pull(polled=False)

    def _arm(self, since: float) -> None:
        """The fallback read, due when VMIN bytes and the margin should long have come."""
        self._armed = self._loop.time()
        wait = self._vmin * BITS_PER_BYTE / self._baud + self._quiet
        self._timer = self._loop.call_at(since + wait, self._woken)

    def _pull(self, polled: bool) -> None:
        """Read, then choose what makes the next read: ``polled``, the port said it was
        readable (else a timer's read, which may find nothing)."""
        data = self._read(polled)
        if data is None:
            return
        if self._hold:
            # Frames wait up to max_latency and go together; a quiet port (or one with more
            # waiting than a read takes) is watched again.
            if 0 < len(data) < READ_SIZE:
                self._sleep(self._hold)
            else:
                self._watch.on()
            return
        if self._attrs is not None and self._needed is not None:
            self._next(data, self._needed(), polled)

    def _read(self, polled: bool) -> bytes | None:
        """What is there, handed on (b"" for nothing); None when the session is over."""
        fd = self._fd
        try:
            data = os.read(fd, READ_SIZE)
        except (BlockingIOError, InterruptedError):
            data = b""
        except OSError as exc:
            if not self._lost.done():
                self._lost.set_result(f"read failed: {exc}")
            return None
        if len(data) == _TTY_PIECE and self._vmin > _TTY_PIECE:
            # The rest of a read that n_tty handed over in pieces (VMIN over _TTY_PIECE), as
            # much as one read would have returned: a stream that keeps coming (a port behind
            # at a high rate) never holds the loop here, nor makes one read without end.
            pieces = [data]
            size = len(data)
            while size < READ_SIZE:
                try:
                    more = os.read(fd, READ_SIZE - size)
                except OSError:  # nothing more (EAGAIN), or the port is going: the next read says
                    break
                pieces.append(more)
                size += len(more)
                if len(more) != _TTY_PIECE:
                    break
            data = b"".join(pieces)
        if data:
            self._empty_reads = 0
            self._owner.received(data)
            return data
        if polled and not self._empty(fd):
            return None
        return data

    def _empty(self, fd: int) -> bool:
        """A read the port announced found nothing; False when that ends the session.

        A read that finds nothing gives EAGAIN at VMIN > 0, and 0 bytes at pyserial's VMIN 0:
        either way, another reader of the same tty took the bytes the poll announced. A hung-up
        tty (an unplugged adapter) also reads 0 bytes, but also polls as POLLHUP or POLLERR:
        that alone is the device gone. Endless empty reads of a port that never hangs up are a
        loss too, rather than a spinning loop."""
        owner = self._owner
        self._empty_reads += 1
        owner.empty_reads += 1
        if _hung_up(fd) or self._empty_reads > MAX_EMPTY_READS:
            if not self._lost.done():
                self._lost.set_result(
                    "device reports readiness to read but returned no data "
                    "(device disconnected or multiple access on port?)"
                )
            return False
        if not owner.shared_logged:
            # What takes the bytes from under us is another reader of the same tty: the frames
            # it gets are lost to the bridge. Said once per connection.
            owner.shared_logged = True
            log.warning(
                "%s: bytes were taken before they could be read: another program is "
                "reading this port (ModemManager, gpsd, a terminal?); its frames are lost",
                owner.port,
            )
        return True

    # -- VMIN ----------------------------------------------------------------------------------

    def _next(self, data: bytes, rest: int, polled: bool) -> None:
        """VMIN for the next read after ``data`` (``rest``: what the frame begun still needs),
        and the fallback read's time."""
        got = len(data)
        if got:
            # The loop's clock (asyncio's selector loop's time() is time.monotonic()), read
            # without the call of loop.time(): this is once a read.
            self._last_read = time.monotonic()
            if (
                got == self._frame
                and not rest
                and not self._rest
                and not self._carry
                and data[2] == got
                and data[0] == _HEADER_0
                and data[1] == _HEADER_1
            ):
                # The steady state: one whole frame, nothing begun after it. What _learn
                # would find (the frame's length, no carry) is what it found last time.
                if polled and got == self._vmin and self._timer is not None:
                    return  # and VMIN and the fallback stay as they are
            else:
                self._learn(data, rest)
        if rest > 0:
            vmin = min(rest, LONGEST_FRAME)
        elif got or polled:
            vmin = self._frame - len(self._carry) if self._frame else 1
        else:
            # A fallback read that found the port idle: the stream stopped (the next bytes may
            # be a short answer) or another reader takes them; read every byte until bytes come.
            vmin = 1
        if got and not polled:
            self._quiet = QUIET_FIRST  # it held bytes back: look sooner next time
        self._set_vmin(vmin)
        if self._vmin <= 1:
            if self._timer is not None:  # nothing can be held
                self._timer.cancel()
                self._timer = None
        elif self._timer is None:
            self._arm(self._loop.time())

    def _learn(self, data: bytes, rest: int) -> None:
        """Follow the frames through ``data`` by their length bytes, from where the frame begun
        before it ends (``self._rest`` on): a whole frame's length is the last one's, and what
        ends ``data`` short of a length byte is the next frame's header begun (``_carry``).
        Noise stops the walk: then nothing is learned, and the fallback read covers a VMIN
        that is a byte or two too many."""
        buf = self._carry + data if self._carry else data
        pos, end = self._rest, len(buf)
        self._carry = b""
        self._rest = rest
        length = 0
        while pos + 2 < end and buf[pos] == _HEADER_0 and buf[pos + 1] == _HEADER_1:
            length = buf[pos + 2]
            pos += max(length, 1)
        if rest:
            if pos - end != rest:
                return  # the walk and the decoder disagree (noise, a false header)
        elif pos > end or not HEADER.startswith(buf[pos:]):
            return
        else:
            self._carry = bytes(buf[pos:])
        if MIN_FRAME_LENGTH <= length <= LONGEST_FRAME:
            self._frame = length

    def _set_vmin(self, vmin: int) -> None:
        attrs = self._attrs
        if attrs is None or vmin == self._vmin:
            return
        attrs[6][termios.VMIN] = max(1, min(vmin, 255))  # one byte of termios
        started = time.perf_counter()
        try:
            termios.tcsetattr(self._fd, termios.TCSANOW, attrs)
        except termios.error:
            return  # the port is going: the next read says so
        self._vmin = vmin
        # The kernel passes every termios change to the adapter's driver; one that talks to
        # its chip for it, even when only VMIN changed, would hold the loop each time.
        if time.perf_counter() - started < SLOW_TERMIOS:
            self._slow = 0
            return
        self._slow += 1
        if self._slow >= SLOW_TERMIOS_IN_A_ROW and vmin > 1:
            self._set_vmin(1)
            self._attrs = None
            log.info(
                "%s: termios changes are slow here; the port is read as bytes come",
                self._owner.port,
            )

    def _sleep(self, seconds: float) -> None:
        self._watch.off()
        if self._timer is not None:  # a hang-up is told even while not watched
            self._timer.cancel()
        self._timer = self._loop.call_later(seconds, self._woken)


def _hung_up(fd: int) -> bool:
    """Whether ``fd`` polls as hung up or in error (a tty whose device went away)."""
    poller = select.poll()
    poller.register(fd, select.POLLIN)
    return any(
        mask & (select.POLLHUP | select.POLLERR | select.POLLNVAL) for _, mask in poller.poll(0)
    )
