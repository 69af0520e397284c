"""The real daemon on a real pseudo-terminal, pymavlink as the ground station on real UDP.

Each test writes NAV frames of known values into the pty and checks what a ground station
receives, in the units of the MAVLink definitions.
"""

from __future__ import annotations

import itertools
import math
import random
import signal
import threading
import time

import pytest
from helpers import (
    Streamer,
    drain,
    isclose,
    latest,
    nav_bytes,
    until_flowing,
    wait_for,
)

from navbridge.nav.frames import DECIDEG, DEG

MAV_STATE_BOOT = 1
MAV_STATE_ACTIVE = 4
MAV_STATE_CRITICAL = 5


def run(start_daemon, device, port, *extra):
    return start_daemon("run", "--serial", device.path, "--out", f"udp:127.0.0.1:{port}", *extra)


def stream(device, count=1, rate=50.0, **fields):
    for _ in range(count):
        device.write(nav_bytes(**fields))
        time.sleep(1.0 / rate)


def test_known_frame_becomes_mavlink_in_mapping_units(start_daemon, device, gcs):
    conn, port = gcs
    run(start_daemon, device, port)
    wait_for(conn, "HEARTBEAT")
    frame = dict(
        roll=-0.1,
        pitch=0.05,
        yaw=-2.5,
        roll_rate=-0.02,
        pitch_rate=0.01,
        yaw_rate=0.03,
        lat=-33.8567844,
        lon=-151.2152967,
        alt=-12.34,
        alt_gps=-12.5,
        velocity_n=3.0,
        velocity_e=-4.0,
        velocity_d=0.5,
        yaw_gps=-170.0 * DEG,
        satellite_num=11,
        hdop=0.87,
        vdop=1.23,
        gps_status=3,
        GPS_vn=3.0,
        GPS_ve=-4.0,
    )
    until_flowing(conn, device, **frame)
    with Streamer(device, **frame):
        messages = drain(conn, 1.5)
    got = latest(messages)
    att = got["ATTITUDE"]
    assert isclose(att.roll, -0.1) and isclose(att.pitch, 0.05) and isclose(att.yaw, -2.5)
    assert isclose(att.rollspeed, -0.02) and isclose(att.yawspeed, 0.03)
    gpi = got["GLOBAL_POSITION_INT"]
    assert gpi.lat == -338567844 and gpi.lon == -1512152967
    assert gpi.alt == -12340  # mm, below sea level
    assert (gpi.vx, gpi.vy, gpi.vz) == (300, -400, 50)  # cm/s
    assert gpi.hdg == round(math.degrees(-2.5) % 360 * 100)  # cdeg 0..35999
    hud = got["VFR_HUD"]
    assert isclose(hud.groundspeed, 5.0, 1e-4) and isclose(hud.climb, -0.5, 1e-4)
    assert hud.heading == round(math.degrees(-2.5) % 360) % 360
    assert isclose(hud.alt, -12.34, 1e-3)
    raw = got["GPS_RAW_INT"]
    assert raw.fix_type == 3
    assert raw.lat == -338567844 and raw.lon == -1512152967
    assert raw.alt == -12500 and raw.eph == 87 and raw.epv == 123
    assert raw.vel == 500 and raw.cog == 19000 and raw.satellites_visible == 11
    hb = got["HEARTBEAT"]
    # Every packet takes the next sequence number: a ground station counts no loss.
    seqs = [m.get_seq() for m in messages]
    assert all((b - a) % 256 == 1 for a, b in itertools.pairwise(seqs)), seqs[:20]
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
    assert hb.autopilot == 0  # MAV_AUTOPILOT_GENERIC
    assert hb.system_status == MAV_STATE_ACTIVE


@pytest.mark.parametrize("fix", range(7))
def test_each_fix_type_reaches_gps_raw_int(start_daemon, device, gcs, fix):
    conn, port = gcs
    run(start_daemon, device, port)
    wait_for(conn, "HEARTBEAT")
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        stream(device, count=5, gps_status=fix, satellite_num=fix * 2)
        msg = conn.recv_match(type="GPS_RAW_INT", blocking=True, timeout=0.2)
        if msg is not None and msg.fix_type == fix:
            assert msg.satellites_visible == fix * 2
            return
    pytest.fail(f"no GPS_RAW_INT with fix_type {fix}")


def test_dual_antenna_heading_reaches_gps_raw_int_yaw(start_daemon, device, gcs):
    conn, port = gcs
    run(start_daemon, device, port)
    until_flowing(conn, device)
    stream(device, count=20, HDT=123.4 * 10 * DECIDEG)
    raw = wait_for(conn, "GPS_RAW_INT", condition=lambda m: m.yaw != 0)
    assert raw.yaw == 12340


