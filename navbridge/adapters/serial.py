"""The serial adapter: opens the NAV device, reads it, writes commands, reconnects forever.
(A serial MAVLink endpoint's line is kept by a SerialPort too: adapters/mav_serial.py.)

An unplugged USB adapter is normal life, not an error: the link retries the same path every
``reconnect_interval`` seconds for as long as the daemon runs, and a port that does not exist at
start is the same case. Reading never waits on writing: writes go out without blocking, and
what the device does not take at once waits in a buffer (``_FdWriter``) until it does.

Device paths are opened and configured by pyserial and read on the event loop straight from
their file descriptor; ``socket://`` URLs go through pyserial-asyncio-fast. Other pyserial URLs
(``rfc2217://``, ``loop://``...) have no file descriptor to watch, so they are read by a thread
that hands each chunk to the loop.

Writes are bounded: a device that does not read its input (a wedged unit, a half-open adapter)
would otherwise grow that buffer without limit, one command at a time. Beyond
:data:`MAX_PENDING_WRITE` bytes queued, a write is dropped and counted (``writes_overflowed``);
the ground station gets no answer from the device and retries, as over a lossy link. At a stop,
:meth:`SerialPort.drain` lets the last command (a calibration's cancel) reach the line, for a
bounded time, and then discards what is left, so that a port that takes nothing cannot hold up
the stop.

A device path is locked while it is open (pyserial's ``exclusive``: flock), so a second
navbridge started on the same port waits, saying why, instead of sharing its bytes. A program
that reads the port without locking it (ModemManager probing, a terminal) still takes bytes: a
read that then finds nothing is not an unplug (only a hung-up tty is); it is said once.

A device path is read once per frame, not once per piece of it that a USB adapter hands over:
the port's termios VMIN makes the kernel hold the reader until the frame begun, or a whole
frame, is in (adapters/fd_reader.py); ``[serial] max_latency`` reads it at most that often
instead (:meth:`SerialPort.pace`; docs/service.md, "Reading the port").
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import fcntl
import logging
import os
import struct
import termios
import urllib.parse
from collections.abc import Callable

import serial
import serial_asyncio_fast

from navbridge.adapters.fd_reader import READ_SIZE, FdReader
from navbridge.adapters.low_latency import set_low_latency
from navbridge.config import SerialConfig

log = logging.getLogger("navbridge.serial")

# Bytes queued for the device beyond what the kernel took: ~580 7-byte commands.
MAX_PENDING_WRITE = 4096
# How often drain() looks whether the written bytes have gone.
_DRAIN_POLL = 0.01


class _Protocol(asyncio.Protocol):
    def __init__(self, link: SerialPort) -> None:
        self._link = link
        self.lost: asyncio.Future[Exception | None] = asyncio.get_running_loop().create_future()

    def data_received(self, data: bytes) -> None:
        self._link.received(data)

    def connection_lost(self, exc: Exception | None) -> None:
        if not self.lost.done():
            self.lost.set_result(exc)


class _FdWriter:
    """Non-blocking writes to a device's file descriptor, through a bounded buffer of our own.

    Not the serial transport's ``write``: it calls pyserial's, which with ``write_timeout=0``
    retries EAGAIN in a tight loop (pyserial issue #280) -- so a device that stops taking input
    (flow control, a stuck adapter) would freeze the event loop, and every read with it.
    """

    def __init__(self, loop: asyncio.AbstractEventLoop, fd: int, limit: int) -> None:
        self._loop = loop
        self._fd = fd
        self._limit = limit
        self._buf = bytearray()

    def write(self, data: bytes) -> bool:
        """Write or queue ``data``; False (nothing queued) when the queue would pass the limit."""
        if len(self._buf) + len(data) > self._limit:
            return False
        if self._buf:
            self._buf += data  # behind what is waiting: order is kept
            return True
        try:
            written = os.write(self._fd, data)
        except (BlockingIOError, InterruptedError):
            written = 0
        except OSError:
            return True  # the port is going away; the read side reports it
        if written < len(data):
            self._buf += data[written:]
            self._loop.add_writer(self._fd, self._flush)
        return True

    def _flush(self) -> None:
        try:
            written = os.write(self._fd, self._buf)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            written = len(self._buf)  # as above: drop it, the read side reports the loss
        del self._buf[:written]
        if not self._buf:
            self._loop.remove_writer(self._fd)

    def unsent(self) -> int:
        """Bytes written and not yet on the line: ours, and the kernel's output queue."""
        try:
            queued = struct.unpack("i", fcntl.ioctl(self._fd, termios.TIOCOUTQ, b"\0" * 4))[0]
        except OSError:
            queued = 0  # not a tty (or gone): nothing the kernel still holds for it
        return len(self._buf) + queued

    def discard(self) -> None:
        """Forget what has not gone, ours and the kernel's: a close then cannot wait for it
        (a tty's close waits up to its closing_wait, 30 s, for output that does not drain)."""
        if self._buf:
            self._loop.remove_writer(self._fd)
            self._buf.clear()
        with contextlib.suppress(OSError, termios.error):
            termios.tcflush(self._fd, termios.TCOFLUSH)

    def close(self) -> None:
        if self._buf:
            self._loop.remove_writer(self._fd)
            self._buf.clear()


class SerialPort:
    """The connection to the device, kept open for as long as ``run()`` runs."""

    def __init__(
        self,
        port: str,
        baud: int,
        on_data: Callable[[bytes], None],
        on_connected: Callable[[bool], None] = lambda _: None,
        reconnect_interval: float = 1.0,
        rtscts: bool = False,
        max_pending_write: int = MAX_PENDING_WRITE,
    ) -> None:
        """``rtscts``: RTS/CTS flow control; ``max_pending_write``: bytes queued at most."""
        self.port = port
        self.baud = baud
        self.reconnect_interval = reconnect_interval
        self.rtscts = rtscts
        self.max_pending_write = max_pending_write
        self._on_data = on_data
        self._on_connected = on_connected
        self._write: Callable[[bytes], bool] | None = None
        # The open session's bytes not yet on the line, and how to forget them (drain()).
        self._unsent: Callable[[], int] | None = None
        self._discard: Callable[[], None] = lambda: None
        self._apply_baud: Callable[[int], None] | None = None
        self.connected = False
        self.connects = 0  # successful opens, for status displays
        self.bytes_read = 0
        self.bytes_written = 0
        self.writes_dropped = 0  # commands that found no device to go to
        self.writes_overflowed = 0  # commands dropped because the device does not read
        self.empty_reads = 0  # reads that found their bytes gone (another reader of the port)
        self.shared_logged = False
        # How a device path is read (pace()): the bytes the frame begun still needs, if known.
        self.needed: Callable[[], int] | None = None
        self.low_latency = False
        self.max_latency = 0.0  # seconds

    def pace(self, needed: Callable[[], int], settings: SerialConfig) -> None:
        """Read a device path once per frame: ``needed`` says how many bytes the frame begun
        still needs (FrameDecoder.needed); ``settings``' low_latency and max_latency (ms)."""
        self.needed = needed
        self.low_latency = settings.low_latency
        self.max_latency = settings.max_latency / 1000

    def write(self, data: bytes) -> bool:
        """Queue ``data`` for the device without blocking; False when no device is open."""
        if self._write is None:
            self.writes_dropped += 1
            return False
        if not self._write(data):
            self.writes_overflowed += 1
            return False
        self.bytes_written += len(data)
        return True

    async def drain(self, timeout: float) -> bool:
        """Wait until what was written has gone to the device, for at most ``timeout`` s;
        whether it went. What has not gone by then is discarded: a port that does not take
        its input (a wedged unit, flow control held) must not hold up a stop."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        try:
            while (unsent := self._unsent) is not None and unsent() > 0:
                if loop.time() >= deadline:
                    self._discard()
                    return False
                await asyncio.sleep(_DRAIN_POLL)
        except asyncio.CancelledError:  # a stop in a hurry: nothing more is waited for
            self._discard()
            raise
        return True

    def set_baud(self, baud: int) -> None:
        """Use ``baud`` from now on: on the open port at once, and for every later open."""
        self.baud = baud
        if self._apply_baud is not None:
            try:
                self._apply_baud(baud)
            except (serial.SerialException, OSError, ValueError) as exc:
                log.warning("%s: cannot set %d baud: %s", self.port, baud, _reason(exc))

    def received(self, data: bytes) -> None:
        self.bytes_read += len(data)
        self._on_data(data)

    async def run(self) -> None:
        """Open, read until the device goes away, wait, and open again; until cancelled."""
        waiting_logged = False
        while True:
            try:
                reason = await self._session()
            except (serial.SerialException, OSError, ValueError) as exc:
                # Not there (yet): say so once, then keep trying quietly.
                if not waiting_logged:
                    log.warning("waiting for %s: %s", self.port, _reason(exc))
                    waiting_logged = True
                else:
                    log.debug("still waiting for %s: %s", self.port, _reason(exc))
            else:
                log.warning("lost %s: %s; reconnecting", self.port, reason)
                waiting_logged = False
            await asyncio.sleep(self.reconnect_interval)

    async def _session(self) -> str:
        """One connection from open to loss; returns why it ended."""
        scheme = urllib.parse.urlparse(self.port).scheme
        if scheme == "":
            return await self._session_fd()
        if scheme == "socket":
            return await self._session_asyncio()
        return await self._session_thread()

    async def _session_fd(self) -> str:
        """A device path: pyserial opens and configures it, the loop reads its descriptor.

        Not pyserial-asyncio-fast's transport: it reads through pyserial's ``read``, which adds a
        select() call and its own bookkeeping to every read, of at most 1 KiB; here a read is one
        os.read of whatever has arrived. The reasons a session ends are pyserial's words.
        """
        loop = asyncio.get_running_loop()
        port = await loop.run_in_executor(None, self._open_exclusive)
        lost: asyncio.Future[str] = loop.create_future()
        reader = FdReader(self, loop, port, lost)
        fd_writer = _FdWriter(loop, port.fileno(), self.max_pending_write)
        self._write = fd_writer.write
        self._unsent = fd_writer.unsent
        self._discard = fd_writer.discard
        self._apply_baud = reader.apply_baud
        self._up()
        reader.start()
        try:
            return await lost
        finally:
            reader.close()
            self._down()
            fd_writer.close()
            port.close()

    def _open_exclusive(self) -> serial.Serial:
        """The device, locked (flock) so that a second navbridge, or any program that flocks
        its port as pyserial's exclusive mode does, waits instead of sharing the bytes with us."""
        try:
            port = serial.serial_for_url(
                self.port, baudrate=self.baud, timeout=0, exclusive=True, rtscts=self.rtscts
            )
        except serial.SerialException as exc:
            if "exclusively lock" in str(exc):
                raise serial.SerialException(
                    "in use by another program, which holds its lock (another navbridge?)"
                ) from exc
            raise
        if self.low_latency:
            done = set_low_latency(port.fileno(), self.port)
            if done is not None:
                log.info("%s: %s", self.port, done)
        return port

    async def _session_asyncio(self) -> str:
        loop = asyncio.get_running_loop()
        transport, protocol = await serial_asyncio_fast.create_serial_connection(
            loop, lambda: _Protocol(self), self.port, baudrate=self.baud, timeout=0
        )
        assert isinstance(protocol, _Protocol)

        # socket://: asyncio's own socket transport, whose writes never block.
        def write(data: bytes) -> bool:
            if transport.get_write_buffer_size() + len(data) > self.max_pending_write:
                return False
            transport.write(data)
            return True

        self._write = write
        # What has not gone when drain() gives up goes with the transport's close.
        self._unsent = transport.get_write_buffer_size

        def apply_baud(baud: int) -> None:
            port = transport.serial
            if port is not None:  # None once closed, and _down() drops this before then
                port.baudrate = baud

        self._apply_baud = apply_baud
        self._up()
        try:
            exc = await protocol.lost
        finally:
            self._down()
            transport.close()
        return _reason(exc) if exc else "closed"

    async def _session_thread(self) -> str:
        loop = asyncio.get_running_loop()
        port = await loop.run_in_executor(
            None, lambda: serial.serial_for_url(self.port, baudrate=self.baud, timeout=0.1)
        )
        stop = False

        def reader() -> str:
            while not stop:
                try:
                    data = port.read(READ_SIZE)
                except (serial.SerialException, OSError) as exc:
                    return _reason(exc)
                if data:
                    loop.call_soon_threadsafe(self.received, data)
            return "closed"

        # One writer thread keeps the commands in order and off the event loop.
        writer = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="serial-write")
        pending = [0]  # bytes submitted and not yet written; changed on the loop thread only

        def written(size: int) -> None:
            pending[0] -= size

        def write_out(data: bytes) -> None:
            try:
                port.write(data)
            finally:
                loop.call_soon_threadsafe(written, len(data))

        def write(data: bytes) -> bool:
            if pending[0] + len(data) > self.max_pending_write:
                return False
            pending[0] += len(data)
            writer.submit(write_out, data)
            return True

        def apply_baud(baud: int) -> None:
            port.baudrate = baud

        self._write = write
        # A write stuck in the writer thread cannot be taken back: drain() gives up on it.
        self._unsent = lambda: pending[0]
        self._apply_baud = apply_baud
        self._up()
        try:
            return await loop.run_in_executor(None, reader)
        finally:
            stop = True
            self._down()
            writer.shutdown(wait=False, cancel_futures=True)
            await loop.run_in_executor(None, port.close)

    def _up(self) -> None:
        self.shared_logged = False
        self.connected = True
        self.connects += 1
        log.info("connected to %s at %d baud", self.port, self.baud)
        self._on_connected(True)

    def _down(self) -> None:
        self._write = None
        self._unsent = None
        self._discard = lambda: None
        self._apply_baud = None
        if self.connected:
            self.connected = False
            self._on_connected(False)


def _reason(exc: BaseException | None) -> str:
    if exc is None:
        return "closed"
    text = str(exc) or type(exc).__name__
    # pyserial wraps OSError texts as "[Errno 2] could not open port X: [Errno 2] No such ..."
    return text.split(": ", 1)[-1] if text.startswith("[Errno") else text
