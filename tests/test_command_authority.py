"""Who may command the bridge (mavlink.command_sources, signed_only), in process.

Messages are packed and parsed by pymavlink, as they are on the wire.
"""

from __future__ import annotations

import pytest
from helpers import ack_of, command_long, received, vehicle_parts

from navbridge.mavlink.dialect import mavlink

NOW = 1000.0
UNIX = 1_790_000_000.0  # 2026


@pytest.mark.parametrize(
    ("sources", "src_system", "host", "allowed"),
    [
        ((), 255, "203.0.113.9", True),
        ((255,), 255, "203.0.113.9", True),
        ((42,), 255, "127.0.0.1", False),
        (("127.0.0.0/8",), 255, "127.0.0.1", True),
        (("127.0.0.0/8",), 255, "::ffff:127.0.0.1", True),  # a dual-stack socket's IPv4
        (("10.0.0.0/8",), 255, "127.0.0.1", False),
        ((255, "10.0.0.0/8"), 255, "127.0.0.1", False),  # both must hold
        (("fd00::/8",), 255, "fd00::1%eth0", True),
    ],
)
def test_command_sources(sources, src_system, host, allowed) -> None:
    _, h = vehicle_parts(sources=sources)
    msg = received(command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, 148), src=(src_system, 190))
    result = ack_of(h.handle(msg, NOW, UNIX, host))
    assert (result == mavlink.MAV_RESULT_ACCEPTED) is allowed
    assert h.stats.denied == (0 if allowed else 1)
    assert h.authority.stats.source == (0 if allowed else 1)


def test_with_signing_an_unsigned_command_is_denied_even_if_it_got_through() -> None:
    # The parser's callback keeps unsigned commands out; this is the second lock.
    _, h = vehicle_parts(signed_only=True)
    result = ack_of(h.handle(received(command_long(42424, 0, 0, 1)), NOW, UNIX, "127.0.0.1"))
    assert result == mavlink.MAV_RESULT_DENIED and h.authority.stats.unsigned == 1
