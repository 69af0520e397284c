"""The vertical-mode attitude through the real daemon: a pty sending 134-byte frames, pymavlink
as the ground station on real UDP, for each ``device.attitude_base``."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import pytest
from helpers import PRIMARY, RATES, TAIL_SITTER, VERTICAL, Streamer, wait_for, write_config

from navbridge.mavlink.units import euler_to_quaternion

FIELDS = TAIL_SITTER
WANTED = ("ATTITUDE", "ATTITUDE_QUATERNION", "AHRS2", "VFR_HUD", "GLOBAL_POSITION_INT")


def run(start_daemon, tmp_path: Path, device, port: int, conn: Any, base: str):
    config = write_config(
        tmp_path,
        f'[device]\nattitude_base = "{base}"\n[mavlink.rates]\nattitude_quaternion = "frame"\n',
    )
    daemon = start_daemon(
        "run", "--config", str(config), "--serial", device.path, "--out", f"udp:127.0.0.1:{port}"
    )
    # Up before anything is streamed: a pty nobody reads fills, and its writer blocks.
    wait_for(conn, "HEARTBEAT")
    return daemon


def receive(conn: Any, types: tuple[str, ...], timeout: float = 15.0) -> dict[str, Any]:
    """The first message of each of ``types``."""
    got: dict[str, Any] = {}
    deadline = time.monotonic() + timeout
    while len(got) < len(types):
        assert time.monotonic() < deadline, f"only {sorted(got)} of {types} within {timeout} s"
        msg = conn.recv_match(type=list(types), blocking=True, timeout=0.5)
        if msg is not None:
            got.setdefault(msg.get_type(), msg)
    return got


def euler(msg: Any) -> tuple[float, float, float]:
    return (msg.roll, msg.pitch, msg.yaw)


def same_rotation(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    return abs(sum(x * y for x, y in zip(a, b, strict=True))) == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize(
    ("base", "reported", "other"), [("primary", PRIMARY, VERTICAL), ("vertical", VERTICAL, PRIMARY)]
)
def test_134_byte_frames_reach_the_ground_station_in_the_chosen_base(
    start_daemon, device, gcs, tmp_path, base, reported, other
):
    conn, port = gcs
    daemon = run(start_daemon, tmp_path, device, port, conn, base)
    with Streamer(device, rate=50, length=134, **FIELDS):
        got = receive(conn, WANTED)
    att = got["ATTITUDE"]
    assert euler(att) == pytest.approx(reported, abs=1e-6)
    quat = got["ATTITUDE_QUATERNION"]
    assert same_rotation((quat.q1, quat.q2, quat.q3, quat.q4), euler_to_quaternion(*reported))
    assert got["VFR_HUD"].heading == round(math.degrees(reported[2])) % 360
    assert got["GLOBAL_POSITION_INT"].hdg == round(math.degrees(reported[2]) * 100) % 36000
    ahrs2 = got["AHRS2"]
    assert euler(ahrs2) == pytest.approx(other, abs=1e-6)
    assert (ahrs2.lat, ahrs2.lng) == (
        got["GLOBAL_POSITION_INT"].lat,
        got["GLOBAL_POSITION_INT"].lon,
    )
    p, q, r = RATES
    # The hover base's axes are the unit's z, y and -x.
    rates = (p, q, r) if base == "primary" else (r, q, -p)
    assert (att.rollspeed, att.pitchspeed, att.yawspeed) == pytest.approx(rates, abs=1e-6)
    if base == "vertical":
        assert "ATTITUDE reports the vertical base, AHRS2 the primary" in daemon.log


def test_vertical_base_without_vertical_frames_falls_back_and_says_so(
    start_daemon, device, gcs, tmp_path
):
    conn, port = gcs
    daemon = run(start_daemon, tmp_path, device, port, conn, "vertical")
    with Streamer(device, rate=50, length=122, **FIELDS):
        text = wait_for(conn, "STATUSTEXT", 15.0, lambda m: "vertical" in m.text)
        assert text.text == "NAV: no vertical attitude; ATTITUDE is primary"
        assert text.severity == 4  # MAV_SEVERITY_WARNING
        # Sixty frames' ATTITUDE (over a second: AHRS2 would be due at 5 Hz), no AHRS2.
        seen: list[Any] = []
        while sum(m.get_type() == "ATTITUDE" for m in seen) < 60:
            msg = conn.recv_match(
                type=["ATTITUDE", "AHRS2", "STATUSTEXT"], blocking=True, timeout=5
            )
            assert msg is not None
            seen.append(msg)
        assert euler(seen[-1]) == pytest.approx(PRIMARY, abs=1e-6)
        assert not [m for m in seen if m.get_type() == "AHRS2"]
        assert not [m for m in seen if m.get_type() == "STATUSTEXT" and "vertical" in m.text]
        deadline = time.monotonic() + 10
        line = "attitude: the frames carry no vertical attitude"
        while line not in daemon.log:
            assert time.monotonic() < deadline, daemon.log
            time.sleep(0.1)
    assert daemon.log.count(line) == 1
