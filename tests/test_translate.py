"""NAV frames to MAVLink: what a ground station receives.

Frames are built as NavFrame values, encoded to the bytes a device sends, decoded by the
FrameDecoder, translated, packed as MAVLink 2 and parsed back by pymavlink, so every assertion is
on what crosses the wire.
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import math
from collections.abc import Sequence
from datetime import UTC, datetime
from typing import Any

import pytest
from helpers import (
    BOOT,
    EVERY,
    UNIX,
    core,
    nav,
    of_type,
    over_the_wire,
    stats,
    texts,
    translator,
    wire,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from navbridge.adapters.health import event_line
from navbridge.config import MavlinkConfig, RatesConfig
from navbridge.core.messages import SENSORS_PRESENT
from navbridge.core.state import DeviceNews
from navbridge.core.translate import Translator
from navbridge.mavlink.dialect import mavlink, message_of
from navbridge.mavlink.identity import Identity
from navbridge.mavlink.statustext import statustext
from navbridge.nav.decoder import DecoderStats, FrameDecoder
from navbridge.nav.frames import (
    DEG,
    NAV_FRAME_ID,
    NAV_LENGTH_LEGACY,
    NAV_LENGTHS,
    NavFrame,
)
from navbridge.nav.framing import encode_frame
from navbridge.nav.names import (
    STATE_ACCEL_FAULT,
    STATE_BARO_FAULT,
    STATE_COMPASS_FAULT,
    STATE_COMPASS_NEEDS_CAL,
    STATE_GYRO_FAULT,
)

INF = math.inf
NAN = math.nan

M = mavlink
GYRO = M.MAV_SYS_STATUS_SENSOR_3D_GYRO
ACCEL = M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
MAG = M.MAV_SYS_STATUS_SENSOR_3D_MAG
BARO = M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
GPS = M.MAV_SYS_STATUS_SENSOR_GPS
AHRS = M.MAV_SYS_STATUS_AHRS
NO_BREACH = M.MAV_SYS_STATUS_GEOFENCE  # healthy: there is no fence to breach


def one(msgs: Sequence, name: str) -> Any:
    found = of_type(msgs, name)
    assert len(found) == 1, (
        f"{len(found)} {name} in {[m.get_type() for m in map(message_of, msgs)]}"
    )
    return found[0]


def feed(t: Translator, frame: NavFrame, now: float = BOOT + 1.0, unix: float = UNIX) -> list:
    return over_the_wire(t.on_frame(wire(frame), now, unix))


def tick(t: Translator, now: float, connected: bool = True, s: DecoderStats | None = None) -> list:
    return over_the_wire(t.tick(now, UNIX, connected, s or stats()).messages)


# ---------------------------------------------------------------------------------------------
# Per-frame messages


@pytest.mark.parametrize(
    ("lat", "lon"),
    [
        (-33.8688123, 151.2093456),  # Sydney: south, east
        (40.7127281, -74.0060152),  # New York: north, west
        (-34.6036739, -58.3821215),  # Buenos Aires: south, west
        (-90.0, -180.0),
        (90.0, 180.0),
        (-0.0000001, -0.0000001),
    ],
)
def test_position_degE7_round_trip(lat: float, lon: float) -> None:
    msgs = feed(translator(), nav(lat=lat, lon=lon))
    pos = one(msgs, "GLOBAL_POSITION_INT")
    raw = one(msgs, "GPS_RAW_INT")
    assert (pos.lat, pos.lon) == (round(lat * 1e7), round(lon * 1e7))
    assert (raw.lat, raw.lon) == (pos.lat, pos.lon)


@given(st.integers(-900_000_000, 900_000_000), st.integers(-1_800_000_000, 1_800_000_000))
def test_any_raw_position_arrives_exactly(lat_e7: int, lon_e7: int) -> None:
    msgs = feed(translator(), nav(lat=lat_e7 * 1e-7, lon=lon_e7 * 1e-7))
    pos = one(msgs, "GLOBAL_POSITION_INT")
    assert (pos.lat, pos.lon) == (lat_e7, lon_e7)


def test_attitude() -> None:
    frame = nav(roll=0.1, pitch=-0.2, yaw=0.3, roll_rate=0.01, pitch_rate=-0.02, yaw_rate=0.03)
    att = one(feed(translator(), frame, now=BOOT + 12.345), "ATTITUDE")
    assert att.time_boot_ms == 12345
    assert (att.roll, att.pitch, att.yaw) == pytest.approx((0.1, -0.2, 0.3))
    assert (att.rollspeed, att.pitchspeed, att.yawspeed) == pytest.approx((0.01, -0.02, 0.03))


@pytest.mark.parametrize(
    ("yaw", "att_yaw", "hdg", "heading"),
    [
        (0.0, 0.0, 0, 0),
        (-0.0001, -0.0001, 35999, 0),  # just west of north
        (-math.pi / 2, -math.pi / 2, 27000, 270),
        (math.pi / 2, math.pi / 2, 9000, 90),
        (math.pi, math.pi, 18000, 180),
        (-math.pi, -math.pi, 18000, 180),
        (2 * math.pi, 0.0, 0, 0),  # 360 degrees is north, never 36000 or 360
        (3 * math.pi / 2, -math.pi / 2, 27000, 270),  # yaw beyond pi is wrapped
        (math.radians(359.7), math.radians(-0.3), 35970, 0),
    ],
)
def test_yaw_and_heading_wrap(yaw: float, att_yaw: float, hdg: int, heading: int) -> None:
    msgs = feed(translator(), nav(yaw=yaw))
    att = one(msgs, "ATTITUDE").yaw
    assert -math.pi - 1e-6 <= att <= math.pi + 1e-6
    assert math.cos(att - att_yaw) == pytest.approx(1.0)  # the same direction (±pi are one)
    if abs(att_yaw) < 3.0:
        assert att == pytest.approx(att_yaw, abs=1e-6)
    assert one(msgs, "GLOBAL_POSITION_INT").hdg == hdg
    assert one(msgs, "VFR_HUD").heading == heading


def test_velocities_and_hud() -> None:
    msgs = feed(translator(), nav(velocity_n=3.0, velocity_e=-4.0, velocity_d=1.25, alt=123.45))
    pos = one(msgs, "GLOBAL_POSITION_INT")
    assert (pos.vx, pos.vy, pos.vz) == (300, -400, 125)
    hud = one(msgs, "VFR_HUD")
    assert hud.groundspeed == pytest.approx(5.0)
    assert hud.climb == pytest.approx(-1.25)  # descending
    assert hud.alt == pytest.approx(123.45)
    assert (hud.airspeed, hud.throttle) == (0.0, 0)


def test_below_sea_level() -> None:
    t = translator()
    feed(t, nav(alt=-20.0), now=BOOT + 1)  # home, at the first 3D fix
    msgs = feed(t, nav(alt=-42.17, alt_gps=-41.9, alt_baro=-43.0), now=BOOT + 2)
    pos = one(msgs, "GLOBAL_POSITION_INT")
    assert pos.alt == -42170
    assert pos.relative_alt == -22170
    assert one(msgs, "VFR_HUD").alt == pytest.approx(-42.17)
    assert one(msgs, "GPS_RAW_INT").alt == -41900
    alt = one(msgs, "ALTITUDE")
    assert alt.altitude_amsl == pytest.approx(-42.17)
    assert alt.altitude_monotonic == pytest.approx(-43.0)
    assert alt.altitude_relative == pytest.approx(-22.17)


def test_relative_alt_zero_until_home() -> None:
    t = translator()
    before = feed(t, nav(gps_status=2, alt=100.0), now=BOOT + 1)  # 2D: no home yet
    assert one(before, "GLOBAL_POSITION_INT").relative_alt == 0
    assert math.isnan(one(before, "ALTITUDE").altitude_relative)
    feed(t, nav(gps_status=3, alt=110.0), now=BOOT + 2)  # home
    later = feed(t, nav(gps_status=1, alt=135.5), now=BOOT + 3)
    assert one(later, "GLOBAL_POSITION_INT").relative_alt == 25500
    assert one(later, "ALTITUDE").altitude_relative == pytest.approx(25.5)
    assert t.state().home_alt == pytest.approx(110.0)


def test_home_position_is_sent_once_when_home_is_set() -> None:
    t = translator()
    assert not of_type(feed(t, nav(gps_status=2), now=BOOT + 1), "HOME_POSITION")  # 2D: no home
    assert t.home_position(BOOT + 1) is None
    msgs = feed(t, nav(lat=-33.8688123, lon=151.2093456, alt=58.25), now=BOOT + 2)
    home = one(msgs, "HOME_POSITION")
    assert (home.latitude, home.longitude, home.altitude) == (-338688123, 1512093456, 58250)
    assert (home.x, home.y, home.z) == (0.0, 0.0, 0.0)
    assert list(home.q) == [1.0, 0.0, 0.0, 0.0]
    assert (home.approach_x, home.approach_y, home.approach_z) == (0.0, 0.0, 0.0)
    # Home stays where it was: later frames, a silence and a new fix send no other.
    later = feed(t, nav(lat=-33.9, alt=70.0), now=BOOT + 3)
    for i in range(30):
        later += tick(t, BOOT + 3.1 + i / 10)
    later += feed(t, nav(lat=-34.0), now=BOOT + 7)
    assert not of_type(later, "HOME_POSITION")
    (asked,) = over_the_wire([t.home_position(BOOT + 8)])
    assert (asked.latitude, asked.longitude, asked.altitude) == (-338688123, 1512093456, 58250)


def test_home_needs_a_position_and_beside_an_autopilot_is_not_announced() -> None:
    t = translator()
    assert not of_type(feed(t, nav(lat=95.0), now=BOOT + 1), "HOME_POSITION")  # no position
    assert t.home_position(BOOT + 1) is None
    component = translator(identity="component")
    assert not of_type(feed(component, nav(), now=BOOT + 1), "HOME_POSITION")
    assert component.home_position(BOOT + 1) is not None  # answered when asked


def test_altitude_message() -> None:
    alt = one(feed(translator(), nav(), now=BOOT + 2.5), "ALTITUDE")
    assert alt.time_usec == 2_500_000
    assert alt.altitude_amsl == pytest.approx(58.0)
    assert alt.altitude_monotonic == pytest.approx(57.5)
    assert alt.altitude_relative == 0.0
    assert math.isnan(alt.altitude_local)
    assert math.isnan(alt.altitude_terrain)
    assert math.isnan(alt.bottom_clearance)


def _euler(q: Sequence[float]) -> tuple[float, float, float]:
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(2 * (w * y - z * x))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def test_attitude_quaternion() -> None:
    t = translator(attitude_quaternion=EVERY)
    frame = nav(roll=0.3, pitch=-0.4, yaw=-2.5, yaw_rate=0.05)
    q = one(feed(t, frame), "ATTITUDE_QUATERNION")
    assert _euler((q.q1, q.q2, q.q3, q.q4)) == pytest.approx((0.3, -0.4, -2.5), abs=1e-6)
    assert q.yawspeed == pytest.approx(0.05)


def test_attitude_quaternion_off_by_default() -> None:
    assert not of_type(feed(translator(), nav()), "ATTITUDE_QUATERNION")


def test_scaled_pressure() -> None:
    p = one(feed(translator(), nav(temperature=-12)), "SCALED_PRESSURE")
    assert p.temperature == -1200
    assert math.isnan(p.press_abs)
    assert p.temperature_press_diff == 0


# ---------------------------------------------------------------------------------------------
# GPS_RAW_INT


def test_gps_raw_int_fields() -> None:
    frame = nav(
        gps_status=4,
        hdop=0.87,
        vdop=1.52,
        GPS_vn=6.0,
        GPS_ve=8.0,
        yaw_gps=-90 * DEG,
        satellite_num=17,
        alt_gps=512.34,
    )
    raw = one(feed(translator(), frame), "GPS_RAW_INT")
    assert raw.fix_type == 4
    assert (raw.eph, raw.epv) == (87, 152)
    assert raw.vel == 1000
    assert raw.cog == 27000
    assert raw.satellites_visible == 17
    assert raw.alt == 512340
    assert raw.yaw == 0  # no dual-antenna heading


def test_gps_raw_int_time_usec() -> None:
    # GPS week 2048, Wednesday 10:20:30.456 GPS (10-bit week 0).
    frame = nav(gps_week=0, gps_day=3, gps_hh=10, gps_mm=20, gps_ss=30, gps_ms=456)
    raw = one(
        feed(translator(), frame, unix=datetime(2019, 4, 10, tzinfo=UTC).timestamp()), "GPS_RAW_INT"
    )
    expected = datetime(2019, 4, 10, 10, 20, 12, 456_000, tzinfo=UTC)
    assert raw.time_usec == round(expected.timestamp() * 1e6)


@pytest.mark.parametrize(
    "host",
    [datetime(2019, 4, 6, 23, 0, tzinfo=UTC), datetime(2019, 4, 8, tzinfo=UTC)],
)
@pytest.mark.parametrize(
    ("week10", "day", "hh", "expected"),
    [
        (1023, 6, 23, datetime(2019, 4, 6, 22, 59, 42, tzinfo=UTC)),  # week 2047
        (0, 0, 0, datetime(2019, 4, 6, 23, 59, 42, tzinfo=UTC)),  # week 2048
    ],
)
def test_gps_time_across_the_2019_rollover(
    host: datetime, week10: int, day: int, hh: int, expected: datetime
) -> None:
    t = translator()
    frame = nav(gps_week=week10, gps_day=day, gps_hh=hh)
    raw = one(feed(t, frame, now=BOOT + 0.5, unix=host.timestamp()), "GPS_RAW_INT")
    assert raw.time_usec == round(expected.timestamp() * 1e6)
    system_time = one(
        over_the_wire(t.tick(BOOT + 1.5, host.timestamp(), True, stats()).messages), "SYSTEM_TIME"
    )
    assert system_time.time_unix_usec == raw.time_usec + 1_000_000


def test_gps_raw_int_time_unknown_in_legacy_frames() -> None:
    t = translator()
    frame = t.on_frame(wire(nav(), NAV_LENGTH_LEGACY), BOOT + 1, UNIX)
    assert one(over_the_wire(frame), "GPS_RAW_INT").time_usec == 0


def test_gps_raw_int_time_unknown_before_a_fix() -> None:
    raw = one(feed(translator(), nav(gps_status=1)), "GPS_RAW_INT")
    assert raw.time_usec == 0


@pytest.mark.parametrize(
    ("hdt_deg", "dual_antenna", "yaw"),
    [
        (0.0, False, 0),  # 0 = no heading without a dual-antenna module
        (0.0, True, 36000),  # with one, 0 is north
        (-10.0, False, 0),
        (-10.0, True, 0),
        (0.1, False, 10),
        (90.0, False, 9000),
        (359.9, True, 35990),
        (360.0, False, 36000),
        (360.1, True, 0),  # beyond 360: no heading
    ],
)
def test_dual_antenna_heading(hdt_deg: float, dual_antenna: bool, yaw: int) -> None:
    t = translator(dual_antenna=dual_antenna)
    raw = one(feed(t, nav(HDT=hdt_deg * DEG, HDG_Dev=1.5 * DEG)), "GPS_RAW_INT")
    assert raw.yaw == yaw
    assert raw.hdg_acc == (150_000 if yaw else 0)


def test_gps_raw_int_at_least_1hz_when_nothing_changes() -> None:
    t = translator()
    frame = wire(nav())
    sent = [
        i
        for i in range(100)  # ten seconds at 10 Hz
        if of_type(t.on_frame(frame, BOOT + 1 + i / 10, UNIX), "GPS_RAW_INT")
    ]
    assert len(sent) == 10
    assert all(b - a == 10 for a, b in itertools.pairwise(sent))


def test_gps_raw_int_at_most_5hz_when_everything_changes() -> None:
    t = translator(attitude=0, global_position_int=0, vfr_hud=0, altitude=0, scaled_pressure=0)
    count = 0
    for i in range(2000):  # ten seconds at 200 Hz, the GPS clock changing in every frame
        frame = wire(nav(gps_ms=(i * 5) % 1000, gps_ss=(i // 200) % 60))
        count += len(of_type(t.on_frame(frame, BOOT + 1 + i / 200, UNIX), "GPS_RAW_INT"))
    assert count == 50


def test_gps_raw_int_follows_5hz_gps_updates_promptly() -> None:
    # 50 Hz frames, the receiver updating every 10th frame: each update is sent in its frame.
    t = translator()
    changed_frames = []
    sent_frames = []
    for i in range(500):
        update = i // 10
        if i % 10 == 0:
            changed_frames.append(i)
        frame = wire(nav(gps_ms=(update * 200) % 1000, alt_gps=50 + update * 0.01))
        if of_type(t.on_frame(frame, BOOT + 1 + i / 50, UNIX), "GPS_RAW_INT"):
            sent_frames.append(i)
    assert sent_frames == changed_frames


def test_gps_raw_int_off() -> None:
    t = translator(gps_raw_int=0)
    assert not any(
        of_type(t.on_frame(wire(nav()), BOOT + i, UNIX), "GPS_RAW_INT") for i in range(5)
    )


# ---------------------------------------------------------------------------------------------
# Fix types and position validity


@pytest.mark.parametrize("fix", range(7))
def test_each_fix_type(fix: int) -> None:
    t = translator()
    msgs = feed(t, nav(gps_status=fix))
    raw = one(msgs, "GPS_RAW_INT")
    pos = one(msgs, "GLOBAL_POSITION_INT")
    assert raw.fix_type == fix
    has_position = fix >= 2
    assert (pos.lat != 0) is has_position
    assert (raw.lon != 0) is has_position
    health = one(tick(t, BOOT + 1.05), "SYS_STATUS").onboard_control_sensors_health
    assert bool(health & GPS) is (fix >= 3)
    assert (t.state().home_alt is not None) is (fix >= 3)
    assert t.state().fix_type == fix


@pytest.mark.parametrize("status", [7, 8, 100, 255])
def test_undocumented_gps_status_is_no_gps(status: int) -> None:
    msgs = feed(translator(), nav(gps_status=status))
    assert one(msgs, "GPS_RAW_INT").fix_type == 0
    assert one(msgs, "GLOBAL_POSITION_INT").lat == 0


def test_no_position_before_the_first_fix() -> None:
    t = translator()
    for i, fix in enumerate([0, 1, 1]):
        pos = one(feed(t, nav(gps_status=fix), now=BOOT + i / 10), "GLOBAL_POSITION_INT")
        assert (pos.lat, pos.lon) == (0, 0)
    pos = one(feed(t, nav(gps_status=2), now=BOOT + 0.3), "GLOBAL_POSITION_INT")
    assert pos.lat == -338688123
    # The fix is lost: the INS position is still a position.
    pos = one(feed(t, nav(gps_status=1), now=BOOT + 0.4), "GLOBAL_POSITION_INT")
    assert pos.lat == -338688123


def test_no_position_after_silence_until_a_fix() -> None:
    t = translator()
    feed(t, nav(gps_status=3), now=BOOT + 1)
    tick(t, BOOT + 2.5)  # silent
    pos = one(feed(t, nav(gps_status=1), now=BOOT + 3), "GLOBAL_POSITION_INT")
    assert (pos.lat, pos.lon) == (0, 0)
    pos = one(feed(t, nav(gps_status=3), now=BOOT + 3.1), "GLOBAL_POSITION_INT")
    assert pos.lat != 0


def test_no_position_after_ahrs_reinitialises() -> None:
    t = translator()
    feed(t, nav(gps_status=3), now=BOOT + 1)
    pos = one(feed(t, nav(state=0, gps_status=1), now=BOOT + 1.1), "GLOBAL_POSITION_INT")
    assert (pos.lat, pos.lon) == (0, 0)
    pos = one(feed(t, nav(state=1, gps_status=1), now=BOOT + 1.2), "GLOBAL_POSITION_INT")
    assert (pos.lat, pos.lon) == (0, 0)
    pos = one(feed(t, nav(state=1, gps_status=3), now=BOOT + 1.3), "GLOBAL_POSITION_INT")
    assert pos.lat != 0


@pytest.mark.parametrize(
    ("lat", "lon"), [(95.0, 10.0), (-90.5, 10.0), (10.0, 181.0), (10.0, -200.0)]
)
def test_impossible_position_is_no_position(lat: float, lon: float) -> None:
    msgs = feed(translator(), nav(lat=lat, lon=lon))
    assert (one(msgs, "GLOBAL_POSITION_INT").lat, one(msgs, "GPS_RAW_INT").lon) == (0, 0)


# ---------------------------------------------------------------------------------------------
# Values that do not fit


def test_not_finite_values() -> None:
    t = translator(attitude_quaternion=EVERY)
    frame = nav(
        roll=NAN,
        pitch=INF,
        yaw=-INF,
        yaw_rate=NAN,
        velocity_n=INF,
        velocity_e=NAN,
        velocity_d=-INF,
        yaw_gps=NAN,
        GPS_vn=INF,
    )
    msgs = feed(t, frame)
    att = one(msgs, "ATTITUDE")
    assert math.isnan(att.roll) and math.isnan(att.pitch) and math.isnan(att.yaw)
    assert math.isnan(att.yawspeed)
    pos = one(msgs, "GLOBAL_POSITION_INT")
    assert (pos.vx, pos.vy, pos.vz, pos.hdg) == (0, 0, 0, 65535)
    hud = one(msgs, "VFR_HUD")
    assert math.isnan(hud.groundspeed) and math.isnan(hud.climb)
    assert hud.heading == 0
    raw = one(msgs, "GPS_RAW_INT")
    assert (raw.cog, raw.vel) == (65535, 65535)
    q = one(msgs, "ATTITUDE_QUATERNION")
    assert math.isnan(q.q1)


def test_extreme_values_are_clamped() -> None:
    frame = nav(
        velocity_n=1e6,
        velocity_e=-1e6,
        velocity_d=3e38,
        alt=21474836.47,  # the largest S32 in cm
        alt_gps=-21474836.48,
        GPS_vn=3e38,
        GPS_ve=3e38,
        hdop=655.35,
        vdop=655.35,
        satellite_num=255,
    )
    msgs = feed(translator(), frame)
    pos = one(msgs, "GLOBAL_POSITION_INT")
    assert (pos.vx, pos.vy, pos.vz) == (32767, -32768, 32767)
    assert pos.alt == 2**31 - 1
    hud = one(msgs, "VFR_HUD")
    assert hud.groundspeed == pytest.approx(math.hypot(1e6, 1e6), rel=1e-6)
    assert hud.climb == pytest.approx(-3e38, rel=1e-6)
    raw = one(msgs, "GPS_RAW_INT")
    assert raw.alt == -(2**31)
    assert raw.vel == 65534  # huge but finite: the largest known value, not "unknown"
    assert (raw.eph, raw.epv, raw.satellites_visible) == (65535, 65535, 255)


def test_values_beyond_float32_are_nan() -> None:
    # Not from the wire (F32 cannot carry them) but from a hand-built frame: still packs.
    t = translator()
    frame = nav(roll=1e300, velocity_n=3e38, velocity_e=3e38)
    msgs = over_the_wire(t.on_frame(frame, BOOT + 1, UNIX))
    assert math.isnan(one(msgs, "ATTITUDE").roll)
    assert math.isnan(one(msgs, "VFR_HUD").groundspeed)  # hypot is beyond FLT_MAX


# ---------------------------------------------------------------------------------------------
# Rates


def _count(t: Translator, name: str, frames: int, hz: float) -> int:
    frame = wire(nav())
    return sum(
        len(of_type(t.on_frame(frame, BOOT + 1 + i / hz, UNIX), name)) for i in range(frames)
    )


def test_200hz_frames_decimated_to_10hz() -> None:
    t = translator(attitude=10, global_position_int=10, vfr_hud=10)
    frame = wire(nav())
    counts = {"ATTITUDE": 0, "GLOBAL_POSITION_INT": 0, "VFR_HUD": 0}
    for i in range(200 * 20):  # twenty seconds
        for m in map(message_of, t.on_frame(frame, BOOT + 1 + i / 200, UNIX)):
            if m.get_type() in counts:
                counts[m.get_type()] += 1
    assert counts == {"ATTITUDE": 200, "GLOBAL_POSITION_INT": 200, "VFR_HUD": 200}


def test_rate_zero_is_off() -> None:
    assert _count(translator(attitude=0), "ATTITUDE", 400, 200) == 0


def test_rate_inf_is_every_frame() -> None:
    assert _count(translator(attitude=EVERY), "ATTITUDE", 400, 200) == 400


def test_default_rates() -> None:
    t = translator()
    frame = wire(nav())
    counts: dict[str, int] = {}
    for i in range(100):  # ten seconds of 10 Hz frames, nothing changing
        for m in map(message_of, t.on_frame(frame, BOOT + 1 + i / 10, UNIX)):
            counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    assert counts == {
        "ATTITUDE": 100,
        "GLOBAL_POSITION_INT": 100,
        "VFR_HUD": 100,
        "GPS_RAW_INT": 10,
        "ALTITUDE": 50,
        "SCALED_PRESSURE": 10,
        "HOME_POSITION": 1,  # when home is set, at the first 3D fix
    }


def test_tick_messages_at_1hz() -> None:
    t = translator()
    t.on_frame(wire(nav()), BOOT + 0.05, UNIX)
    counts: dict[str, int] = {}
    for i in range(100):  # ten seconds of ~100 ms ticks, frames flowing
        now = BOOT + 0.1 + i / 10 + (0.013 if i % 3 else 0.0)
        t.on_frame(wire(nav()), now - 0.01, UNIX)
        for m in map(message_of, t.tick(now, UNIX, True, stats()).messages):
            counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    assert counts == {"HEARTBEAT": 10, "SYS_STATUS": 10, "SYSTEM_TIME": 10}


# ---------------------------------------------------------------------------------------------
# Identity and HEARTBEAT


def test_vehicle_heartbeat() -> None:
    cfg = MavlinkConfig(vehicle_type="QUADROTOR", system_id=7)
    t = Translator(core(cfg).translator, BOOT)
    assert t.identity == Identity(7, 1, M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_GENERIC, "vehicle")
    msgs = over_the_wire(t.tick(BOOT + 0.1, UNIX, True, stats()).messages, 7, 1)
    hb = one(msgs, "HEARTBEAT")
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (7, 1)
    assert (hb.type, hb.autopilot) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_GENERIC)
    assert (hb.base_mode, hb.custom_mode, hb.mavlink_version) == (0, 0, 3)


@pytest.mark.parametrize(
    ("component_id", "expected_id", "mav_type"),
    [(None, 220, M.MAV_TYPE_GPS), (200, 200, M.MAV_TYPE_IMU), (221, 221, M.MAV_TYPE_GPS)],
)
def test_component_heartbeat(component_id: int | None, expected_id: int, mav_type: int) -> None:
    cfg = MavlinkConfig(identity="component", system_id=3, component_id=component_id)
    t = Translator(core(cfg).translator, BOOT)
    ident = t.identity
    assert (ident.system_id, ident.component_id) == (3, expected_id)
    msgs = over_the_wire(t.tick(BOOT + 0.1, UNIX, True, stats()).messages, 3, ident.component_id)
    hb = one(msgs, "HEARTBEAT")
    assert hb.get_srcComponent() == expected_id
    assert (hb.type, hb.autopilot) == (mav_type, M.MAV_AUTOPILOT_INVALID)


def _status(t: Translator, now: float, connected: bool = True) -> int:
    return one(tick(t, now, connected), "HEARTBEAT").system_status


def test_system_status_transitions() -> None:
    t = translator()
    assert _status(t, BOOT + 0.1) == M.MAV_STATE_CRITICAL  # no frame seen yet
    feed(t, nav(state=0), now=BOOT + 0.5)
    assert _status(t, BOOT + 1.1) == M.MAV_STATE_BOOT
    feed(t, nav(state=1), now=BOOT + 1.5)
    assert _status(t, BOOT + 2.1) == M.MAV_STATE_ACTIVE
    feed(t, nav(state=2), now=BOOT + 2.5)
    assert _status(t, BOOT + 3.1) == M.MAV_STATE_CRITICAL
    feed(t, nav(state=1), now=BOOT + 3.5)
    assert _status(t, BOOT + 4.1) == M.MAV_STATE_ACTIVE
    assert _status(t, BOOT + 5.1) == M.MAV_STATE_CRITICAL  # silent for 1.6 s
    feed(t, nav(state=1), now=BOOT + 5.5)
    assert _status(t, BOOT + 6.1) == M.MAV_STATE_ACTIVE
    feed(t, nav(state=1), now=BOOT + 6.9)
    assert _status(t, BOOT + 7.1, connected=False) == M.MAV_STATE_CRITICAL


@pytest.mark.parametrize("ahrs", [3, 7])
def test_undocumented_ahrs_state_is_critical(ahrs: int) -> None:
    t = translator()
    feed(t, nav(state=ahrs), now=BOOT + 0.5)
    assert _status(t, BOOT + 0.6) == M.MAV_STATE_CRITICAL


# ---------------------------------------------------------------------------------------------
# SYS_STATUS


def test_sys_status_before_any_frame() -> None:
    s = one(tick(translator(), BOOT + 0.1), "SYS_STATUS")
    assert s.onboard_control_sensors_present == 0
    assert s.onboard_control_sensors_enabled == 0
    assert s.onboard_control_sensors_health == NO_BREACH
    assert (s.voltage_battery, s.current_battery, s.battery_remaining) == (65535, -1, -1)


def test_sys_status_healthy() -> None:
    t = translator()
    feed(t, nav(), now=BOOT + 0.5)
    s = one(tick(t, BOOT + 0.6), "SYS_STATUS")
    assert s.onboard_control_sensors_present == GYRO | ACCEL | MAG | BARO | GPS | AHRS
    assert s.onboard_control_sensors_present == SENSORS_PRESENT
    assert s.onboard_control_sensors_enabled == SENSORS_PRESENT
    assert s.onboard_control_sensors_health == SENSORS_PRESENT | NO_BREACH


@pytest.mark.parametrize(
    ("state", "unhealthy"),
    [
        (1 | STATE_GYRO_FAULT, GYRO),
        (1 | STATE_ACCEL_FAULT, ACCEL),
        (1 | STATE_COMPASS_FAULT, MAG),
        (1 | STATE_COMPASS_NEEDS_CAL, MAG),
        (1 | STATE_BARO_FAULT, BARO),
        (0, AHRS),
        (2, AHRS),
        (2 | 0xF8, GYRO | ACCEL | MAG | BARO | AHRS),
    ],
)
def test_sys_status_faults(state: int, unhealthy: int) -> None:
    t = translator()
    feed(t, nav(state=state), now=BOOT + 0.5)
    s = one(tick(t, BOOT + 0.6), "SYS_STATUS")
    assert s.onboard_control_sensors_present == SENSORS_PRESENT
    assert s.onboard_control_sensors_health == SENSORS_PRESENT & ~unhealthy | NO_BREACH


def test_sys_status_nothing_healthy_while_silent() -> None:
    t = translator()
    feed(t, nav(), now=BOOT + 0.5)
    s = one(tick(t, BOOT + 2.0), "SYS_STATUS")
    assert s.onboard_control_sensors_present == SENSORS_PRESENT
    assert s.onboard_control_sensors_health == NO_BREACH


def test_sys_status_drops() -> None:
    t = translator()
    s = one(tick(t, BOOT + 0.1, s=stats(decoded=900, dropped=100)), "SYS_STATUS")
    assert (s.errors_comm, s.drop_rate_comm, s.errors_count1) == (100, 1000, 100)  # 10.00 %
    s = one(tick(t, BOOT + 1.1, s=stats(decoded=1900, dropped=100)), "SYS_STATUS")
    assert (s.errors_comm, s.drop_rate_comm) == (100, 0)  # nothing dropped in the last second
    s = one(tick(t, BOOT + 2.1, s=stats(decoded=1900, dropped=70_000)), "SYS_STATUS")
    assert (s.errors_comm, s.drop_rate_comm) == (65535, 10000)
    # A new decoder after the port was reopened: its counters start from zero again.
    s = one(tick(t, BOOT + 3.1, s=stats(decoded=3, dropped=1)), "SYS_STATUS")
    assert (s.errors_comm, s.drop_rate_comm) == (1, 2500)


# ---------------------------------------------------------------------------------------------
# SYSTEM_TIME


def test_system_time_from_gps() -> None:
    t = translator()
    assert one(tick(t, BOOT + 0.1), "SYSTEM_TIME").time_unix_usec == 0
    # GPS week 2369 (10-bit 321) Sunday 12:00:00.250 GPS is 2025-06-01T11:59:42.25 UTC.
    feed(t, nav(gps_hh=12, gps_ms=250), now=BOOT + 0.5)
    st_ = one(tick(t, BOOT + 1.2), "SYSTEM_TIME")
    expected = datetime(2025, 6, 1, 11, 59, 42, 250_000, tzinfo=UTC).timestamp() + 0.7
    assert st_.time_unix_usec == round(expected * 1e6)
    assert st_.time_boot_ms == 1200


def test_system_time_unknown_for_legacy_frames() -> None:
    t = translator()
    over_the_wire(t.on_frame(wire(nav(), NAV_LENGTH_LEGACY), BOOT + 0.5, UNIX))
    assert one(tick(t, BOOT + 1.0), "SYSTEM_TIME").time_unix_usec == 0


def test_system_time_kept_after_the_fix_is_lost() -> None:
    t = translator()
    feed(t, nav(), now=BOOT + 0.5)
    first = one(tick(t, BOOT + 0.6), "SYSTEM_TIME").time_unix_usec
    feed(t, nav(gps_status=1, gps_ss=1), now=BOOT + 1.5)
    later = one(tick(t, BOOT + 1.6), "SYSTEM_TIME").time_unix_usec
    assert later - first == 1_000_000


# ---------------------------------------------------------------------------------------------
# STATUSTEXT


def _run(t: Translator, frames: Sequence[NavFrame], start: float = BOOT + 0.1) -> list:
    """Every message for ``frames`` at 10 Hz, with a tick after each."""
    out: list = []
    for i, frame in enumerate(frames):
        now = start + i / 10
        out += feed(t, frame, now=now)
        out += tick(t, now + 0.01)
    return out


def _run_told(t: Translator, frames: Sequence[NavFrame]) -> tuple[list, list]:
    """``_run``, and the events the translator told, taken as the Core takes them: after each
    frame, and with each tick's Output."""
    msgs: list = []
    events: list = []
    for i, frame in enumerate(frames):
        now = BOOT + 0.1 + i / 10
        msgs += feed(t, frame, now=now)
        events += t.watch.take()
        out = t.tick(now + 0.01, UNIX, True, stats())
        msgs += over_the_wire(out.messages)
        events += out.events
    return msgs, events


