"""The sans-I/O parts of the MAVLink citizen: parameters, stream control, who may command,
signing and its replay protection, per-endpoint caps. Messages are packed and parsed by
pymavlink, as they are on the wire.
"""

from __future__ import annotations

import hashlib
import math
import struct

import pytest
from helpers import core, nav_frame

from navbridge.config import MavlinkConfig
from navbridge.core.streams import STREAMS
from navbridge.mavlink.authority import Authority
from navbridge.mavlink.commands import CommandHandler
from navbridge.mavlink.dialect import mavlink
from navbridge.mavlink.endpoint_limits import endpoint_caps
from navbridge.mavlink.magcal import MagCalMachine
from navbridge.mavlink.params import REAL32, bridge_params
from navbridge.mavlink.signing import (
    START_MARGIN,
    SignedParser,
    SigningKeyError,
    SigningState,
    key_from_key_file,
    key_from_passphrase,
    signing_timestamp,
)
from navbridge.mavlink.streams import StreamControl
from navbridge.mavlink.translate import Translator
from navbridge.nav.decoder import DecoderStats

NOW = 1000.0
UNIX = 1_790_000_000.0  # 2026
KEY = hashlib.sha256(b"passphrase").digest()
ATTITUDE = mavlink.MAVLINK_MSG_ID_ATTITUDE


def bridge(cfg: MavlinkConfig | None = None, signed_only: bool = False, sources=()):
    cfg = cfg or MavlinkConfig()
    settings = core(cfg)
    t = Translator(settings.translator, boot_time=0.0)
    magcal = MagCalMachine(settings.magcal)
    params = bridge_params(t, magcal, t.identity)
    streams = StreamControl(t, DecoderStats)
    handler = CommandHandler(1, 1, magcal, params, streams, Authority(sources, signed_only))
    return t, handler


def robust_parser() -> SignedParser:
    """A parser as the bridge's: bad frames come back as BAD_DATA."""
    parser = SignedParser(None)
    parser.robust_parsing = True
    return parser


def wire(msg, src=(255, 190), signing: SigningState | None = None, parser=None):
    """``msg`` as a ground station sends it and the bridge's parser reads it."""
    sender = mavlink.MAVLink(None, *src)
    if signing is not None:
        signing.attach(sender)
    data = msg.pack(sender)
    parser = parser or robust_parser()
    out = parser.parse_buffer(data)
    assert out and len(out) == 1
    return out[0]


def command(cmd: int, *p: float):
    p7 = [*p, 0, 0, 0, 0, 0, 0, 0][:7]
    return mavlink.MAVLink_command_long_message(1, 1, cmd, 0, *p7)


def ack_of(answer) -> int:
    assert answer.messages[0].get_type() == "COMMAND_ACK"
    return answer.messages[0].result


# -- parameters ------------------------------------------------------------------------------


def test_every_parameter_is_a_float_whose_value_is_the_value() -> None:
    # QGroundControl and MAVSDK read an INT32 bytewise, MAVProxy as a float, for a vehicle that
    # is neither ArduPilot nor PX4: only a REAL32 reads the same in all of them.
    _, h = bridge()
    listed = h.handle(wire(mavlink.MAVLink_param_request_list_message(1, 0)), NOW).messages
    assert {m.param_type for m in listed} == {REAL32}
    values = {m.param_id: m.param_value for m in listed}
    assert values["SYSID_THISMAV"] == 1.0 and values["SYSID_COMPID"] == 1.0
    assert values["SYSID_MAV_TYPE"] == mavlink.MAV_TYPE_GENERIC and values["DEV_DUAL_ANTENNA"] == 0
    answer = h.handle(wire(command(mavlink.MAV_CMD_REQUEST_MESSAGE, 148)), NOW)
    caps = answer.messages[1].capabilities
    assert caps & mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    assert not caps & mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE


def test_every_parameter_has_the_count_and_its_own_index() -> None:
    _, h = bridge()
    answer = h.handle(wire(mavlink.MAVLink_param_request_list_message(1, 0)), NOW)
    values = answer.messages
    assert [m.param_index for m in values] == list(range(len(values)))
    assert {m.param_count for m in values} == {len(values)}
    assert all(len(m.param_id) <= 16 for m in values)
    assert "RATE_GPS_INPUT" not in {m.param_id for m in values}  # GPS_INPUT is off


