"""Hostile and odd MAVLink input against the real daemon: nothing crashes, and nothing reaches the
device (the pty) unless it is a valid command for us.

The hostile datagrams come from a second UDP socket, as any host on the link could send them,
to the daemon's own socket; the answers go to the ground station (``gcs``), as they always do.
The one command that writes to the device is MAV_CMD_DO_START_MAG_CAL (0xCC 01 on the wire), so
"nothing reached the device" is checked by reading the pty after commands that, if they had
been taken, would have started a calibration.

MAVLink 1 (decided): a MAVLink 1 COMMAND_LONG is handled like a MAVLink 2 one, and answered
in MAVLink 2, as everything the bridge sends is. pymavlink's parser reads both; a ground station
that speaks MAVLink 1 (pymavlink/MAVProxy without MAVLINK20) switches to 2 when it hears it.
"""

from __future__ import annotations

import os
import random
import socket
import time
from collections.abc import Iterator
from typing import Any

import pytest
from helpers import Streamer, drain, until_flowing, wait_for

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v10 import ardupilotmega as mavlink1
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from navbridge.mavlink.request_limit import SOURCE_BURST, SOURCE_RATE

START_MAG_CAL = 42424
USER_1 = 31000  # answered UNSUPPORTED, touches nothing
START_ON_THE_WIRE = b"\xeb\x90\x07\xcc\x01\x4f\x02"


def packer(version: int = 2, system: int = 255, component: int = 190) -> Any:
    module = mavlink2 if version == 2 else mavlink1
    return module.MAVLink(None, srcSystem=system, srcComponent=component)


def command(cmd: int, target: tuple[int, int] = (1, 1), p1: float = 0.0, **kw: Any) -> bytes:
    """A packed COMMAND_LONG; p2 = 1 for MAG_CAL means "retry on failure", p3 = 1 autosave."""
    mav = packer(**kw)
    module = mavlink2 if kw.get("version", 2) == 2 else mavlink1
    msg = module.MAVLink_command_long_message(*target, cmd, 0, p1, 0, 1, 0, 0, 0, 0)
    return msg.pack(mav)


@pytest.fixture
def daemon(start_daemon, device, gcs) -> Iterator[tuple[Any, Any, socket.socket, Any]]:
    """(daemon, ground station, a stranger's socket aimed at the daemon, its address)."""
    conn, port = gcs
    d = start_daemon("run", "--serial", device.path, "--out", f"udp:127.0.0.1:{port}")
    until_flowing(conn, device)  # the port is open: anything let through would reach the pty
    device.read_available()
    addr = next(iter(conn.clients))
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stranger.connect(addr)
    yield d, conn, stranger, addr
    stranger.close()


def acks(conn: Any, seconds: float = 1.5) -> list[Any]:
    return [m for m in drain(conn, seconds) if m.get_type() == "COMMAND_ACK"]


def still_serving(d: Any, conn: Any, device: Any, stranger: socket.socket) -> None:
    """The daemon is alive, streams frames and answers a valid command."""
    assert d.proc.poll() is None, d.log
    with Streamer(device, roll=0.3):
        wait_for(conn, "ATTITUDE", condition=lambda m: abs(m.roll - 0.3) < 1e-6)
    stranger.send(command(USER_1))
    assert wait_for(conn, "COMMAND_ACK").command == USER_1
    assert "Traceback" not in d.log


def mag_cal_start_bytes(device: Any, seconds: float = 1.0) -> bytes:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        device.read_available()
        time.sleep(0.05)
    return bytes(device.received)


def test_malformed_datagrams(daemon, device) -> None:
    d, conn, stranger, _ = daemon
    rng = random.Random(6)
    good = command(START_MAG_CAL)
    hostile = [b"", b"\xfd", b"\xfe", b"\xfd\xff" + bytes(10)]  # starts with impossible lengths
    hostile += [good[:n] for n in range(1, len(good))]  # every truncation of a real command
    hostile += [bytes(rng.randrange(256) for _ in range(n)) for n in (3, 12, 50, 280, 1400)]
    hostile += [b"\xfd" + bytes(rng.randrange(256) for _ in range(n)) for n in (11, 40, 300)]
    for datagram in hostile:
        stranger.send(datagram)
    assert acks(conn) == []
    assert START_ON_THE_WIRE not in mag_cal_start_bytes(device)
    still_serving(d, conn, device, stranger)