def test_no_statustext_for_steady_frames() -> None:
    assert texts(_run(translator(), [nav()] * 50)) == []


@pytest.mark.parametrize(
    ("bit", "appears", "clears"),
    [
        (STATE_COMPASS_NEEDS_CAL, "NAV: compass needs calibration", "NAV: compass calibration OK"),
        (STATE_COMPASS_FAULT, "NAV: compass fault", "NAV: compass fault cleared"),
        (STATE_GYRO_FAULT, "NAV: gyro fault", "NAV: gyro fault cleared"),
        (STATE_ACCEL_FAULT, "NAV: accelerometer fault", "NAV: accelerometer fault cleared"),
        (STATE_BARO_FAULT, "NAV: barometer fault", "NAV: barometer fault cleared"),
    ],
)
def test_statustext_once_per_change(bit: int, appears: str, clears: str) -> None:
    frames = [nav()] * 5 + [nav(state=1 | bit)] * 10 + [nav()] * 10
    msgs = _run(translator(), frames)
    assert texts(msgs) == [appears, clears]
    severities = [m.severity for m in of_type(msgs, "STATUSTEXT")]
    assert severities[0] in (M.MAV_SEVERITY_WARNING, M.MAV_SEVERITY_CRITICAL)
    assert severities[1] in (M.MAV_SEVERITY_INFO, M.MAV_SEVERITY_NOTICE)


