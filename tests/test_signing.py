"""MAVLink 2 signing in process: keys from a passphrase or a key file, the timestamp, and the
replay protection of the bridge's parser.

Messages are packed and parsed by pymavlink, as they are on the wire.
"""

from __future__ import annotations

import hashlib

import pytest
from helpers import command_long, received, robust_parser

from navbridge.mavlink.dialect import mavlink
from navbridge.mavlink.signing import (
    START_MARGIN,
    SignedParser,
    SigningKeyError,
    SigningState,
    key_from_key_file,
    key_from_passphrase,
    signing_timestamp,
)

UNIX = 1_790_000_000.0  # 2026
KEY = hashlib.sha256(b"passphrase").digest()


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
            out = parser.parse_buffer(command_long(42424).pack(sender))
            assert out[0].get_type() == "BAD_DATA"
        # A heartbeat is admitted unsigned; a parameter read only with allow_unsigned.
        hb = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
        assert not received(hb, parser=parser).get_signed()
        read = mavlink.MAVLink_param_request_list_message(1, 0)
        out = parser.parse_buffer(read.pack(mavlink.MAVLink(None, 255, 190)))
        assert (out[0].get_type() == "PARAM_REQUEST_LIST") is allow_unsigned


def test_a_forged_frame_with_a_huge_timestamp_does_not_lock_the_sender_out() -> None:
    _, parser, gcs = signed_pair()
    forger = SigningState(hashlib.sha256(b"guess").digest(), False, UNIX + 10**6)
    forger.signing.link_id = gcs.signing.link_id
    bad = command_long(42424).pack(_sender(forger))
    assert parser.parse_buffer(bad)[0].get_type() == "BAD_DATA"
    assert received(command_long(42424), signing=gcs, parser=parser).get_signed()


def _sender(signing: SigningState) -> mavlink.MAVLink:
    sender = mavlink.MAVLink(None, 255, 190)
    signing.attach(sender)
    return sender


def test_a_saved_state_refuses_a_replay_even_when_the_clock_went_back() -> None:
    state, parser, gcs = signed_pair()
    packet = command_long(42424).pack(_sender(gcs))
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