def test_bad_crc_is_never_a_command(daemon, device) -> None:
    d, conn, stranger, _ = daemon
    good = bytearray(command(START_MAG_CAL))
    for at in (-1, -2, 10, 14):  # both CRC bytes, and payload bytes the CRC covers
        bad = bytearray(good)
        bad[at] ^= 0x01
        stranger.send(bytes(bad))
    assert acks(conn) == []
    assert START_ON_THE_WIRE not in mag_cal_start_bytes(device)
    still_serving(d, conn, device, stranger)


def test_mavlink1_command_is_handled(daemon, device) -> None:
    _, conn, stranger, _ = daemon
    stranger.send(command(USER_1, version=1))
    ack = wait_for(conn, "COMMAND_ACK")
    assert ack.command == USER_1 and ack.result == 3  # UNSUPPORTED
    assert ack.get_msgbuf()[0] == 0xFD  # answered in MAVLink 2
    stranger.send(command(START_MAG_CAL, target=(1, 0), version=1))
    assert wait_for(conn, "COMMAND_ACK").result == 0
    assert START_ON_THE_WIRE in mag_cal_start_bytes(device, 3.0)


def test_unknown_message_ids_are_skipped_and_what_follows_is_read(daemon, device) -> None:
    d, conn, stranger, _ = daemon
    # A well-formed MAVLink 2 frame of a message id no dialect has (its CRC cannot be checked),
    # then a real command in the same datagram, as a router bundling packets sends them.
    unknown = b"\xfd\x04\x00\x00\x07\xff\xbe\xef\xbe\xad" + b"\x01\x02\x03\x04" + b"\x00\x00"
    stranger.send(unknown * 3 + command(USER_1))
    got = acks(conn)
    assert [a.command for a in got] == [USER_1]
    still_serving(d, conn, device, stranger)


def test_oversize_datagrams(daemon, device) -> None:
    d, conn, stranger, _ = daemon
    rng = random.Random(9)
    stranger.send(bytes(rng.randrange(256) for _ in range(65507)))  # the largest UDP payload
    # The largest datagram full of valid commands: answered only up to the request limit.
    packet = command(USER_1)
    stranger.send(packet * (65507 // len(packet)))
    got = acks(conn, 2.0)
    assert 0 < len(got) <= SOURCE_BURST + 2 * SOURCE_RATE + 1
    assert START_ON_THE_WIRE not in mag_cal_start_bytes(device)
    still_serving(d, conn, device, stranger)


def test_a_flood_of_commands_is_rate_limited_and_starves_no_one(daemon, device) -> None:
    d, conn, stranger, _ = daemon
    packet = command(USER_1)
    start = time.monotonic()
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other.connect(stranger.getpeername())
    with Streamer(device, rate=50.0, roll=0.2):
        # Paced in bursts of 100: an unpaced flood overflows the daemon's socket buffer in the
        # kernel, which drops datagrams of every sender alike before the bridge sees them.
        for burst in range(20):
            for _ in range(100):
                stranger.send(packet)
            if burst == 10:
                # A second ground station, on another port, is still answered mid-flood.
                other.send(command(USER_1 + 1, system=254))
            time.sleep(0.01)
        messages = drain(conn, 2.0)
    other.close()
    elapsed = time.monotonic() - start
    got = [m for m in messages if m.get_type() == "COMMAND_ACK"]
    flood = [a for a in got if a.command == USER_1]
    # The bound grows with the time the flood took to send, never with the number sent.
    assert 0 < len(flood) <= SOURCE_BURST + SOURCE_RATE * elapsed + 1
    assert any(a.command == USER_1 + 1 for a in got)
    frames = [m for m in messages if m.get_type() == "ATTITUDE"]
    assert len(frames) >= 25  # frames kept flowing through the flood
    still_serving(d, conn, device, stranger)


@pytest.mark.parametrize(
    ("target", "source"),
    [
        ((7, 1), (255, 190)),  # another system
        ((1, 99), (255, 190)),  # another component of ours
        ((1, 1), (1, 1)),  # our own identity, spoofed (or our own echo through a router)
        ((0, 0), (1, 1)),  # a broadcast "from us"
    ],
)
def test_commands_not_for_us_never_reach_the_device(daemon, device, target, source) -> None:
    d, conn, stranger, _ = daemon
    stranger.send(command(START_MAG_CAL, target=target, system=source[0], component=source[1]))
    assert acks(conn) == []
    assert START_ON_THE_WIRE not in mag_cal_start_bytes(device)
    still_serving(d, conn, device, stranger)