def test_values_the_device_can_send_never_stop_the_daemon(start_daemon, device, gcs):
    conn, port = gcs
    d = run(start_daemon, device, port)
    until_flowing(conn, device)
    nasty = [math.nan, math.inf, -math.inf, 3.0e38, -3.0e38, 1e-45, 0.0]
    for value in nasty:
        # yaw_gps is degrees on the wire: its largest float is 3e38 degrees, not radians.
        course = value if not math.isfinite(value) else value / 1e3 * DEG
        stream(
            device,
            count=3,
            roll=value,
            pitch=value,
            yaw=value,
            velocity_n=value,
            velocity_e=value,
            velocity_d=value,
            yaw_gps=course,
            GPS_vn=value,
            GPS_ve=value,
        )
    for lat in (-214.7483648, 214.7483647, 0.0):
        stream(
            device,
            count=2,
            lat=lat,
            lon=lat,
            alt=-21474836.48,
            alt_gps=21474836.47,
            hdop=655.35,
            vdop=0.0,
            satellite_num=255,
            gps_status=255,
            state=255,
            temperature=-128,
            HDT=-3276.8 * DEG,
        )
    stream(device, count=5)
    att = wait_for(conn, "ATTITUDE", condition=lambda m: isclose(m.roll, -0.1))
    assert att is not None
    assert d.proc.poll() is None, d.log


def test_every_intact_frame_passes_and_no_damaged_one(start_daemon, device, gcs):
    """A stream mixed with noise, false headers, truncated and corrupted frames.

    Each intact frame carries a unique roll; the set of rolls received is exactly theirs.
    """
    conn, port = gcs
    run(start_daemon, device, port)
    until_flowing(conn, device, roll=0.5)
    rng = random.Random(7)
    sent: set[int] = set()
    chunks = bytearray()
    for k in range(1, 201):
        good = nav_bytes(roll=k * 0.001)
        kind = k % 5
        if kind == 0:
            chunks += bytes(rng.randrange(256) for _ in range(rng.randrange(1, 40)))
        elif kind == 1:
            # A false header claiming a length that swallows the next real frame.
            chunks += b"\xeb\x90\x7a\xd1" + bytes(rng.randrange(256) for _ in range(10))
        elif kind == 2:
            chunks += nav_bytes(roll=-k * 0.001)[: rng.randrange(5, 100)]  # truncated
        elif kind == 3:
            bad = bytearray(nav_bytes(roll=-k * 0.001))
            bad[rng.randrange(4, 118)] ^= 0x5A  # corrupted
            chunks += bad
        chunks += good
        sent.add(k)

    def write_in_pieces() -> None:
        view = memoryview(bytes(chunks))
        while view:
            n = rng.randrange(1, 300)
            device.write(view[:n])
            view = view[n:]
            time.sleep(0.005)

    # Write from a thread while reading, so the ground station's socket never overflows.
    writer = threading.Thread(target=write_in_pieces)
    writer.start()
    # Until every byte is written and every intact frame is back: a damaged frame comes before
    # the intact one after it, so one passed in error is back by then too.
    got: set[int] = set()
    deadline = time.monotonic() + 20
    while (writer.is_alive() or not sent <= got) and time.monotonic() < deadline:
        msg = conn.recv_match(type="ATTITUDE", blocking=True, timeout=0.2)
        if msg is not None:
            got.add(round(msg.roll * 1000))
    writer.join()
    got.discard(500)  # the frames that showed the port open
    assert got == sent


def test_unplug_and_replug_through_a_symlink(start_daemon, device, gcs):
    conn, port = gcs
    d = run(start_daemon, device, port)
    until_flowing(conn, device)
    device.unplug()
    # The daemon lives on, keeps its HEARTBEAT and shows the device missing.
    wait_for(
        conn, "HEARTBEAT", timeout=10, condition=lambda m: m.system_status == MAV_STATE_CRITICAL
    )
    assert d.proc.poll() is None
    device.plug()  # a new pty behind the same path, as udev re-creates the by-id link
    replugged = time.monotonic()
    deadline = replugged + 5.0
    while time.monotonic() < deadline:
        stream(device, count=5, roll=0.321)
        msg = conn.recv_match(type="ATTITUDE", blocking=True, timeout=0.1)
        if msg is not None and isclose(msg.roll, 0.321):
            break
    else:
        pytest.fail("no ATTITUDE within 5 s of the device's return\n" + d.log)
    with Streamer(device):
        wait_for(conn, "HEARTBEAT", condition=lambda m: m.system_status == MAV_STATE_ACTIVE)


def test_start_up_says_the_port_opened_and_no_false_loss(start_daemon, device, gcs):
    """A ground station connected before the daemon starts sees no CRITICAL "lost" for a port
    that had not opened yet; a real unplug afterwards is still reported."""
    conn, port = gcs
    run(start_daemon, device, port)
    texts = []
    wait_for(
        conn,
        "STATUSTEXT",
        condition=lambda m: texts.append((m.severity, m.text)) or "serial port open" in m.text,
    )
    assert all("lost" not in text for _, text in texts), texts
    until_flowing(conn, device)
    device.unplug()
    lost = wait_for(conn, "STATUSTEXT", condition=lambda m: "serial port lost" in m.text)
    assert lost.severity == 2  # MAV_SEVERITY_CRITICAL


