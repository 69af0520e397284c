"""The bridge as a MAVLink citizen: the real daemon, a real pty device, pymavlink ground stations
on real UDP sockets.

QGroundControl's connection sequence is replayed message by message; parameters and message
intervals are checked by what a ground station then receives (message counts over a few
seconds, with bounds wide enough for a loaded machine and narrow enough to tell the rates
apart); who may command is checked by the ACKs a ground station gets.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from helpers import (
    Daemon,
    PtyDevice,
    Streamer,
    drain,
    ground_station,
    navbridge,
    until_flowing,
    wait_for,
    write_config,
)

from navbridge.mavlink.dialect import mavlink

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
REQUEST_MESSAGE = mavlink.MAV_CMD_REQUEST_MESSAGE
SET_INTERVAL = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
GET_INTERVAL = mavlink.MAV_CMD_GET_MESSAGE_INTERVAL
ATTITUDE = mavlink.MAVLINK_MSG_ID_ATTITUDE
REAL32 = mavlink.MAV_PARAM_TYPE_REAL32


def daemon_config(tmp_path: Path, device: Any, port: int, mavlink_extra: str = "") -> Path:
    return write_config(
        tmp_path,
        f'[serial]\nport = "{device.path}"\n\n'
        f'[mavlink]\nendpoints = ["udp:127.0.0.1:{port}"]\nstate_dir = "{tmp_path}"\n'
        + mavlink_extra,
    )


def start(start_daemon: Any, tmp_path: Path, device: Any, port: int, extra: str = "") -> Any:
    return start_daemon("run", "--config", str(daemon_config(tmp_path, device, port, extra)))


def gcs_heartbeat(conn: Any) -> None:
    conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)


def command(conn: Any, cmd: int, *params: float, timeout: float = 5.0) -> Any:
    """COMMAND_LONG to the bridge (1, 1); its COMMAND_ACK."""
    p = [*params, 0, 0, 0, 0, 0, 0, 0][:7]
    conn.mav.command_long_send(1, 1, cmd, 0, *p)
    return wait_for(conn, "COMMAND_ACK", timeout, lambda m: m.command == cmd)


def all_params(conn: Any, timeout: float = 10.0) -> dict[int, Any]:
    """PARAM_REQUEST_LIST, then PARAM_VALUEs until every index of param_count has arrived."""
    conn.mav.param_request_list_send(1, 0)  # QGroundControl asks MAV_COMP_ID_ALL
    got: dict[int, Any] = {}
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        if msg is None:
            continue
        got[msg.param_index] = msg
        if len(got) == msg.param_count:
            return got
    raise AssertionError(f"only {len(got)} parameters within {timeout} s")


def param_set(conn: Any, name: str, value: float, kind: int = REAL32) -> Any:
    conn.mav.param_set_send(1, 1, name.encode(), value, kind)
    return wait_for(conn, "PARAM_VALUE", 5.0, lambda m: m.param_id == name)


def count(conn: Any, type_: str, seconds: float) -> int:
    return sum(1 for m in drain(conn, seconds) if m.get_type() == type_)


def test_qgroundcontrol_connection_sequence_completes(start_daemon, device, gcs, tmp_path):
    conn, port = gcs
    start(start_daemon, tmp_path, device, port)
    hb = wait_for(conn, "HEARTBEAT")
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
    gcs_heartbeat(conn)

    # 1. AUTOPILOT_VERSION, for real.
    ack = command(conn, REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == ACCEPTED
    assert (ack.target_system, ack.target_component) == (255, 0)
    version = wait_for(conn, "AUTOPILOT_VERSION")
    caps = version.capabilities
    for bit in (
        mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
        mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT,
        mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST,
        mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
    ):
        assert caps & bit
    for bit in (
        mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
        mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE,
        mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY,
    ):
        assert not caps & bit
    assert version.flight_sw_version != 0

    # 2. What QGroundControl asks next and can do without.
    # PROTOCOL_VERSION, COMPONENT_METADATA, AVAILABLE_MODES (not in this dialect).
    for msg_id in (300, 397, 435):
        assert command(conn, REQUEST_MESSAGE, msg_id).result == UNSUPPORTED
    # HOME_POSITION: not yet, with no frame (no fix) so far; asked again later.
    home = command(conn, REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION)
    assert home.result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED

    # 3. Every parameter, with one count and every index once.
    params = all_params(conn)
    counts = {m.param_count for m in params.values()}
    assert len(counts) == 1 and sorted(params) == list(range(counts.pop()))
    names = [m.param_id for m in params.values()]
    assert len(set(names)) == len(names) and all(len(n) <= 16 for n in names)
    by_name = {m.param_id: m for m in params.values()}
    assert by_name["RATE_ATTITUDE"].param_value == -1.0  # "frame": with every device frame
    assert by_name["RATE_GPS_RAW"].param_value == 5.0
    assert {m.param_type for m in params.values()} == {REAL32}
    assert by_name["SYSID_THISMAV"].param_value == 1.0

    # 4. Missions, geofence, rally points: none of each.
    for mission_type in (0, 1, 2):
        conn.mav.mission_request_list_send(1, 1, mission_type)
        count_msg = wait_for(
            conn, "MISSION_COUNT", 5.0, lambda m, t=mission_type: m.mission_type == t
        )
        assert count_msg.count == 0 and count_msg.target_system == 255

    # 5. A re-request of one missed parameter by index, as QGroundControl does.
    conn.mav.param_request_read_send(1, 1, b"", 3)
    again = wait_for(conn, "PARAM_VALUE", 5.0, lambda m: m.param_index == 3)
    assert again.param_id == params[3].param_id


def test_param_set_changes_the_rate_a_ground_station_measures(start_daemon, device, gcs, tmp_path):
    conn, port = gcs
    start(start_daemon, tmp_path, device, port)
    until_flowing(conn, device)
    with Streamer(device, rate=50.0):
        before = count(conn, "ATTITUDE", 2.0)
        echo = param_set(conn, "RATE_ATTITUDE", 2.0)
        assert echo.param_value == 2.0 and echo.param_type == REAL32
        drain(conn, 0.5)
        slow = count(conn, "ATTITUDE", 4.0)
        assert 4 <= slow <= 12, slow  # 2 Hz over 4 s
        assert before > 3 * slow / 2  # every frame (tens a second) before, over 2 s

        assert param_set(conn, "RATE_ATTITUDE", 0.0).param_value == 0.0
        drain(conn, 0.5)
        assert count(conn, "ATTITUDE", 2.0) == 0

        # Out of range: unchanged, and the echo says so.
        assert param_set(conn, "RATE_ATTITUDE", -5.0).param_value == 0.0
        conn.mav.param_request_read_send(1, 1, b"RATE_ATTITUDE", -1)
        assert wait_for(conn, "PARAM_VALUE", 5.0, lambda m: m.param_id == "RATE_ATTITUDE")
        # Read-only: the identity stays what the configuration says.
        assert param_set(conn, "SYSID_THISMAV", 7).param_value == 1.0
        # An integer parameter's round trip: its value is the float.
        assert param_set(conn, "DEV_DUAL_ANTENNA", 1).param_value == 1.0
        conn.mav.param_request_read_send(1, 1, b"DEV_DUAL_ANTENNA", -1)
        read = wait_for(conn, "PARAM_VALUE", 5.0, lambda m: m.param_id == "DEV_DUAL_ANTENNA")
        assert read.param_value == 1.0
        # A param_type that is no MAV_PARAM_TYPE: refused, the unchanged value comes back.
        assert param_set(conn, "DEV_DUAL_ANTENNA", 0, 255).param_value == 1.0


def test_message_intervals_take_effect(start_daemon, device, gcs, tmp_path):
    conn, port = gcs
    start(start_daemon, tmp_path, device, port)
    until_flowing(conn, device)
    with Streamer(device, rate=50.0):
        # 2 Hz over 2 s: four expected, as many as 1 Hz over 4 s, in half the time.
        assert command(conn, SET_INTERVAL, ATTITUDE, 500_000).result == ACCEPTED
        interval = wait_for(conn, "MESSAGE_INTERVAL", 5.0, lambda m: m.message_id == ATTITUDE)
        assert interval.interval_us == 500_000
        drain(conn, 0.5)
        assert 2 <= count(conn, "ATTITUDE", 2.0) <= 6

        assert command(conn, SET_INTERVAL, ATTITUDE, -1).result == ACCEPTED
        drain(conn, 0.5)
        assert count(conn, "ATTITUDE", 2.0) == 0
        assert command(conn, GET_INTERVAL, ATTITUDE).result == ACCEPTED
        off = wait_for(conn, "MESSAGE_INTERVAL", 5.0, lambda m: m.message_id == ATTITUDE)
        assert off.interval_us == -1

        # REQUEST_MESSAGE sends one even while the stream is off.
        assert command(conn, REQUEST_MESSAGE, ATTITUDE).result == ACCEPTED
        wait_for(conn, "ATTITUDE", 5.0)

        # 0: back to the configured rate, every frame.
        assert command(conn, SET_INTERVAL, ATTITUDE, 0).result == ACCEPTED
        drain(conn, 0.5)
        assert count(conn, "ATTITUDE", 2.0) >= 20

        # The legacy request, as MAVProxy sends it: EXTRA1 (ATTITUDE) at 2 Hz.
        conn.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_EXTRA1, 2, 1)
        drain(conn, 0.5)
        assert 2 <= count(conn, "ATTITUDE", 2.0) <= 6

        # Never: HEARTBEAT off; a message we do not send.
        hb = mavlink.MAVLINK_MSG_ID_HEARTBEAT
        assert command(conn, SET_INTERVAL, hb, -1).result == DENIED
        raw_imu = mavlink.MAVLINK_MSG_ID_RAW_IMU
        assert command(conn, SET_INTERVAL, raw_imu, 100_000).result == UNSUPPORTED


@pytest.fixture(scope="module")
def silent_device_bridge(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    """One daemon (its device never sends) for the heartbeat cases: each asks what the others
    do and must leave it as it was, so they share it rather than start one each. The ground
    station's connection."""
    tmp = tmp_path_factory.mktemp("heartbeat")
    device = PtyDevice(tmp / "nav0")
    conn, port = ground_station()
    daemon = Daemon(["run", "--config", str(daemon_config(tmp, device, port))], tmp / "log")
    try:
        wait_for(conn, "HEARTBEAT")
        yield conn
    finally:
        daemon.stop()
        conn.close()
        device.close()


