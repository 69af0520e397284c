"""The MAVLink endpoints of ``mavlink.endpoints``, whatever carries them: UDP (adapters/udp.py),
TCP (adapters/tcp.py) or a serial line (adapters/mav_serial.py).

Each is a :class:`Link` to the bridge. It is sent the same bytes as every other endpoint
(``send`` never waits), hands what it reads to the bridge's MAVLink input with the parser that
goes with it (``parser_for``: a stream's keeps a packet split across reads; ``stream`` says
which), and is told who sent a valid packet (``heard``: a udpin peer, a tcpin client).
``open`` binds what is bound at start (an address in use stops the start); ``run`` keeps up
what comes and goes (a TCP server to connect to, a serial line), until cancelled.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

from navbridge.adapters.mav_serial import MavSerialLink
from navbridge.adapters.tcp import TcpClient, TcpServer
from navbridge.adapters.udp import Address, UdpLink, peer_name
from navbridge.addresses import MavEndpoint, SerialEndpoint
from navbridge.config import MavlinkConfig
from navbridge.core.state import EndpointState
from navbridge.mavlink.signing import SignedParser


class Link(Protocol):
    @property
    def endpoint(self) -> MavEndpoint: ...  # read-only: each kind of link has its own kind

    stream: bool  # bytes that arrive as a stream, not datagrams of whole packets
    datagrams_out: int
    send_errors: int
    peers_dropped: int  # peers (tcpin clients) dropped for a new one, max_peers being reached
    too_slow: int  # connections closed for not reading

    async def open(self) -> None: ...
    async def run(self) -> None: ...
    def send(self, data: bytes) -> None: ...
    def peers(self) -> list[Address]: ...
    def heard(self, addr: Address) -> None: ...
    def parser_for(self, addr: Address) -> SignedParser | None: ...
    def close(self) -> None: ...


def make_link(
    endpoint: MavEndpoint,
    on_datagram: Callable[[bytes, Any, Address], None],
    new_parser: Callable[[], SignedParser],
    clock: Callable[[], float],
    mav: MavlinkConfig,
    reconnect_interval: float,
) -> Link:
    """The link of ``endpoint``, not open yet; ``reconnect_interval``: the NAV port's, which a
    serial endpoint's line shares."""
    if isinstance(endpoint, SerialEndpoint):
        return MavSerialLink(endpoint, on_datagram, reconnect_interval, new_parser)
    if endpoint.kind == "tcp":
        return TcpClient(endpoint, on_datagram, clock, new_parser)
    if endpoint.kind == "tcpin":
        return TcpServer(endpoint, on_datagram, clock, mav.max_peers, new_parser)
    return UdpLink(endpoint, on_datagram, clock, mav.peer_timeout, mav.max_peers, new_parser)


def endpoint_state(link: Link) -> EndpointState:
    """What the snapshot (core/state.py) says of ``link``."""
    peers = link.peers()
    return EndpointState(
        str(link.endpoint),
        link.datagrams_out,
        link.send_errors,
        len(peers),
        link.peers_dropped,
        tuple(peer_name(peer) for peer in peers),
        link.too_slow,
    )