def test_param_set_changes_the_rate_and_refusals_are_counted() -> None:
    t, h = bridge()

    def param_set(name: str, value: float) -> float:
        msg = mavlink.MAVLink_param_set_message(1, 1, name.encode(), value, REAL32)
        (echo,) = h.handle(wire(msg), NOW).messages
        assert echo.param_id == name
        return echo.param_value

    assert param_set("RATE_ATTITUDE", 10.0) == 10.0 and t.rate("attitude") == 10.0
    assert param_set("RATE_ATTITUDE", -1.0) == -1.0 and math.isinf(t.rate("attitude"))
    assert param_set("RATE_ATTITUDE", -2.0) == -1.0  # out of range: unchanged
    assert param_set("RATE_ATTITUDE", math.nan) == -1.0
    assert param_set("RATE_HEARTBEAT", 0.0) == 1.0  # HEARTBEAT cannot be turned off
    assert param_set("RATE_HEARTBEAT", 0.1) == 1.0  # nor slowed below 0.2 Hz
    assert h.params.stats.sets == 2 and h.params.stats.refused == 4
    h.handle(wire(mavlink.MAVLink_param_set_message(1, 1, b"NO_SUCH", 1.0, REAL32)), NOW)
    assert h.params.stats.unknown == 1


@pytest.mark.parametrize("param_type", [0, 7, 8, 10, 11, 255])
def test_param_set_with_a_type_a_float_cannot_carry_is_refused(param_type: int) -> None:
    # 255 is no MAV_PARAM_TYPE; 7, 8, 10 are 64-bit types that PARAM_SET's float cannot carry.
    t, h = bridge()
    msg = mavlink.MAVLink_param_set_message(1, 1, b"RATE_ATTITUDE", 10.0, param_type)
    (echo,) = h.handle(wire(msg), NOW).messages
    assert (echo.param_id, echo.param_value, echo.param_type) == ("RATE_ATTITUDE", -1.0, REAL32)
    assert math.isinf(t.rate("attitude"))  # unchanged: every frame
    assert h.params.stats.refused == 1 and h.params.stats.sets == 0


def test_integer_parameters_take_whole_numbers_in_any_integer_type() -> None:
    t, h = bridge()

    def param_set(name: str, value: float, param_type: int = REAL32) -> float:
        msg = mavlink.MAVLink_param_set_message(1, 1, name.encode(), value, param_type)
        (echo,) = h.handle(wire(msg), NOW).messages
        return echo.param_value

    assert param_set("DEV_DUAL_ANTENNA", 1.0) == 1.0 and t.dual_antenna
    assert param_set("DEV_DUAL_ANTENNA", 0.0, mavlink.MAV_PARAM_TYPE_INT32) == 0.0
    assert param_set("DEV_DUAL_ANTENNA", 1.0, mavlink.MAV_PARAM_TYPE_UINT8) == 1.0
    assert param_set("DEV_DUAL_ANTENNA", 0.5) == 1.0  # not a whole number: unchanged
    assert param_set("DEV_DUAL_ANTENNA", 2.0) == 1.0  # out of range
    # The bytewise INT32 0 a client might send by mistake is 0.0; 1 is 1.4e-45, not whole.
    assert param_set("DEV_DUAL_ANTENNA", 1.4e-45, mavlink.MAV_PARAM_TYPE_INT32) == 1.0
    assert param_set("SYSID_THISMAV", 7.0) == 1.0  # read-only
    assert h.params.stats.sets == 3 and h.params.stats.refused == 4


# -- streams ---------------------------------------------------------------------------------


