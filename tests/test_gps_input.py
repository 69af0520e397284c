"""GPS_INPUT as an autopilot receives it: frames in, the sans-I/O translator, MAVLink 2 packed and
parsed back by pymavlink. What each field means to ArduPilot and PX4: docs/autopilot.md."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
from helpers import (
    BOOT,
    UNIX,
    ack_of,
    command_long,
    core,
    nav,
    navbridge,
    of_type,
    over_the_wire,
    received,
    stats,
    vehicle_parts,
    wire,
    write_config,
)

from navbridge.config import ConfigError, DeviceConfig, MavlinkConfig, load_config
from navbridge.core.baud import LineNote
from navbridge.core.translate import Translator
from navbridge.exits import EX_CONFIG
from navbridge.mavlink.dialect import mavlink
from navbridge.nav.frames import NavFrame

M = mavlink
NO_FIX = M.GPS_FIX_TYPE_NO_FIX
ALT = M.GPS_INPUT_IGNORE_FLAG_ALT
HDOP = M.GPS_INPUT_IGNORE_FLAG_HDOP
VDOP = M.GPS_INPUT_IGNORE_FLAG_VDOP
VEL = M.GPS_INPUT_IGNORE_FLAG_VEL_HORIZ | M.GPS_INPUT_IGNORE_FLAG_VEL_VERT
ACCURACIES = (
    M.GPS_INPUT_IGNORE_FLAG_SPEED_ACCURACY
    | M.GPS_INPUT_IGNORE_FLAG_HORIZONTAL_ACCURACY
    | M.GPS_INPUT_IGNORE_FLAG_VERTICAL_ACCURACY
)
# Moving: an INS velocity that is not all zeros.
MOVING = {"velocity_n": 1.5, "velocity_e": -2.0, "velocity_d": 0.25}


def beside_an_autopilot(dual_antenna: bool = False, **gps_input: Any) -> Translator:
    """The translator of navbridge as an autopilot's GPS, GPS_INPUT on (with every frame up to
    50 Hz unless told otherwise)."""
    section = {"enabled": True, "rate": 50.0, **gps_input}
    cfg = MavlinkConfig(identity="component", gps_input=section)  # type: ignore[arg-type]
    return Translator(core(cfg, DeviceConfig(dual_antenna=dual_antenna)).translator, BOOT)


class Autopilot:
    """Frames at 10 Hz into a translator; the GPS_INPUT each one caused, as parsed back."""

    def __init__(self, t: Translator) -> None:
        self.t = t
        self.now = BOOT + 1.0

    def frame(self, frame: NavFrame) -> Any:
        self.now += 0.1
        got = of_type(over_the_wire(self.t.on_frame(wire(frame), self.now, UNIX)), "GPS_INPUT")
        assert len(got) == 1
        return got[0]

    def silence(self, seconds: float = 2.5) -> None:
        self.now += seconds
        self.t.tick(self.now, UNIX, True, stats())


# -- fix_type ----------------------------------------------------------------------------------


def test_fix_type_is_no_fix_before_the_first_fix_as_after_its_loss() -> None:
    ap = Autopilot(beside_an_autopilot())
    for status in (0, 1):  # the unit's receiver not yet reporting, then no fix
        m = ap.frame(nav(gps_status=status))
        assert m.fix_type == NO_FIX, status  # never NO_GPS: this message is the GPS
        assert (m.lat, m.lon) == (0, 0)
    m = ap.frame(nav(gps_status=3))
    assert m.fix_type == 3 and m.lat == -338688123
    for status in (1, 0):  # the fix lost: the INS position is still one
        m = ap.frame(nav(gps_status=status))
        assert m.fix_type == NO_FIX and m.lat == -338688123


def test_fix_type_is_no_fix_while_there_is_no_position_whatever_the_unit_reports() -> None:
    ap = Autopilot(beside_an_autopilot())
    # A 3D fix at a latitude that is none: no position, so no fix to claim for it.
    m = ap.frame(nav(gps_status=3, lat=95.0))
    assert (m.fix_type, m.lat, m.lon) == (NO_FIX, 0, 0)
    assert ap.frame(nav(gps_status=4)).fix_type == 4
    ap.silence()  # what speaks next may be a rebooted unit
    m = ap.frame(nav(gps_status=1))
    assert (m.fix_type, m.lat, m.lon) == (NO_FIX, 0, 0)


# -- what is ignored without a fix ---------------------------------------------------------------


def test_before_the_first_fix_altitude_and_velocity_are_ignored_and_the_dops_sent() -> None:
    ap = Autopilot(beside_an_autopilot())
    m = ap.frame(nav(gps_status=1, hdop=99.99, vdop=99.99, **MOVING))
    assert m.ignore_flags == ACCURACIES | ALT | VEL
    assert (m.alt, m.vn, m.ve, m.vd) == (0.0, 0.0, 0.0, 0.0)
    # The receiver's "no fix" DOPs go as they are: ArduPilot keeps an ignored DOP's old value.
    assert round(m.hdop, 2) == 99.99 and round(m.vdop, 2) == 99.99


def test_after_a_fix_loss_the_ins_altitude_and_velocity_go_with_the_ins_position() -> None:
    ap = Autopilot(beside_an_autopilot())
    m = ap.frame(nav(gps_status=3, **MOVING))
    assert m.ignore_flags == ACCURACIES
    m = ap.frame(nav(gps_status=1, hdop=99.99, vdop=99.99, **MOVING))
    assert m.ignore_flags == ACCURACIES
    assert (m.vn, m.ve, m.vd) == (1.5, -2.0, 0.25) and m.alt == 58.0
    assert round(m.hdop, 2) == 99.99


def test_without_gps_time_the_time_fields_are_zero() -> None:
    ap = Autopilot(beside_an_autopilot())
    m = ap.frame(nav(gps_status=1))
    # time_week 0 is ArduPilot's "no GPS time" (AP_GPS::time_epoch_usec); no flag exists for it.
    assert (m.time_usec, m.time_week, m.time_week_ms) == (0, 0, 0)
    m = ap.frame(nav(gps_status=3))
    assert m.time_week == 2369 and m.time_usec > 0


# -- yaw -----------------------------------------------------------------------------------------


def test_a_dual_antenna_heading_of_true_north_is_36000_and_none_without_a_fix() -> None:
    ap = Autopilot(beside_an_autopilot(dual_antenna=True))
    assert ap.frame(nav(gps_status=3, HDT=0.0)).yaw == 36000  # north, not "not available"
    assert ap.frame(nav(gps_status=3, HDT=math.radians(90.0))).yaw == 9000
    # The fix lost: the module's HDT (its last value, or 0) is no heading.
    for hdt in (0.0, math.radians(90.0)):
        assert ap.frame(nav(gps_status=1, HDT=hdt)).yaw == 0
    assert ap.frame(nav(gps_status=2, HDT=math.radians(90.0))).yaw == 0
    assert ap.frame(nav(gps_status=3, HDT=math.radians(90.0))).yaw == 9000


def test_gps_raw_int_has_the_same_yaw() -> None:
    t = beside_an_autopilot(dual_antenna=True)
    now = BOOT + 1.0
    for status, yaw in ((3, 36000), (1, 0), (3, 36000)):
        now += 0.5  # GPS_RAW_INT is sent when the fix changes
        msgs = over_the_wire(t.on_frame(wire(nav(gps_status=status, HDT=0.0)), now, UNIX))
        (raw,) = of_type(msgs, "GPS_RAW_INT")
        (gps,) = of_type(msgs, "GPS_INPUT")
        assert raw.yaw == gps.yaw == yaw, status


# -- the rate ------------------------------------------------------------------------------------


def test_by_default_a_10hz_unit_has_every_frame_sent() -> None:
    t = beside_an_autopilot(rate=MavlinkConfig().gps_input.rate)
    frame = wire(nav())
    sent = sum(
        len(of_type(t.on_frame(frame, BOOT + 1 + i / 10, UNIX), "GPS_INPUT")) for i in range(100)
    )
    assert sent == 100  # 10 Hz: a lost one leaves 200 ms, which ArduPilot does not count late


@pytest.mark.parametrize("rate", ["4", "4.99", "0", "1"])
def test_a_rate_ardupilot_cannot_use_is_a_config_error(tmp_path: Path, rate: str) -> None:
    path = write_config(tmp_path, f"[mavlink.gps_input]\nenabled = true\nrate = {rate}\n")
    result = navbridge("check-config", str(path))
    assert result.returncode == EX_CONFIG, result.stderr
    (line,) = result.stderr.strip().splitlines()
    assert line == (
        f"navbridge: config error: {path}: mavlink.gps_input.rate: {rate} is not a number "
        "at least 5 and at most 50"
    )


def test_an_endpoint_cap_is_off_or_a_rate_ardupilot_can_use(tmp_path: Path) -> None:
    head = '[mavlink]\nendpoints = ["udp:127.0.0.1:9"]\n[[mavlink.endpoint_limits]]\n'
    head += 'endpoint = "udp:127.0.0.1:9"\n'
    for cap in ("0", "5", "10"):
        load_config(write_config(tmp_path, f"{head}gps_input = {cap}\n"))
    with pytest.raises(ConfigError, match=r"gps_input: 2 is not a GPS_INPUT rate: 0 \(off\)"):
        load_config(write_config(tmp_path, f"{head}gps_input = 2\n"))


def test_a_ground_station_cannot_slow_it_below_5hz_but_may_turn_it_off() -> None:
    t, h = vehicle_parts(MavlinkConfig(gps_input={"enabled": True}))  # type: ignore[arg-type]

    def param_set(value: float) -> float:
        msg = mavlink.MAVLink_param_set_message(
            1, 1, b"RATE_GPS_INPUT", value, M.MAV_PARAM_TYPE_REAL32
        )
        (echo,) = h.handle(received(msg), 0.0).messages
        return echo.param_value

    assert param_set(4.0) == 10.0 and t.rate("gps_input") == 10.0  # refused: unchanged
    assert param_set(5.0) == 5.0
    assert param_set(0.0) == 0.0  # off
    assert param_set(-1.0) == -1.0  # with every frame
    gps_input = M.MAVLINK_MSG_ID_GPS_INPUT
    set_ = M.MAV_CMD_SET_MESSAGE_INTERVAL
    assert ack_of(h.handle(received(command_long(set_, gps_input, 250_000)), 0.0)) == (
        M.MAV_RESULT_DENIED
    )
    assert math.isinf(t.rate("gps_input"))
    for interval, hz in ((200_000, 5.0), (-1, 0.0), (0, 10.0)):
        answer = h.handle(received(command_long(set_, gps_input, interval)), 0.0)
        assert ack_of(answer) == M.MAV_RESULT_ACCEPTED and t.rate("gps_input") == hz
    with pytest.raises(ValueError):
        t.set_rate("gps_input", 4.0)


# -- a unit that sends fewer frames than GPS_INPUT needs ---------------------------------------


def run_unit(t: Translator, hz: float, seconds: float, start: float) -> tuple[list, list, float]:
    """A unit sending ``hz`` frames/s (each up to 20 ms late) for ``seconds``, ticked every
    0.25 s: the STATUSTEXTs and log lines the ticks gave, and the time at the end."""
    texts: list[Any] = []
    notes: list[Any] = []
    frame = wire(nav())
    n = round(hz * seconds)
    for i in range(n):
        at = start + i / hz + 0.02 * ((i * 7) % 3) / 2  # jitter, 0..20 ms
        t.on_frame(frame, at, UNIX)
        if int(at * 4) != int((start + (i + 1) / hz) * 4):
            out = t.tick(at, UNIX, True, stats())
            texts += of_type(over_the_wire(out.messages), "STATUSTEXT")
            notes += [e for e in out.events if isinstance(e, LineNote)]
    return texts, notes, start + n / hz


def test_frames_too_slow_for_ardupilot_are_said_once_and_so_is_their_return() -> None:
    t = beside_an_autopilot()
    texts, notes, now = run_unit(t, 4.0, 20.0, BOOT + 1.0)
    assert [(m.severity, m.text) for m in texts] == [
        (M.MAV_SEVERITY_WARNING, "NAV: 4.0 frames/s, GPS_INPUT needs 5 Hz")
    ]
    (note,) = notes
    assert note.warning and "below the 5 Hz ArduPilot needs" in note.message
    assert "set the unit to 10 Hz or more" in note.message
    texts, notes, _ = run_unit(t, 10.0, 20.0, now)
    assert [(m.severity, m.text) for m in texts] == [
        (M.MAV_SEVERITY_NOTICE, "NAV: frames often enough for GPS_INPUT")
    ]
    assert not notes[0].warning


@pytest.mark.parametrize("hz", [5.0, 10.0, 200.0])
def test_a_unit_at_5hz_or_more_is_enough(hz: float) -> None:
    texts, notes, _ = run_unit(beside_an_autopilot(), hz, 30.0, BOOT + 1.0)
    assert not texts and not notes


def test_slow_frames_say_nothing_without_gps_input() -> None:
    t = Translator(core(MavlinkConfig()).translator, BOOT)
    texts, notes, _ = run_unit(t, 2.0, 20.0, BOOT + 1.0)
    assert not texts and not notes
