"""dialect.constructor: the very message ``cls(...)`` gives, for every class it shortcuts."""

from __future__ import annotations

import random

from test_packer import CLASSES, arguments

from navbridge.mavlink.dialect import constructor, mavlink


def test_every_shortcut_builds_what_init_builds() -> None:
    rng = random.Random(5)
    shortcut = 0
    for cls in CLASSES:
        make = constructor(cls)
        if make is cls:
            continue
        shortcut += 1
        for _ in range(5):
            args = arguments(cls, rng, zeros=0.3)
            ours, theirs = make(*args), cls(*args)
            assert type(ours) is cls
            a, b = dict(vars(ours)), dict(vars(theirs))
            assert list(a) == list(b), cls.msgname
            header_a, header_b = a.pop("_header"), b.pop("_header")
            assert vars(header_a) == vars(header_b), cls.msgname
            assert repr(a) == repr(b), cls.msgname  # NaN included
            assert ours.get_type() == cls.msgname and ours.get_msgId() == cls.id
            assert str(ours) == str(theirs)
            encoder = mavlink.MAVLink(None, 7, 9)
            assert ours.pack(encoder) == theirs.pack(encoder), cls.msgname
    assert shortcut > 200


def test_extensions_keep_their_defaults() -> None:
    make = constructor(mavlink.MAVLink_gps_raw_int_message)
    msg = make(1, 3, 2, 3, 4, 5, 6, 7, 8, 9)
    assert (msg.alt_ellipsoid, msg.yaw) == (0, 0)
    assert make(1, 3, 2, 3, 4, 5, 6, 7, 8, 9, yaw=5).yaw == 5


def test_packing_one_message_leaves_the_others_alone() -> None:
    # The header and buffer a new message starts with are shared; pymavlink's pack replaces them.
    make = constructor(mavlink.MAVLink_attitude_message)
    first, second = make(1, 0.1, 0.2, 0.3, 0, 0, 0), make(2, 0.1, 0.2, 0.3, 0, 0, 0)
    first.pack(mavlink.MAVLink(None, 3, 4))
    assert first.get_srcSystem() == 3
    assert second.get_srcSystem() == 0 and second.get_msgbuf() == bytearray()


def test_char_fields_are_left_to_init() -> None:
    cls = mavlink.MAVLink_statustext_message
    assert constructor(cls) is cls