def test_message_interval_semantics() -> None:
    t, h = bridge()
    set_, get = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL
    answer = h.handle(wire(command(set_, ATTITUDE, 250_000)), NOW)
    assert ack_of(answer) == mavlink.MAV_RESULT_ACCEPTED and t.rate("attitude") == 4.0
    assert answer.messages[1].interval_us == 250_000
    h.handle(wire(command(set_, ATTITUDE, -1)), NOW)
    assert t.rate("attitude") == 0
    assert h.handle(wire(command(get, ATTITUDE)), NOW).messages[1].interval_us == -1
    h.handle(wire(command(set_, ATTITUDE, 0)), NOW)
    assert math.isinf(t.rate("attitude"))  # the configured "frame"
    # Before any frame, "every frame" has no interval to tell: 0, not available.
    assert h.handle(wire(command(get, ATTITUDE)), NOW).messages[1].interval_us == 0
    assert h.handle(wire(command(get, 27)), NOW).messages[1].interval_us == 0  # RAW_IMU: never


def test_an_interval_longer_than_int32_is_answered_and_packs() -> None:
    # Found by the MAVLink input fuzzer: 13354863616 µs (3.7 h) overflowed interval_us (int32).
    # Such an interval is DENIED (MESSAGE_INTERVAL could not say it); a rate that slow can
    # still come from RATE_ATTITUDE, and its interval is then the longest int32 µs.
    _, h = bridge()
    set_, get = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL
    answer = h.handle(wire(command(set_, ATTITUDE, 13_354_863_616)), NOW)
    assert ack_of(answer) == mavlink.MAV_RESULT_DENIED
    h.handle(wire(mavlink.MAVLink_param_set_message(1, 1, b"RATE_ATTITUDE", 1e-4, REAL32)), NOW)
    reply = h.handle(wire(command(get, ATTITUDE)), NOW).messages[1]
    assert reply.interval_us == 2**31 - 1
    reply.pack(mavlink.MAVLink(None, 1, 1))  # a ground station can be told
    # And a MAVLink 2 message id beyond MESSAGE_INTERVAL's uint16 field (fuzzer again).
    get = mavlink.MAV_CMD_GET_MESSAGE_INTERVAL
    answer = h.handle(wire(command(get, 0x10000)), NOW)
    assert ack_of(answer) == mavlink.MAV_RESULT_UNSUPPORTED and len(answer.messages) == 1


def test_an_interval_between_minus_one_and_zero_is_denied_and_the_rate_kept() -> None:
    # Found by the MAVLink input fuzzer: -0.0000468 µs became a negative rate and the handler
    # failed. Only -1 (off) and 0 (default) are special; other negatives mean nothing.
    t, h = bridge()
    set_ = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
    h.handle(wire(command(set_, ATTITUDE, 250_000)), NOW)
    for bad in (-0.5, -4.68e-5, -2.0):
        answer = h.handle(wire(command(set_, ATTITUDE, bad)), NOW)
        assert ack_of(answer) == mavlink.MAV_RESULT_DENIED
        assert t.rate("attitude") == 4.0


def test_an_interval_shorter_than_any_frame_means_every_frame_and_its_parameter_packs() -> None:
    # Found by the MAVLink input fuzzer: 9.4e-38 µs became a rate of 1e43 Hz, which the
    # RATE_ATTITUDE parameter (float32) could not report, so PARAM_REQUEST_LIST failed.
    t, h = bridge()
    set_ = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
    for tiny in (9.4e-38, 0.5, 999.0):
        answer = h.handle(wire(command(set_, ATTITUDE, tiny)), NOW)
        assert ack_of(answer) == mavlink.MAV_RESULT_ACCEPTED
        assert math.isinf(t.rate("attitude"))
    listed = h.handle(wire(mavlink.MAVLink_param_request_list_message(1, 1)), NOW).messages
    rate = next(m for m in listed if m.param_id == "RATE_ATTITUDE")
    assert rate.param_value == -1.0  # with every frame
    packer = mavlink.MAVLink(None, 1, 1)
    for msg in listed:
        msg.pack(packer)
    h.handle(wire(command(set_, ATTITUDE, 1001.0)), NOW)
    assert t.rate("attitude") == 1e6 / 1001.0


HEARTBEAT = mavlink.MAVLINK_MSG_ID_HEARTBEAT