def test_problems_in_the_first_frame_are_announced() -> None:
    msgs = _run(translator(), [nav(state=2 | STATE_COMPASS_NEEDS_CAL)] * 5)
    assert texts(msgs) == ["NAV: compass needs calibration", "NAV: AHRS error"]


def test_ahrs_states() -> None:
    frames = [nav(state=0)] * 3 + [nav(state=1)] * 3 + [nav(state=2)] * 3 + [nav(state=1)] * 3
    frames += [nav(state=0)] * 3
    msgs = _run(translator(), frames)
    assert texts(msgs) == [
        "NAV: AHRS ready",
        "NAV: AHRS error",
        "NAV: AHRS normal",
        "NAV: AHRS re-initialising",
    ]
    assert of_type(msgs, "STATUSTEXT")[1].severity == M.MAV_SEVERITY_CRITICAL


def test_redundancy_switch() -> None:
    base = 0b01_01_01_01  # external GPS, internal compass, internal #1 gyro and accelerometer
    frames = [nav(redundancy=base)] * 3 + [nav(redundancy=base ^ 0b0000_1100)] * 3
    frames += [nav(redundancy=0b00_01_01_10)] * 3
    msgs = _run(translator(), frames)
    assert texts(msgs) == [
        "NAV: gyro now internal #2",
        "NAV: accelerometer now internal #2",
        "NAV: gyro now internal #1",
        "NAV: GPS now internal",
    ]
    assert all(m.severity == M.MAV_SEVERITY_NOTICE for m in of_type(msgs, "STATUSTEXT"))


