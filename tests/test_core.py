"""The Core without I/O: bytes and frames in with ``now``, one Output out, the counters counted.

No port, socket, file or clock: the time is a number handed in, as the daemon hands it.
"""

from __future__ import annotations

from helpers import BOOT, UNIX, nav_bytes, nav_frame

from navbridge.config import Config, core_settings
from navbridge.core.core import Core
from navbridge.core.state import (
    ActivityChanged,
    AttitudeBaseChanged,
    CalibrationChanged,
    DeviceNews,
    FixChanged,
    SerialState,
    Snapshot,
)
from navbridge.mavlink.dialect import mavlink
from navbridge.mavlink.dialect import message_of as mavlink_message
from navbridge.mavlink.signing import robust_parser
from navbridge.nav.encoder import encode_magcal_status
from navbridge.nav.frames import CompassCalState, MagCalAction, MagCalStatus
from navbridge.nav.names import STATE_GYRO_FAULT

START_MAG_CAL = mavlink.MAV_CMD_DO_START_MAG_CAL
REQUEST_MESSAGE = mavlink.MAV_CMD_REQUEST_MESSAGE
GCS = ("192.0.2.7", 14550)


def _core(**sections: object) -> Core:
    return Core(core_settings(Config.model_validate(sections)), boot_time=BOOT)


def _names(messages: list) -> list[str]:
    return [m[0].msgname if isinstance(m, tuple) else m.get_type() for m in messages]


def _gcs_bytes(*messages: object, src: tuple[int, int] = (255, 190)) -> bytes:
    sender = mavlink.MAVLink(None, *src)
    return b"".join(m.pack(sender) for m in messages)  # type: ignore[attr-defined]


def _snapshot(core: Core, now: float) -> Snapshot:
    return core.snapshot(now, SerialState("/dev/nav", 115200, True), (), None, False, None)


def test_a_frame_gives_its_messages_and_is_counted() -> None:
    core = _core()
    core.tick(BOOT, UNIX, True)
    frames = core.decoder.feed(nav_bytes())
    out = core.on_frames(frames, BOOT + 0.01, UNIX + 0.01)
    names = _names(out.messages)
    # The streams sent with every frame at the default rates, the first frame of the stream.
    for name in ("ATTITUDE", "GLOBAL_POSITION_INT", "GPS_RAW_INT", "VFR_HUD"):
        assert name in names
    assert out.device == [] and out.frames == []  # nobody asked for the frames
    packets, sent = core.pack(out.messages, lambda cls, exc: None)
    assert len(packets) == len(out.messages)
    snap = _snapshot(core, BOOT + 0.01)
    assert snap.decoder.frames_decoded == 1
    assert snap.mavlink.sent["ATTITUDE"] == 1
    assert sum(snap.mavlink.sent.values()) == len(sent)
    assert snap.device.frames == 1 and not snap.device.silent  # the translator's, assembled


def test_the_frames_of_one_read_keep_their_order_and_go_to_observers_when_asked() -> None:
    core = _core()
    core.observe_frames = True
    core.tick(BOOT, UNIX, True)
    # A calibration under way: the unit's 0xA1 answer gets MAG_CAL_PROGRESS, after the messages
    # of the NavFrame read before it in the same chunk.
    result, started = core.calibrate(START_MAG_CAL, [0.0] * 7, BOOT, "mavlink")
    assert result == mavlink.MAV_RESULT_ACCEPTED
    assert started.device == [MagCalAction.START]
    running = CompassCalState(0.0, 0.0, 1.0, 0, 0b001, 2, 1, 40, bytes(10))  # step 1, 40 %
    idle = [CompassCalState(0.0, 0.0, 0.0, slot, 0, 0, 0, 0, bytes(10)) for slot in (1, 2)]
    status = MagCalStatus((running, *idle))
    data = nav_bytes() + encode_magcal_status(status)
    out = core.on_frames(core.decoder.feed(data), BOOT + 0.2, UNIX + 0.2)
    names = _names(out.messages)
    assert "ATTITUDE" in names and "MAG_CAL_PROGRESS" in names
    assert names.index("ATTITUDE") < names.index("MAG_CAL_PROGRESS")
    # The first frame's changes (streaming now, its attitude base), then the calibration's.
    assert [type(e) for e in out.events] == [
        ActivityChanged,
        AttitudeBaseChanged,
        CalibrationChanged,
    ]
    ((frame, position_valid),) = out.frames
    assert frame == core.decoder.feed(nav_bytes())[0]
    assert position_valid  # the sample frame has a 3D fix
    assert out.frames_at == (BOOT + 0.2, UNIX + 0.2)