@pytest.mark.parametrize(
    "interval",
    [2147483647, 3.4e38, -1, 6_000_000, 5_000_001, math.nan, math.inf, -math.inf, -0.5, 1e10],
)
def test_heartbeat_is_never_turned_off_or_slowed_below_its_floor(interval: float) -> None:
    t, h = bridge()
    set_ = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
    for msg in (
        command(set_, HEARTBEAT, interval),
        mavlink.MAVLink_command_int_message(
            1, 1, 0, set_, 0, 0, HEARTBEAT, interval, 0, 0, 0, 0, 0
        ),
    ):
        answer = h.handle(wire(msg), NOW)
        assert ack_of(answer) == mavlink.MAV_RESULT_DENIED and len(answer.messages) == 1
        assert t.rate("heartbeat") == 1.0
    # And nothing else sets it: REQUEST_DATA_STREAM has HEARTBEAT in no group.
    h.handle(wire(mavlink.MAVLink_request_data_stream_message(1, 1, 0, 0, 0)), NOW)
    assert t.rate("heartbeat") == 1.0
    with pytest.raises(ValueError):
        t.set_rate("heartbeat", 0.1)


def test_heartbeat_intervals_down_to_the_floor_and_back_to_the_default() -> None:
    t, h = bridge()
    set_ = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
    answer = h.handle(wire(command(set_, HEARTBEAT, 5_000_000)), NOW)
    assert ack_of(answer) == mavlink.MAV_RESULT_ACCEPTED and t.rate("heartbeat") == 0.2
    assert answer.messages[1].interval_us == 5_000_000
    assert ack_of(h.handle(wire(command(set_, HEARTBEAT, 100_000)), NOW)) == 0
    assert t.rate("heartbeat") == 10.0
    assert ack_of(h.handle(wire(command(set_, HEARTBEAT, 0)), NOW)) == 0  # the default
    assert t.rate("heartbeat") == 1.0


@pytest.mark.parametrize(
    ("interval", "result", "hz"),
    [
        (0, mavlink.MAV_RESULT_ACCEPTED, 5.0),  # the configured rate
        (-1, mavlink.MAV_RESULT_ACCEPTED, 0.0),  # off
        # The longest int32 µs a float32 parameter carries; 2147483647 arrives as 2**31, longer
        # than MESSAGE_INTERVAL.interval_us can say.
        (2147483520, mavlink.MAV_RESULT_ACCEPTED, 1e6 / 2147483520),
        (2147483647, mavlink.MAV_RESULT_DENIED, 4.0),
        (3.4e38, mavlink.MAV_RESULT_DENIED, 4.0),
        (math.nan, mavlink.MAV_RESULT_DENIED, 4.0),
        (math.inf, mavlink.MAV_RESULT_DENIED, 4.0),
        (-math.inf, mavlink.MAV_RESULT_DENIED, 4.0),
    ],
)
def test_interval_edge_cases_for_every_other_message(interval, result, hz) -> None:
    t, h = bridge()
    set_ = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
    for name, msg_id in ((s.name, s.msg_id) for s in STREAMS):
        if name in ("heartbeat", "gps_input"):
            continue
        t.set_rate(name, 4.0)
        answer = h.handle(wire(command(set_, msg_id, interval)), NOW)
        assert ack_of(answer) == result, name
        expected = t.configured_rate(name) if interval == 0 else hz
        assert t.rate(name) == expected, name
        for reply in answer.messages[1:]:
            reply.pack(mavlink.MAVLink(None, 1, 1))  # every answer can be sent


def test_request_message_before_and_after_the_first_frame() -> None:
    t, h = bridge()
    req = mavlink.MAV_CMD_REQUEST_MESSAGE
    result = ack_of(h.handle(wire(command(req, ATTITUDE)), NOW))
    assert result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    t.on_frame(nav_frame(), NOW, UNIX)
    answer = h.handle(wire(command(req, ATTITUDE)), NOW)
    assert ack_of(answer) == mavlink.MAV_RESULT_ACCEPTED
    assert answer.messages[1].get_type() == "ATTITUDE"
    assert math.isclose(answer.messages[1].roll, nav_frame().roll, abs_tol=1e-6)
    answer = h.handle(wire(command(req, mavlink.MAVLINK_MSG_ID_SYS_STATUS)), NOW)
    assert answer.messages[1].get_type() == "SYS_STATUS"
    # The old way QGroundControl asked for AUTOPILOT_VERSION.
    caps_cmd = mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
    answer = h.handle(wire(command(caps_cmd, 1)), NOW)
    assert answer.messages[1].get_type() == "AUTOPILOT_VERSION"


