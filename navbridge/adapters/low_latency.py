"""Low latency on a USB serial adapter that has it (docs/service.md, "Low latency").

An FTDI adapter holds what it has received until its USB packet is full (62 bytes) or its
latency timer runs out, 16 ms by default: the end of every frame then waits up to 16 ms. Two
ways to shorten it, both tried on the port navbridge opens:

- ``ASYNC_LOW_LATENCY`` in the port's ``struct serial_struct`` flags (TIOCGSERIAL/TIOCSSERIAL),
  which any user who may open the port may set; ftdi_sio then sets its latency timer to 1 ms;
- ``/sys/class/tty/<name>/device/latency_timer`` (ftdi_sio's attribute), written 1 when it is
  still above: root's file, so usually a udev rule's job.

Ports without either (a pty, the kernel's generic USB serial drivers such as cp210x or ch341,
which have nothing to shorten) are left as they are, with nothing said.
"""

from __future__ import annotations

import contextlib
import fcntl
import logging
import os
import struct
import termios
from pathlib import Path

log = logging.getLogger("navbridge.serial")

# Linux's values; Python's termios has the ioctls on most builds.
TIOCGSERIAL = getattr(termios, "TIOCGSERIAL", 0x541E)
TIOCSSERIAL = getattr(termios, "TIOCSSERIAL", 0x541F)
ASYNC_LOW_LATENCY = 1 << 13
# struct serial_struct (linux/serial.h): type, line, port, irq, flags, ... ; only flags is used.
SERIAL_STRUCT = struct.Struct("@iiIiiiiiHcciHHPHIL")
_FLAGS = struct.calcsize("@iiIi")  # the offset of flags
LOW_TIMER_MS = 1


def set_low_latency(fd: int, device: str, sysfs: Path = Path("/sys")) -> str | None:
    """Turn on low latency for the open port ``fd`` (the device path ``device``); what was done
    in a few words for the log, or None when nothing was (the port has no such setting, or has
    it on already). Never raises: a port that refuses is left as it is."""
    timer = sysfs / "class" / "tty" / os.path.basename(os.path.realpath(device))
    timer = timer / "device" / "latency_timer"
    before = _read_timer(timer)
    flagged = _set_flag(fd)
    after = _read_timer(timer)
    if after is not None and after > LOW_TIMER_MS:
        # The flag did not shorten it (or could not be set): the attribute, where writable.
        with contextlib.suppress(OSError):
            timer.write_text(f"{LOW_TIMER_MS}\n")
        after = _read_timer(timer)
    if before is not None and after is not None:
        if after < before:
            return f"low latency on (latency timer {before} -> {after} ms)"
        if after > LOW_TIMER_MS:
            log.debug("%s: latency timer %d ms: cannot shorten it", device, after)
        return None
    if flagged:
        # The flag taken, but no timer to show what it did: most drivers ignore it.
        log.debug("%s: ASYNC_LOW_LATENCY set", device)
    return None


def _set_flag(fd: int) -> bool:
    """Set ASYNC_LOW_LATENCY; whether it was newly set (False: already, or the port has no
    serial_struct, as a pty has not)."""
    try:
        raw = bytearray(fcntl.ioctl(fd, TIOCGSERIAL, bytes(SERIAL_STRUCT.size)))
    except OSError:
        return False
    (flags,) = struct.unpack_from("@i", raw, _FLAGS)
    if flags & ASYNC_LOW_LATENCY:
        return False
    struct.pack_into("@i", raw, _FLAGS, flags | ASYNC_LOW_LATENCY)
    try:
        fcntl.ioctl(fd, TIOCSSERIAL, bytes(raw))
    except OSError:
        return False
    return True


def _read_timer(path: Path) -> int | None:
    try:
        return int(path.read_text().strip())
    except (OSError, ValueError):
        return None