def test_the_units_statustexts_are_the_journals_too_in_the_same_words() -> None:
    # A fault, the AHRS, a redundancy switch: each STATUSTEXT of the state and redundancy
    # bytes comes with a DeviceNews, which the journal logs (a problem as a WARNING), once.
    base = 0b01_01_01_01
    frames = [nav(state=1, redundancy=base)] * 3
    frames += [nav(state=1 | STATE_GYRO_FAULT, redundancy=base ^ 0b0000_1100)] * 5
    frames += [nav(state=2, redundancy=base)] * 3 + [nav(state=0, redundancy=base)] * 3
    t = translator()
    msgs, events = _run_told(t, frames)
    news = [e for e in events if isinstance(e, DeviceNews)]
    assert (
        [f"NAV: {n.text}" for n in news]
        == texts(msgs)
        == [
            "NAV: gyro fault",
            "NAV: gyro now internal #2",
            "NAV: gyro fault cleared",
            "NAV: AHRS error",
            "NAV: gyro now internal #1",
            "NAV: AHRS re-initialising",
        ]
    )
    assert [n.severity for n in news] == [m.severity for m in of_type(msgs, "STATUSTEXT")]
    assert [event_line(n) for n in news] == [
        (logging.WARNING, "device: gyro fault"),
        (logging.INFO, "device: gyro now internal #2"),
        (logging.INFO, "device: gyro fault cleared"),
        (logging.WARNING, "device: AHRS error"),
        (logging.INFO, "device: gyro now internal #1"),
        (logging.WARNING, "device: AHRS re-initialising"),
    ]
    assert t.watch.take() == []  # taken: told once