@pytest.mark.parametrize(
    "ask",
    [
        command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION),  # MAVSDK
        command(mavlink.MAV_CMD_GET_HOME_POSITION),
    ],
)
def test_home_position_on_request_once_home_is_known(ask) -> None:
    t, h = bridge()
    assert ack_of(h.handle(wire(ask), NOW)) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    t.on_frame(nav_frame(gps_status=2), NOW, UNIX)  # a 2D fix is no home
    answer = h.handle(wire(ask), NOW)
    assert ack_of(answer) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    assert len(answer.messages) == 1
    frame = nav_frame(gps_status=3)
    t.on_frame(frame, NOW + 1, UNIX)
    answer = h.handle(wire(ask), NOW + 2)
    assert ack_of(answer) == mavlink.MAV_RESULT_ACCEPTED
    home = answer.messages[1]
    assert home.get_type() == "HOME_POSITION"
    assert (home.latitude, home.longitude) == (round(frame.lat * 1e7), round(frame.lon * 1e7))
    assert home.altitude == round(frame.alt * 1000)


def test_request_data_stream_sets_a_group_and_stops_it() -> None:
    t, h = bridge()
    extended_status = mavlink.MAV_DATA_STREAM_EXTENDED_STATUS
    h.handle(wire(mavlink.MAVLink_request_data_stream_message(1, 1, extended_status, 3, 1)), NOW)
    assert t.rate("sys_status") == 3 and t.rate("gps_raw_int") == 3
    assert math.isinf(t.rate("attitude"))  # another group: unchanged
    h.handle(wire(mavlink.MAVLink_request_data_stream_message(1, 1, 0, 0, 0)), NOW)  # ALL, stop
    assert t.rate("attitude") == 0 and t.rate("heartbeat") == 1.0  # HEARTBEAT is in no group


def test_timesync_is_answered_and_answers_are_not() -> None:
    _, h = bridge()
    (reply,) = h.handle(wire(mavlink.MAVLink_timesync_message(0, 42)), NOW).messages
    assert reply.tc1 == round(NOW * 1e9) and reply.ts1 == 42
    assert h.handle(wire(mavlink.MAVLink_timesync_message(5, 42)), NOW) is None


# -- who may command -------------------------------------------------------------------------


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
    _, h = bridge(sources=sources)
    msg = wire(command(mavlink.MAV_CMD_REQUEST_MESSAGE, 148), src=(src_system, 190))
    result = ack_of(h.handle(msg, NOW, UNIX, host))
    assert (result == mavlink.MAV_RESULT_ACCEPTED) is allowed
    assert h.stats.denied == (0 if allowed else 1)
    assert h.authority.stats.source == (0 if allowed else 1)


def test_with_signing_an_unsigned_command_is_denied_even_if_it_got_through() -> None:
    # The parser's callback keeps unsigned commands out; this is the second lock.
    _, h = bridge(signed_only=True)
    result = ack_of(h.handle(wire(command(42424, 0, 0, 1)), NOW, UNIX, "127.0.0.1"))
    assert result == mavlink.MAV_RESULT_DENIED and h.authority.stats.unsigned == 1


# -- signing ---------------------------------------------------------------------------------


def test_keys() -> None:
    assert key_from_passphrase(b"secret\n") == hashlib.sha256(b"secret").digest()
    assert key_from_passphrase(b"secret\r\n") == hashlib.sha256(b"secret").digest()
    assert key_from_key_file(KEY) == KEY
    assert key_from_key_file(KEY.hex().encode() + b"\n") == KEY
    for bad in (b"", b"short", b"z" * 64):
        with pytest.raises(SigningKeyError):
            key_from_key_file(bad)
    with pytest.raises(SigningKeyError):
        key_from_passphrase(b"\n")