def test_a_frame_that_changes_the_device_state_brings_its_news_first() -> None:
    core = _core()
    core.tick(BOOT, UNIX, True)
    core.on_frames(core.decoder.feed(nav_bytes()), BOOT + 0.01, UNIX)
    # A gyro fault: an event for the observers, and a STATUSTEXT before the frame's messages.
    fault = nav_bytes(state=nav_frame().state | STATE_GYRO_FAULT)
    out = core.on_frames(core.decoder.feed(fault), BOOT + 0.02, UNIX)
    assert [type(e) for e in out.events] == [DeviceNews]
    assert "gyro" in out.events[0].text.lower()
    names = _names(out.messages)
    assert names[0] == "STATUSTEXT" and "ATTITUDE" in names


def test_a_command_long_gives_the_unit_command_and_one_ack() -> None:
    core = _core()
    parser = robust_parser()
    data = _gcs_bytes(mavlink.MAVLink_command_long_message(1, 1, START_MAG_CAL, 0, *[0.0] * 7))
    heard, out = core.on_datagram(data, parser, False, GCS, BOOT + 1.0, UNIX + 1.0)
    assert heard
    assert out is not None
    assert out.device == [MagCalAction.START]
    acks = [m for m in out.messages if m.get_type() == "COMMAND_ACK"]
    assert len(acks) == 1
    assert acks[0].command == START_MAG_CAL and acks[0].result == mavlink.MAV_RESULT_ACCEPTED
    snap = _snapshot(core, BOOT + 1.0)
    assert (snap.mavlink.datagrams_in, snap.mavlink.messages_in, snap.mavlink.commands) == (1, 1, 1)
    assert snap.calibration.state == "running"