def test_gps_fix_lost_and_regained() -> None:
    frames = [nav(gps_status=3)] * 3 + [nav(gps_status=1)] * 5 + [nav(gps_status=0)] * 2
    frames += [nav(gps_status=6)] * 3 + [nav(gps_status=3)] * 3
    msgs = _run(translator(), frames)
    assert texts(msgs) == ["NAV: GPS fix lost", "NAV: GPS RTK fixed fix"]
    assert of_type(msgs, "STATUSTEXT")[0].severity == M.MAV_SEVERITY_WARNING


def test_no_fix_at_start_is_not_announced() -> None:
    msgs = _run(translator(), [nav(gps_status=1)] * 3 + [nav(gps_status=3)] * 3)
    assert texts(msgs) == ["NAV: GPS 3D fix"]


def test_device_silent_and_back() -> None:
    t = translator()
    out = _run(t, [nav()] * 5)  # frames until BOOT + 0.5
    for i in range(30):  # three seconds of ticks, no frames
        out += tick(t, BOOT + 0.6 + i / 10)
    assert t.state().silent
    out += _run(t, [nav()] * 5, start=BOOT + 4.0)
    assert texts(out) == ["NAV: no data from device for 1 s", "NAV: receiving device data"]
    severities = [m.severity for m in of_type(out, "STATUSTEXT")]
    assert severities == [M.MAV_SEVERITY_CRITICAL, M.MAV_SEVERITY_NOTICE]