@pytest.mark.parametrize("interval", [2147483647, 3.4e38, -1, 6_000_000])
def test_nobody_can_silence_the_heartbeat(silent_device_bridge, interval):
    # Off (-1), off in disguise (35 min, 3.4e38 µs) or slower than 0.2 Hz: DENIED, and the
    # HEARTBEATs keep coming, CRITICAL once the device is silent (it never sends here).
    conn = silent_device_bridge
    while conn.recv_match(blocking=False) is not None:
        pass  # what the cases before sent: only this case's answers count
    hb = mavlink.MAVLINK_MSG_ID_HEARTBEAT
    assert command(conn, SET_INTERVAL, hb, interval).result == DENIED
    conn.mav.param_set_send(1, 1, b"RATE_HEARTBEAT", 1e6 / interval if interval > 0 else 0, REAL32)
    assert wait_for(conn, "PARAM_VALUE", 5.0, lambda m: m.param_id == "RATE_HEARTBEAT")
    conn.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_ALL, 0, 0)
    drain(conn, 0.5)
    critical = mavlink.MAV_STATE_CRITICAL
    for _ in range(3):
        wait_for(conn, "HEARTBEAT", 10.0, lambda m: m.system_status == critical)
    assert command(conn, GET_INTERVAL, hb).result == ACCEPTED
    now = wait_for(conn, "MESSAGE_INTERVAL", 5.0, lambda m: m.message_id == hb)
    assert now.interval_us == 1_000_000


