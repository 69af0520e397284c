"""The UDP adapter: MAVLink endpoints.

``udp:HOST:PORT`` sends every message to HOST:PORT, where a ground station listens (MAVProxy's
``--out udp:``, mavlink-router's Normal mode), and reads whatever comes back to its own port.
``udpin:HOST:PORT`` binds HOST:PORT and sends to every peer it has heard from within the peer
timeout (mavlink-router's Server mode, pymavlink's ``udpin:``): nothing goes out until a ground
station has sent something, typically its HEARTBEAT.

Every datagram received is handed over raw; parsing MAVLink is the bridge's business, and so is
saying who is a peer (:meth:`UdpLink.heard`): only a sender of a valid MAVLink packet, so a
stray or hostile byte gets nothing back. A udpin endpoint sends to at most ``max_peers`` of them;
a new one beyond that drops the one heard from longest ago (counted in ``peers_dropped``).
Arrivals and departures are logged one line each while few, in summaries under a flood
(log_summary.py): each new peer costs a datagram per message sent, not a log line too.
"""

from __future__ import annotations

import asyncio
import logging
import socket
from collections import OrderedDict
from collections.abc import Callable

from navbridge.addresses import Endpoint
from navbridge.log_summary import LogSummary
from navbridge.mavlink.signing import SignedParser, robust_parser

log = logging.getLogger("navbridge.udp")

Address = tuple  # (host, port) or (host, port, flowinfo, scope_id)


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, owner: UdpLink) -> None:
        self._owner = owner

    def datagram_received(self, data: bytes, addr: Address) -> None:
        self._owner._received(data, addr)

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable while nobody listens on a udp: target: normal, not news.
        self._owner.send_errors += 1


class UdpLink:
    """One MAVLink endpoint; ``send`` never blocks."""

    stream = False  # whole packets in each datagram (adapters/endpoints.py: Link)

    def __init__(
        self,
        endpoint: Endpoint,
        on_datagram: Callable[[bytes, UdpLink, Address], None],
        clock: Callable[[], float],
        peer_timeout: float = 10.0,
        max_peers: int = 16,
        new_parser: Callable[[], SignedParser] = robust_parser,
    ) -> None:
        self.endpoint = endpoint
        self._on_datagram = on_datagram
        self._parser = new_parser()  # one for every datagram: none holds part of a packet
        self._clock = clock
        self.peer_timeout = peer_timeout
        self.max_peers = max_peers
        self._transport: asyncio.DatagramTransport | None = None
        self._sock: socket.socket | None = None
        # udpin: peer -> when last heard, the one heard from longest ago first.
        self._peers: OrderedDict[Address, float] = OrderedDict()
        self._target: Address | None = None
        self.datagrams_in = 0
        self.datagrams_out = 0
        self.send_errors = 0
        self.peers_dropped = 0  # peers dropped for a new one, max_peers being reached
        self.too_slow = 0  # never: a datagram is sent or lost, it waits for nobody
        self._arrivals = LogSummary(
            log,
            logging.INFO,
            lambda count, seconds: (
                f"{endpoint}: {count} more new peers in the last {seconds:.0f} s; sending to "
                f"{len(self._peers)} (max_peers {max_peers}), {self.peers_dropped} dropped so far"
            ),
        )
        self._departures = LogSummary(
            log,
            logging.INFO,
            lambda count, seconds: (
                f"{endpoint}: {count} more peers dropped or silent, no longer sent to, in the last "
                f"{seconds:.0f} s"
            ),
        )

    async def open(self) -> None:
        """Bind the socket; raises OSError (address in use, bad host) for the caller to report."""
        loop = asyncio.get_running_loop()
        ep = self.endpoint
        infos = await loop.getaddrinfo(ep.host, ep.port, type=socket.SOCK_DGRAM)
        family, _, _, _, address = infos[0]
        sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            sock.setblocking(False)
            if ep.kind == "udpin":
                sock.bind(address)
            else:
                self._target = address
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
                sock.bind(("::", 0) if family == socket.AF_INET6 else ("0.0.0.0", 0))
            transport, _ = await loop.create_datagram_endpoint(lambda: _Protocol(self), sock=sock)
        except BaseException:
            sock.close()
            raise
        # The transport receives; sending is the socket's own sendto (see send).
        self._transport = transport
        self._sock = sock

    async def run(self) -> None:
        """Nothing to keep up: the socket stays bound from open() to close()."""

    def parser_for(self, addr: Address) -> SignedParser:
        return self._parser

    def peers(self) -> list[Address]:
        """Where ``send`` goes now."""
        if self._target is not None:
            return [self._target]
        horizon = self._clock() - self.peer_timeout
        return [addr for addr, heard in self._peers.items() if heard >= horizon]

    def send(self, data: bytes) -> None:
        """``data`` to the target or to each peer, now or never: straight from the socket, not
        through the transport's queue, which a datagram would only wait in to be stale (a
        full send buffer, EAGAIN, loses it as an unreachable port does: counted)."""
        sock = self._sock
        if sock is None:
            return
        if self._target is not None:
            try:
                sock.sendto(data, self._target)
            except OSError:
                self.send_errors += 1
                return
            self.datagrams_out += 1
            return
        if not self._peers:
            return
        horizon = self._clock() - self.peer_timeout
        for addr, heard in list(self._peers.items()):
            if heard < horizon:
                self._forget(addr)
                continue
            try:
                sock.sendto(data, addr)
            except OSError:
                self.send_errors += 1
                continue
            self.datagrams_out += 1

    def heard(self, addr: Address) -> None:
        """A valid MAVLink packet came from ``addr``: on a udpin endpoint, a peer from now on."""
        if self._target is not None:
            return
        now = self._clock()
        peers = self._peers
        if addr in peers:
            peers[addr] = now
            peers.move_to_end(addr)
            return
        if len(peers) >= self.max_peers:
            horizon = now - self.peer_timeout
            for old, heard in list(peers.items()):
                if heard >= horizon:
                    break  # in order of hearing: the rest are newer still
                self._forget(old)
        while len(peers) >= self.max_peers:
            old, _ = peers.popitem(last=False)
            self.peers_dropped += 1
            self._departures.event(
                "%s: peer %s dropped for a new one (max_peers %d)",
                self.endpoint,
                peer_name(old),
                self.max_peers,
            )
        peers[addr] = now
        self._arrivals.event("%s: new peer %s", self.endpoint, peer_name(addr))

    def _forget(self, addr: Address) -> None:
        del self._peers[addr]
        self._departures.event(
            "%s: peer %s silent for %.0f s, no longer sending to it",
            self.endpoint,
            peer_name(addr),
            self.peer_timeout,
        )

    def _received(self, data: bytes, addr: Address) -> None:
        self.datagrams_in += 1
        self._on_datagram(data, self, addr)

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()  # and the socket with it
            self._transport = None
        self._sock = None
        self._arrivals.close()
        self._departures.close()


def peer_name(addr: Address) -> str:
    host, port = addr[0], addr[1]
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