def test_device_never_heard() -> None:
    t = translator()
    out: list = []
    for i in range(30):
        out += tick(t, BOOT + i / 10)
    assert texts(out) == ["NAV: no data from device for 1 s"]


def test_serial_port_lost_and_regained() -> None:
    t = translator()
    out = _run(t, [nav()] * 3)
    for i in range(20):  # two seconds unplugged: no separate "no data" message
        out += tick(t, BOOT + 0.5 + i / 10, connected=False)
    for i in range(5):  # plugged in again, frames flowing
        out += tick(t, BOOT + 2.5 + i / 10, connected=True)
        out += feed(t, nav(), now=BOOT + 2.55 + i / 10)
    assert texts(out) == ["NAV: serial port lost", "NAV: serial port open"]
    severities = [m.severity for m in of_type(out, "STATUSTEXT")]
    assert severities == [M.MAV_SEVERITY_CRITICAL, M.MAV_SEVERITY_NOTICE]


def test_a_port_not_open_yet_at_start_is_not_lost() -> None:
    """The daemon's first tick comes before the port opens: no alarm for a loss that was not."""
    t = translator()
    out: list = []
    for i in range(20):
        out += tick(t, BOOT + i / 10, connected=False)
    for i in range(5):
        out += tick(t, BOOT + 2.0 + i / 10, connected=True)
        out += feed(t, nav(), now=BOOT + 2.05 + i / 10)
    out += tick(t, BOOT + 3.0, connected=False)  # and then a real unplug
    assert texts(out) == ["NAV: serial port open", "NAV: serial port lost"]