def signed_pair(unix: float = UNIX, allow_unsigned: bool = False):
    bridge_state = SigningState(KEY, allow_unsigned, unix)
    parser = robust_parser()
    bridge_state.attach(parser)
    gcs_state = SigningState(KEY, False, unix + 1)  # a ground station a second later
    return bridge_state, parser, gcs_state


def test_unsigned_and_forged_commands_never_get_through() -> None:
    for allow_unsigned in (False, True):
        _, parser, _ = signed_pair(allow_unsigned=allow_unsigned)
        forger = SigningState(hashlib.sha256(b"guess").digest(), False, UNIX + 1)
        for signing in (None, forger):
            sender = mavlink.MAVLink(None, 255, 190)
            if signing is not None:
                signing.attach(sender)
            out = parser.parse_buffer(command(42424).pack(sender))
            assert out[0].get_type() == "BAD_DATA"
        # A heartbeat is admitted unsigned; a parameter read only with allow_unsigned.
        hb = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
        assert not wire(hb, parser=parser).get_signed()
        read = mavlink.MAVLink_param_request_list_message(1, 0)
        out = parser.parse_buffer(read.pack(mavlink.MAVLink(None, 255, 190)))
        assert (out[0].get_type() == "PARAM_REQUEST_LIST") is allow_unsigned


def test_a_forged_frame_with_a_huge_timestamp_does_not_lock_the_sender_out() -> None:
    _, parser, gcs = signed_pair()
    forger = SigningState(hashlib.sha256(b"guess").digest(), False, UNIX + 10**6)
    forger.signing.link_id = gcs.signing.link_id
    bad = command(42424).pack(_sender(forger))
    assert parser.parse_buffer(bad)[0].get_type() == "BAD_DATA"
    assert wire(command(42424), signing=gcs, parser=parser).get_signed()


def _sender(signing: SigningState) -> mavlink.MAVLink:
    sender = mavlink.MAVLink(None, 255, 190)
    signing.attach(sender)
    return sender


def test_a_saved_state_refuses_a_replay_even_when_the_clock_went_back() -> None:
    state, parser, gcs = signed_pair()
    packet = command(42424).pack(_sender(gcs))
    assert parser.parse_buffer(packet)[0].get_signed()
    assert parser.parse_buffer(packet)[0].get_type() == "BAD_DATA"  # the same bytes again
    saved = state.dump()

    # A restart whose clock is an hour behind (a board without a real-time clock).
    def restarted(load: bool) -> SignedParser:
        again = SigningState(KEY, False, UNIX - 3600)
        if load:
            again.load(saved)
            assert again.signing.timestamp >= state.signing.timestamp + START_MARGIN
        p = robust_parser()
        again.attach(p)
        return p

    assert restarted(load=False).parse_buffer(packet)[0].get_signed()  # the window a save shuts
    assert restarted(load=True).parse_buffer(packet)[0].get_type() == "BAD_DATA"
    with pytest.raises(ValueError):
        SigningState(KEY, False, UNIX).load(b"{not json")


def test_the_outgoing_timestamp_follows_the_clock_and_never_goes_back() -> None:
    state = SigningState(KEY, False, UNIX)
    state.advance(UNIX + 60)
    assert state.signing.timestamp == signing_timestamp(UNIX + 60)
    state.advance(UNIX)
    assert state.signing.timestamp == signing_timestamp(UNIX + 60)
    assert signing_timestamp(0.0) == 0  # a clock before 2015


# -- per-endpoint caps -----------------------------------------------------------------------


def test_endpoint_caps_and_gps_input_endpoints() -> None:
    cfg = MavlinkConfig(
        endpoints=["udp:127.0.0.1:14550", "udpin:0.0.0.0:14551"],
        endpoint_limits=[{"endpoint": "udpin:0.0.0.0:14551", "attitude": 2, "vfr_hud": 0}],
        gps_input={"enabled": True, "endpoints": ["udp:127.0.0.1:14550"]},
    )
    caps = endpoint_caps(core(cfg).caps)
    radio, gcs = cfg.parsed_endpoints()[1], cfg.parsed_endpoints()[0]
    assert gcs not in caps
    limits = caps[radio]
    gps_input = mavlink.MAVLINK_MSG_ID_GPS_INPUT
    assert limits.caps == {ATTITUDE: 2.0, mavlink.MAVLINK_MSG_ID_VFR_HUD: 0.0, gps_input: 0.0}
    sent = sum(limits.passes(ATTITUDE, 0.02 * i) for i in range(200))  # 50 Hz for 4 s
    assert sent == 8
    assert not limits.passes(gps_input, 0.0) and limits.passes(mavlink.MAVLINK_MSG_ID_SYS_STATUS, 0)