def test_echoes_garbage_and_requests_over_the_limit_get_nothing() -> None:
    core = _core()
    parser = robust_parser()
    now = BOOT + 1.0
    # Our own HEARTBEAT back from a router: a good packet (its sender a peer), no answer.
    echo = _gcs_bytes(mavlink.MAVLink_heartbeat_message(2, 0, 0, 0, 4, 3), src=(1, 1))
    assert core.on_datagram(echo, parser, False, GCS, now, UNIX) == (True, None)
    assert core.inbound.own == 1
    # Bytes that are no MAVLink: not a peer, counted as bad.
    bad = bytearray(_gcs_bytes(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)))
    bad[-1] ^= 0xFF  # its CRC
    heard, out = core.on_datagram(bytes(bad), parser, False, GCS, now, UNIX)
    assert not heard and out is None
    assert core.inbound.bad > 0
    # A burst of requests from one sender in one datagram: those over its limit are dropped.
    request = mavlink.MAVLink_command_long_message(1, 1, REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    heard, out = core.on_datagram(_gcs_bytes(*[request] * 60), parser, False, GCS, now, UNIX)
    assert heard and out is not None
    answered = [m for m in out.messages if m.get_type() == "COMMAND_ACK"]
    dropped = _snapshot(core, now).mavlink.requests_dropped
    assert dropped > 0
    assert len(answered) + dropped == 60
    # A sender whose connection closed meanwhile: counted, nothing parsed.
    assert core.on_datagram(echo, None, True, GCS, now, UNIX) == (False, None)
    assert _snapshot(core, now).mavlink.datagrams_in == 4


def test_the_periodic_work_is_due_at_the_heartbeat_and_sends_it() -> None:
    core = _core()
    out = core.tick(BOOT, UNIX, True)
    assert "HEARTBEAT" in _names(out.messages)
    due = core.next_due(BOOT)
    assert due is not None and BOOT < due <= BOOT + 1.0
    assert "HEARTBEAT" not in _names(core.tick(BOOT + 0.5, UNIX + 0.5, True).messages)
    assert "HEARTBEAT" in _names(core.tick(BOOT + 1.0, UNIX + 1.0, True).messages)


def test_a_value_that_fits_no_field_is_left_out_and_counted() -> None:
    core = _core()
    failed: list[str] = []
    too_long = mavlink.MAVLink_message_interval_message(30, 2**40)  # interval_us is int32
    fine = mavlink.MAVLink_heartbeat_message(0, 0, 0, 0, 4, 3)
    packets, sent = core.pack([too_long, fine], lambda cls, exc: failed.append(cls.msgname))
    assert failed == ["MESSAGE_INTERVAL"] and [c.msgname for c in sent] == ["HEARTBEAT"]
    assert len(packets) == 1
    snap = _snapshot(core, BOOT)
    assert snap.mavlink.pack_errors == 1 and dict(snap.mavlink.sent) == {"HEARTBEAT": 1}


def _texts(messages: list) -> list[tuple[int, str]]:
    return [
        (m.severity, m.text)
        for m in (mavlink_message(x) for x in messages)
        if m.get_type() == "STATUSTEXT"
    ]


def test_each_change_is_told_as_it_comes_its_statustext_and_its_event_together() -> None:
    # The frame that loses the fix, the tick that finds the device silent, the frame that ends
    # the silence: each Output carries the STATUSTEXT and the event of that change, at once.
    core = _core(device={"silent_timeout": 1.0})
    core.tick(BOOT, UNIX, True)
    core.on_frames(core.decoder.feed(nav_bytes()), BOOT + 0.1, UNIX)
    lost = core.on_frames(core.decoder.feed(nav_bytes(gps_status=1)), BOOT + 0.2, UNIX)
    assert _texts(lost.messages) == [(mavlink.MAV_SEVERITY_WARNING, "NAV: GPS fix lost")]
    assert [(e.before, e.after) for e in lost.events if isinstance(e, FixChanged)] == [(3, 1)]
    # The same fix again: nothing more to tell.
    same = core.on_frames(core.decoder.feed(nav_bytes(gps_status=1)), BOOT + 0.3, UNIX)
    assert same.events == [] and _texts(same.messages) == []

    silent = core.tick(BOOT + 1.3, UNIX, True)
    assert _texts(silent.messages) == [
        (mavlink.MAV_SEVERITY_CRITICAL, "NAV: no data from device for 1 s")
    ]
    (went,) = silent.events
    assert isinstance(went, ActivityChanged) and (went.before, went.after) == (
        "streaming",
        "silent",
    )
    back = core.on_frames(core.decoder.feed(nav_bytes()), BOOT + 2.0, UNIX)
    assert _texts(back.messages)[0] == (mavlink.MAV_SEVERITY_NOTICE, "NAV: receiving device data")
    came, fix = back.events
    assert isinstance(came, ActivityChanged) and (came.before, came.after) == (
        "silent",
        "streaming",
    )
    assert isinstance(fix, FixChanged) and (fix.before, fix.after) == (1, 3)
    assert (mavlink.MAV_SEVERITY_INFO, "NAV: GPS 3D fix") in _texts(back.messages)


def test_heartbeat_and_sys_status_follow_the_state_the_events_tell() -> None:
    # CRITICAL and no healthy sensor while silent; ACTIVE again with the frame that says so.
    core = _core(device={"silent_timeout": 1.0})
    core.tick(BOOT, UNIX, True)
    core.on_frames(core.decoder.feed(nav_bytes()), BOOT + 0.1, UNIX)
    translator = core.translator
    assert translator.system_status() == mavlink.MAV_STATE_ACTIVE
    assert translator.sensor_health() != 0
    core.tick(BOOT + 1.2, UNIX, True)
    assert translator.system_status() == mavlink.MAV_STATE_CRITICAL
    assert translator.sensor_health() == 0
    core.on_frames(core.decoder.feed(nav_bytes()), BOOT + 1.5, UNIX)
    assert translator.system_status() == mavlink.MAV_STATE_ACTIVE
    core.tick(BOOT + 1.6, UNIX, False)  # the port lost
    assert translator.system_status() == mavlink.MAV_STATE_CRITICAL