def test_port_back_but_device_silent() -> None:
    t = translator()
    out = _run(t, [nav()] * 3)
    out += tick(t, BOOT + 1.0, connected=False)
    for i in range(20):
        out += tick(t, BOOT + 2.0 + i / 10, connected=True)
    assert texts(out) == [
        "NAV: serial port lost",
        "NAV: serial port open",
        "NAV: no data from device for 1 s",
    ]


def test_statustext_helper() -> None:
    (msg,) = over_the_wire([statustext("x" * 60, M.MAV_SEVERITY_INFO)])
    assert msg.text == "x" * 50
    assert msg.severity == M.MAV_SEVERITY_INFO
    (msg,) = over_the_wire([statustext("café ok", 99)])
    assert msg.text == "caf? ok"
    assert msg.severity == 7


# ---------------------------------------------------------------------------------------------
# state


def test_state() -> None:
    t = translator()
    assert t.state().last_frame_at is None
    assert t.state().silent
    assert t.state().fix_type is None
    for i in range(100):  # two seconds at 50 Hz
        t.on_frame(wire(nav(satellite_num=11)), BOOT + i / 50, UNIX)
    t.tick(BOOT + 2.0, UNIX, True, stats())
    s = t.state()
    assert s.frame_rate_hz == pytest.approx(50, rel=0.05)
    assert s.last_frame_age(BOOT + 2.0) == pytest.approx(0.02)
    assert (s.silent, s.fix_type, s.satellites) == (False, 3, 11)
    assert s.ahrs == "normal"
    assert s.position_valid
    assert s.gps_time_known
    for i in range(30):
        t.tick(BOOT + 2.1 + i / 10, UNIX, True, stats())
    s = t.state()
    assert s.silent
    assert s.frame_rate_hz == 0
    assert s.last_frame_age(BOOT + 5.0) == pytest.approx(3.0 + 0.02)