def test_beside_an_autopilot_broadcasts_are_left_to_it_except_the_parameter_list() -> None:
    cfg = MavlinkConfig(identity="component")
    settings = core(cfg)
    t = Translator(settings.translator, boot_time=0.0)
    magcal = MagCalMachine(settings.magcal)
    params = bridge_params(t, magcal, t.identity)
    h = CommandHandler(1, 220, magcal, params, broadcast=False)
    to_any = mavlink.MAVLink_command_long_message(1, 0, 400, 0, 1, 0, 0, 0, 0, 0, 0)  # arm
    assert h.handle(wire(to_any), NOW) is None and h.stats.not_for_us == 1
    assert h.handle(wire(mavlink.MAVLink_mission_request_list_message(1, 0, 0)), NOW) is None
    listing = h.handle(wire(mavlink.MAVLink_param_request_list_message(1, 0)), NOW)
    assert len(listing.messages) == len(params)
    to_us = mavlink.MAVLink_command_long_message(1, 220, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    assert ack_of(h.handle(wire(to_us), NOW)) == mavlink.MAV_RESULT_UNSUPPORTED


# -- MAVFTP ------------------------------------------------------------------------------------

FTP_HEADER = struct.Struct("<HBBBBBBI")  # seq, session, opcode, size, req_opcode, burst, pad, ofs


def ftp(opcode: int, data: bytes = b"", seq: int = 7, session: int = 3, target=(1, 1)):
    payload = FTP_HEADER.pack(seq, session, opcode, len(data), 0, 0, 0, 0) + data
    return mavlink.MAVLink_file_transfer_protocol_message(
        0, *target, list(payload.ljust(251, b"\0"))
    )


def ftp_reply(answer) -> tuple:
    (msg,) = answer.messages
    assert (msg.target_system, msg.target_component) == (255, 190)  # back to the asker
    seq, session, opcode, size, req_opcode, _, _, _ = FTP_HEADER.unpack_from(bytes(msg.payload))
    return seq, session, opcode, req_opcode, bytes(msg.payload[12 : 12 + size])


def test_ftp_is_refused_at_once_so_clients_fall_back() -> None:
    _, h = bridge()
    # MAVProxy's parameter download: OpenFileRO "@PARAM/param.pck?withdefaults=1".
    opened = h.handle(wire(ftp(4, b"@PARAM/param.pck?withdefaults=1")), NOW)
    assert ftp_reply(opened) == (8, 3, 129, 4, bytes((10,)))  # NAK FileNotFound, seq + 1
    assert ftp_reply(h.handle(wire(ftp(16, b"/", seq=65535)), NOW)) == (0, 3, 129, 16, b"\x0a")
    assert ftp_reply(h.handle(wire(ftp(6, b"new.txt")), NOW))[2:] == (129, 6, bytes((7,)))
    assert ftp_reply(h.handle(wire(ftp(1)), NOW))[2:] == (128, 1, b"")  # terminate: nothing open
    assert h.stats.ftp == 4


def test_ftp_for_others_and_ftp_replies_get_no_answer() -> None:
    _, h = bridge()
    assert h.handle(wire(ftp(4, b"x", target=(1, 220))), NOW) is None  # another component
    assert h.handle(wire(ftp(4, b"x", target=(2, 1))), NOW) is None  # another system
    assert h.stats.not_for_us == 2
    assert h.handle(wire(ftp(129, b"\x0a")), NOW) is None  # a NAK: never answered
    assert h.handle(wire(ftp(128)), NOW) is None
    assert h.stats.ftp == 0