def test_a_configuration_cannot_silence_the_heartbeat(tmp_path, device):
    for extra in (
        "[mavlink.rates]\nheartbeat = 0\n",
        '[[mavlink.endpoint_limits]]\nendpoint = "udp:127.0.0.1:14550"\nheartbeat = 0.1\n',
    ):
        path = daemon_config(tmp_path, device, 14550, extra)
        done = navbridge("check-config", str(path))
        assert done.returncode == 78, done
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and "heartbeat" in lines[0] and "0.2" in lines[0], lines


def test_timesync_is_answered(start_daemon, device, gcs, tmp_path):
    conn, port = gcs
    start(start_daemon, tmp_path, device, port)
    wait_for(conn, "HEARTBEAT")
    conn.mav.timesync_send(0, 123_456_789)
    reply = wait_for(conn, "TIMESYNC", 5.0, lambda m: m.ts1 == 123_456_789)
    assert reply.tc1 > 0


@pytest.mark.parametrize(
    "sources",
    ["[42]", '["10.0.0.0/8"]', '[255, "10.0.0.0/8"]'],
)
def test_commands_from_a_source_not_allowed_are_denied(
    start_daemon, device, gcs, tmp_path, sources
):
    conn, port = gcs
    start(start_daemon, tmp_path, device, port, f"command_sources = {sources}\n")
    wait_for(conn, "HEARTBEAT")
    version = mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION
    assert command(conn, REQUEST_MESSAGE, version).result == DENIED
    assert command(conn, 42424, 0, 0, 1).result == DENIED  # no calibration either
    assert device.read_available() == b""
    # PARAM_SET changes nothing; reading is not commanding.
    assert param_set(conn, "RATE_GPS_RAW", 1.0).param_value == 5.0


def test_commands_from_an_allowed_source_are_acted_on(start_daemon, device, tmp_path):
    allowed, port = ground_station()
    allowed.mav.srcSystem = 42
    try:
        start(start_daemon, tmp_path, device, port, 'command_sources = [42, "127.0.0.0/8"]\n')
        wait_for(allowed, "HEARTBEAT")
        ack = command(allowed, REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        assert ack.result == ACCEPTED
        assert param_set(allowed, "RATE_GPS_RAW", 1.0).param_value == 1.0
    finally:
        allowed.close()