def test_the_frame_rate_is_that_of_the_frames_wherever_the_window_falls() -> None:
    # 10 Hz from the boot on, as a replay of a capture starts; the frames on whole seconds come
    # 1 ms late on even seconds and 1 ms early on odd ones, and ticks every 50 ms, as the
    # replay's periodic work runs: a window between ticks holds 9 or 11 of them.
    t = translator()
    events = [(BOOT + k / 10 + (k % 10 == 0) * (0.001 if k % 20 == 0 else -0.001), "frame")
              for k in range(200)]  # fmt: skip
    events += [(BOOT + j / 20, "tick") for j in range(400)]
    rates = []
    for now, kind in sorted(events):
        if kind == "frame":
            t.on_frame(wire(nav()), now, UNIX)
        else:
            t.tick(now, UNIX, True, stats())
            if now >= BOOT + 1.2:
                rates.append(t.state().frame_rate_hz)
    assert {f"{r:.0f} Hz" for r in rates} == {"10 Hz"}
    assert rates == pytest.approx([10.0] * len(rates), abs=0.1)


# ---------------------------------------------------------------------------------------------
# Anything the device can send packs


def _all_rates() -> dict[str, float]:
    return {name: EVERY for name in RatesConfig.model_fields}


@settings(max_examples=300, suppress_health_check=[HealthCheck.too_slow], deadline=None)
@given(
    length=st.sampled_from(NAV_LENGTHS),
    data=st.data(),
    identity=st.sampled_from(["vehicle", "component"]),
    dual_antenna=st.booleans(),
    unix=st.one_of(
        st.floats(allow_nan=True, allow_infinity=True),
        st.floats(0, 4e9),
    ),
)
def test_any_payload_translates_and_packs(
    length: int, data: st.DataObject, identity: str, dual_antenna: bool, unix: float
) -> None:
    t = translator(identity, dual_antenna, **_all_rates())
    ident = t.identity
    decoder = FrameDecoder()
    for i in range(3):
        payload = data.draw(st.binary(min_size=length - 6, max_size=length - 6))
        (frame,) = decoder.feed(encode_frame(NAV_FRAME_ID, payload))
        assert isinstance(frame, NavFrame)
        now = BOOT + i * 0.7
        msgs = (
            t.on_frame(frame, now, unix) + t.tick(now + 0.05, unix, i != 1, decoder.stats).messages
        )
        parsed = over_the_wire(msgs, ident.system_id, ident.component_id)
        assert len(parsed) == len(msgs)
    over_the_wire(
        t.tick(BOOT + 10, unix, True, decoder.stats).messages, ident.system_id, ident.component_id
    )
    assert t.state().frames == 3


_any_float = st.floats(allow_nan=True, allow_infinity=True)


@settings(max_examples=200, deadline=None)
@given(
    floats=st.fixed_dictionaries(
        {
            f.name: _any_float
            for f in dataclasses.fields(NavFrame)
            if f.type in ("float", "float | None")
        }
    ),
    ints=st.fixed_dictionaries(
        {
            name: st.integers(0, 255)
            for name in ("state", "satellite_num", "gps_status", "redundancy", "gps_hh")
        }
    ),
)
def test_any_hand_built_frame_packs(floats: dict[str, float], ints: dict[str, int]) -> None:
    # Values no wire frame can carry (beyond FLT_MAX, say) still pack.
    t = translator(dual_antenna=True, **_all_rates())
    frame = nav(**floats, **ints)
    msgs = t.on_frame(frame, BOOT + 1, UNIX) + t.tick(BOOT + 1.1, UNIX, True, stats()).messages
    assert len(over_the_wire(msgs)) == len(msgs)


@given(st.floats(min_value=-1e12, max_value=1e12))
def test_per_frame_time_boot_ms_is_boot_ms(now: float) -> None:
    t = translator()
    (att,) = of_type(t.on_frame(nav(), now, UNIX), "ATTITUDE")
    assert att.time_boot_ms == t._boot_ms(now)
