"""The UDP adapter: MAVLink endpoints.

``udp:HOST:PORT`` sends every message to HOST:PORT, where a ground station listens (MAVProxy's
``--out udp:``, mavlink-router's Normal mode), and reads whatever comes back to its own port.
``udpin:HOST:PORT`` binds HOST:PORT and sends to every peer it has heard from within the peer
timeout (mavlink-router's Server mode, pymavlink's ``udpin:``): nothing goes out until a ground
station has sent something, typically its HEARTBEAT.

Every datagram received is handed over raw; parsing MAVLink is the bridge's business.
"""

from __future__ import annotations

import asyncio
import logging
import socket
from collections.abc import Callable

from navbridge.config import Endpoint

log = logging.getLogger("navbridge.udp")

Address = tuple  # (host, port) or (host, port, flowinfo, scope_id)


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, owner: UdpEndpoint) -> None:
        self._owner = owner

    def datagram_received(self, data: bytes, addr: Address) -> None:
        self._owner._received(data, addr)

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable while nobody listens on a udp: target: normal, not news.
        self._owner.send_errors += 1


class UdpEndpoint:
    """One MAVLink endpoint; ``send`` never blocks."""

    def __init__(
        self,
        endpoint: Endpoint,
        on_datagram: Callable[[bytes, UdpEndpoint, Address], None],
        clock: Callable[[], float],
        peer_timeout: float = 10.0,
    ) -> None:
        self.endpoint = endpoint
        self._on_datagram = on_datagram
        self._clock = clock
        self.peer_timeout = peer_timeout
        self._transport: asyncio.DatagramTransport | None = None
        self._peers: dict[Address, float] = {}  # udpin: peer -> when last heard
        self._target: Address | None = None
        self.datagrams_in = 0
        self.datagrams_out = 0
        self.send_errors = 0

    async def open(self) -> None:
        """Bind the socket; raises OSError (address in use, bad host) for the caller to report."""
        loop = asyncio.get_running_loop()
        ep = self.endpoint
        infos = await loop.getaddrinfo(ep.host, ep.port, type=socket.SOCK_DGRAM)
        family, _, _, _, address = infos[0]
        if ep.kind == "udpin":
            transport, _ = await loop.create_datagram_endpoint(
                lambda: _Protocol(self), local_addr=address, family=family
            )
        else:
            self._target = address
            local = ("::", 0) if family == socket.AF_INET6 else ("0.0.0.0", 0)
            transport, _ = await loop.create_datagram_endpoint(
                lambda: _Protocol(self), local_addr=local, family=family, allow_broadcast=True
            )
        self._transport = transport

    @property
    def local_address(self) -> Address | None:
        if self._transport is None:
            return None
        return self._transport.get_extra_info("sockname")

    def peers(self) -> list[Address]:
        """Where ``send`` goes now."""
        if self._target is not None:
            return [self._target]
        horizon = self._clock() - self.peer_timeout
        return [addr for addr, heard in self._peers.items() if heard >= horizon]

    def send(self, data: bytes) -> None:
        transport = self._transport
        if transport is None:
            return
        if self._target is not None:
            transport.sendto(data, self._target)
            self.datagrams_out += 1
            return
        if not self._peers:
            return
        horizon = self._clock() - self.peer_timeout
        for addr, heard in list(self._peers.items()):
            if heard < horizon:
                del self._peers[addr]
                log.info(
                    "%s: peer %s silent for %.0f s, no longer sending to it",
                    self.endpoint,
                    _fmt(addr),
                    self.peer_timeout,
                )
                continue
            transport.sendto(data, addr)
            self.datagrams_out += 1

    def _received(self, data: bytes, addr: Address) -> None:
        self.datagrams_in += 1
        if self._target is None:
            if addr not in self._peers:
                log.info("%s: new peer %s", self.endpoint, _fmt(addr))
            self._peers[addr] = self._clock()
        self._on_datagram(data, self, addr)

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()
            self._transport = None


def _fmt(addr: Address) -> str:
    host, port = addr[0], addr[1]
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
