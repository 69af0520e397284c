"""systemd's notify protocol, without a dependency: one datagram per message to $NOTIFY_SOCKET.

``READY=1`` once the endpoints are open, ``WATCHDOG=1`` from the event loop (so a wedged loop
stops the pings and systemd restarts the service), ``STATUS=...`` with the live state for
``systemctl status``, ``STOPPING=1`` on shutdown. Outside systemd (no NOTIFY_SOCKET) every call
does nothing.
"""

from __future__ import annotations

import asyncio
import logging
import os
import socket
from collections.abc import Callable, Mapping

log = logging.getLogger("navbridge.notify")


class Notifier:
    def __init__(self, environ: Mapping[str, str] = os.environ) -> None:
        path = environ.get("NOTIFY_SOCKET", "")
        # "@name" is a socket in the abstract namespace: a leading NUL byte on the wire.
        self._address = "\0" + path[1:] if path.startswith("@") else path
        self._sock: socket.socket | None = None
        if self._address:
            self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
        self.watchdog_interval = _watchdog_interval(environ)

    @property
    def enabled(self) -> bool:
        return self._sock is not None

    def notify(self, message: str) -> bool:
        """Send one notify message ("READY=1", "STATUS=..."); False when it could not go."""
        if self._sock is None:
            return False
        try:
            self._sock.sendto(message.encode(), self._address)
        except OSError as exc:
            log.debug("cannot notify systemd: %s", exc)
            return False
        return True

    def ready(self, status: str) -> None:
        self.notify(f"READY=1\nSTATUS={status}")

    def status(self, status: str) -> None:
        self.notify(f"STATUS={status}")

    def watchdog(self) -> None:
        self.notify("WATCHDOG=1")

    async def run_watchdog(self, interval: float, clock: Callable[[], float]) -> None:
        """WATCHDOG=1 every ``interval`` (half of WatchdogSec), on a drift-free schedule.

        From the event loop on purpose: a wedged loop stops the pings and systemd restarts us.
        """
        due = clock()
        while True:
            self.watchdog()
            now = clock()
            # After a stall: one ping at once, not a burst for every slot that was missed.
            due = max(due + interval, now)
            await asyncio.sleep(due - now)

    def stopping(self) -> None:
        self.notify("STOPPING=1\nSTATUS=stopping")

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None


def _watchdog_interval(environ: Mapping[str, str]) -> float | None:
    """Half of WATCHDOG_USEC in seconds, when the watchdog is meant for this process."""
    usec = environ.get("WATCHDOG_USEC")
    if not usec:
        return None
    pid = environ.get("WATCHDOG_PID")
    if pid and pid != str(os.getpid()):
        return None
    try:
        value = int(usec)
    except ValueError:
        return None
    return value / 2e6 if value > 0 else None