def test_port_missing_at_start_is_waited_for(start_daemon, tmp_path, gcs):
    from helpers import PtyDevice

    conn, port = gcs
    link = tmp_path / "later"
    d = start_daemon("run", "--serial", str(link), "--out", f"udp:127.0.0.1:{port}")
    hb = wait_for(conn, "HEARTBEAT", timeout=10)
    assert hb.system_status == MAV_STATE_CRITICAL
    # The daemon says, once, that it waits for the port; then the device appears.
    deadline = time.monotonic() + 10
    while "waiting for" not in d.log and time.monotonic() < deadline:
        time.sleep(0.05)
    assert "waiting for" in d.log
    assert d.proc.poll() is None
    dev = PtyDevice(link)
    try:
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            stream(dev, count=5)
            if conn.recv_match(type="ATTITUDE", blocking=True, timeout=0.1):
                break
        else:
            pytest.fail("no ATTITUDE within 5 s of the device appearing\n" + d.log)
        assert d.log.count("waiting for") == 1  # said once, not once a second
    finally:
        dev.close()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_clean_shutdown_on_signals(start_daemon, device, gcs, sig):
    conn, port = gcs
    d = run(start_daemon, device, port)
    wait_for(conn, "HEARTBEAT")
    assert d.stop(sig) == 0
    assert "Traceback" not in d.log


def test_unknown_command_is_answered_unsupported(start_daemon, device, gcs):
    conn, port = gcs
    run(start_daemon, device, port)
    wait_for(conn, "HEARTBEAT")
    conn.mav.command_long_send(1, 1, 31000, 0, 0, 0, 0, 0, 0, 0, 0)  # MAV_CMD_USER_1
    ack = wait_for(conn, "COMMAND_ACK")
    assert ack.command == 31000 and ack.result == 3  # MAV_RESULT_UNSUPPORTED


def test_commands_for_another_system_are_ignored(start_daemon, device, gcs):
    conn, port = gcs
    run(start_daemon, device, port)
    wait_for(conn, "HEARTBEAT")
    conn.mav.command_long_send(7, 1, 42424, 0, 0, 0, 0, 0, 0, 0, 0)
    conn.mav.command_long_send(1, 1, 31000, 0, 0, 0, 0, 0, 0, 0, 0)
    acks = [m for m in drain(conn, 2.0) if m.get_type() == "COMMAND_ACK"]
    assert [a.command for a in acks] == [31000]
    assert device.read_available() == b""


def test_start_mag_cal_reaches_the_device(start_daemon, device, gcs):
    conn, port = gcs
    run(start_daemon, device, port)
    until_flowing(conn, device)  # the port is open: commands can reach the device
    conn.mav.command_long_send(1, 0, 42424, 0, 0, 0, 1, 0, 0, 0, 0)
    ack = wait_for(conn, "COMMAND_ACK")
    assert ack.command == 42424 and ack.result == 0
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and b"\xeb\x90\x07\xcc\x01\x4f\x02" not in device.received:
        device.read_available()
        time.sleep(0.05)
    assert device.received.startswith(b"\xeb\x90\x07\xcc\x01\x4f\x02")


def test_garbage_mavlink_is_ignored(start_daemon, device, gcs):
    import socket

    conn, port = gcs
    d = run(start_daemon, device, port)
    hb = wait_for(conn, "HEARTBEAT")
    # Reply from a second socket to the daemon's own address, as any host on the link could.
    daemon_addr = next(iter(conn.clients))
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rng = random.Random(3)
    for n in (0, 1, 7, 280, 1500, 65000):
        s.sendto(bytes(rng.randrange(256) for _ in range(n)), daemon_addr)
    s.sendto(b"\xfd\x09" + bytes(30), daemon_addr)  # a MAVLink 2 start with a bad CRC
    s.close()
    assert hb is not None
    wait_for(conn, "HEARTBEAT")
    assert d.proc.poll() is None
    conn.mav.command_long_send(1, 1, 31000, 0, 0, 0, 0, 0, 0, 0, 0)
    assert wait_for(conn, "COMMAND_ACK").command == 31000


def test_udpin_endpoint_answers_the_peer_that_spoke(start_daemon, device, tmp_path):
    import socket

    from helpers import mavutil

    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    start_daemon("run", "--serial", device.path, "--out", f"udpin:127.0.0.1:{port}")
    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255)
    try:
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            conn.mav.heartbeat_send(6, 8, 0, 0, 0)  # a GCS heartbeat makes us a peer
            if conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5):
                break
        else:
            pytest.fail("udpin endpoint never answered")
    finally:
        conn.close()
