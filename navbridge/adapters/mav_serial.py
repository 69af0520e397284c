"""A MAVLink endpoint on a serial line: ``serial:PATH:BAUD`` or ``serial:PATH:BAUD:rtscts``
(an autopilot's TELEM port, a telemetry radio; docs/ground-stations.md).

The line is kept as the NAV port is, by a SerialPort of its own (adapters/serial.py): a device
that is not there at start, or goes, is waited for and opened again every ``[serial]
reconnect_interval``, said once in the log, and locked while open. Writes never wait: what the
line has not taken waits, at most what it carries in :data:`QUEUE_SECONDS` at its rate; a
write beyond that is dropped whole (never part of a packet) and counted in ``send_errors``, so
a line too slow for the stream loses messages, and the real-time path nothing.

What comes back is a byte stream: a packet may be split across reads, so the endpoint's parser
keeps a partial packet from one read to the next, and starts afresh at each opening.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

from navbridge.adapters.serial import SerialPort
from navbridge.adapters.udp import Address
from navbridge.addresses import SerialEndpoint
from navbridge.log_summary import LogSummary
from navbridge.mavlink.packer import DATAGRAM_LIMIT
from navbridge.mavlink.signing import SignedParser, reset_parser, robust_parser
from navbridge.nav.framing import BITS_PER_BYTE

log = logging.getLogger("navbridge.serial")

# The longest the bytes written may wait for the line; and at least two whole writes wait.
QUEUE_SECONDS = 0.25
MIN_QUEUE = 2 * DATAGRAM_LIMIT


def queue_limit(baud: int) -> int:
    """Bytes that may wait for a line at ``baud``."""
    return max(MIN_QUEUE, int(baud / BITS_PER_BYTE * QUEUE_SECONDS))


class MavSerialLink:
    """One serial MAVLink endpoint; ``send`` never blocks."""

    stream = True  # packets may be split across reads (adapters/endpoints.py: Link)

    def __init__(
        self,
        endpoint: SerialEndpoint,
        on_datagram: Callable[[bytes, MavSerialLink, Address], None],
        reconnect_interval: float = 1.0,
        new_parser: Callable[[], SignedParser] = robust_parser,
    ) -> None:
        self.endpoint = endpoint
        self._on_datagram = on_datagram
        self._parser = new_parser()
        # Where requests come from, for their limit; and the peer's name: "PATH:BAUD".
        self._address: Address = (endpoint.path, endpoint.baud)
        self.line = SerialPort(
            endpoint.path,
            endpoint.baud,
            on_data=self._received,
            on_connected=self._connected,
            reconnect_interval=reconnect_interval,
            rtscts=endpoint.rtscts,
            max_pending_write=queue_limit(endpoint.baud),
        )
        self.datagrams_out = 0
        self.send_errors = 0  # writes dropped: the line did not take what was sent
        self.peers_dropped = 0  # never: the line is the one peer
        self.too_slow = 0
        self._overflows = LogSummary(
            log,
            logging.WARNING,
            lambda count, seconds: (
                f"{endpoint}: {count} more writes dropped in the last {seconds:.0f} s: the line "
                "does not take what is sent (a higher baud, flow control, or lower rates)"
            ),
            first=1,
        )

    async def open(self) -> None:
        """Nothing to open now: run() waits for the line, as for the NAV port."""

    async def run(self) -> None:
        await self.line.run()

    def send(self, data: bytes) -> None:
        line = self.line
        if not line.connected:
            return
        if line.write(data):
            self.datagrams_out += 1
            return
        self.send_errors += 1
        self._overflows.event(
            "%s: a write dropped: %d bytes already wait for the line (%d baud)",
            self.endpoint,
            line.max_pending_write,
            line.baud,
        )

    def peers(self) -> list[Address]:
        return [self._address] if self.line.connected else []

    def heard(self, addr: Address) -> None:
        """The line is the peer, heard or not."""

    def parser_for(self, addr: Address) -> SignedParser:
        return self._parser

    def _received(self, data: bytes) -> None:
        self._on_datagram(data, self, self._address)

    def _connected(self, connected: bool) -> None:
        if connected:
            reset_parser(self._parser)  # a packet begun before the line went is not continued

    def close(self) -> None:
        """The line closes with run()'s end; what is left to say is said."""
        self._overflows.close()
