"""The fast packer against pymavlink's own ``pack``: the same bytes, for every message of the
dialect, over many values, header fields and truncations; pymavlink's path when signing."""

from __future__ import annotations

import inspect
import math
import random
import struct
from typing import Any

import pytest

from navbridge.mavlink import packer as packer_module
from navbridge.mavlink.dialect import mavlink
from navbridge.mavlink.packer import Packer

CLASSES = sorted(mavlink.mavlink_map.values(), key=lambda c: c.id)

_INT_RANGES = {
    "uint8_t": (0, 2**8 - 1),
    "int8_t": (-(2**7), 2**7 - 1),
    "uint16_t": (0, 2**16 - 1),
    "int16_t": (-(2**15), 2**15 - 1),
    "uint32_t": (0, 2**32 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
}


def _scalar(rng: random.Random, ftype: str, zeros: float) -> Any:
    if rng.random() < zeros:
        return 0.0 if ftype in ("float", "double") else 0
    if ftype in ("float", "double"):
        return rng.choice(
            [rng.uniform(-1e6, 1e6), rng.uniform(-1.0, 1.0), math.nan, math.inf, -0.0, 1e-40]
        )
    lo, hi = _INT_RANGES[ftype]
    return rng.choice([lo, hi, rng.randint(lo, hi), 1])


def arguments(cls: type, rng: random.Random, zeros: float) -> list[Any]:
    """Constructor arguments (fieldnames order) of plausible random values."""
    args = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        length = cls.array_lengths[cls.ordered_fieldnames.index(name)]
        if ftype == "char":
            n = rng.randint(0, length) if rng.random() > zeros else 0
            args.append(bytes(rng.randint(1, 127) for _ in range(n)))
        elif length:
            args.append([_scalar(rng, ftype, zeros) for _ in range(length)])
        else:
            args.append(_scalar(rng, ftype, zeros))
    return args


def test_every_class_is_planned() -> None:
    # No silent fallback: the shortcut covers the whole dialect.
    assert all(packer_module._plan(cls) is not None for cls in CLASSES)


@pytest.mark.parametrize("seed", range(4))
def test_same_bytes_as_pymavlink_for_every_message(seed: int) -> None:
    rng = random.Random(seed)
    checked = 0
    for cls in CLASSES:
        for _ in range(6):
            mav = mavlink.MAVLink(None, rng.randint(0, 255), rng.randint(0, 255))
            mav.seq = rng.randint(0, 255)
            # Some all-zero payloads (truncated to one byte), some with zero tails, some dense.
            zeros = rng.choice([0.0, 0.5, 1.0])
            args = arguments(cls, rng, zeros)
            theirs = cls(*args).pack(mav)
            assert Packer(mav).pack(cls(*args)) == theirs, (cls.__name__, args)
            # The same message as Fields (what the stream builders return), every argument
            # given, and with the extension fields left to their defaults.
            assert Packer(mav).pack((cls, tuple(args))) == theirs, (cls.__name__, args)
            required = [
                p
                for p in list(inspect.signature(cls.__init__).parameters.values())[1:]
                if p.default is inspect.Parameter.empty
            ]
            if len(required) < len(args):
                short = (cls, tuple(args[: len(required)]))
                assert Packer(mav).pack(short) == cls(*short[1]).pack(mav), cls.__name__
            checked += 1
    assert checked == 6 * len(CLASSES)


def test_packing_leaves_the_sequence_where_pymavlink_does() -> None:
    mav = mavlink.MAVLink(None, 1, 1)
    mav.seq = 17
    Packer(mav).pack(mavlink.MAVLink_heartbeat_message(1, 2, 3, 4, 5, 3))
    assert mav.seq == 17  # pymavlink's pack does not advance it either; send() would


def test_a_value_out_of_range_fails_as_in_pymavlink() -> None:
    mav = mavlink.MAVLink(None, 1, 1)
    msg = mavlink.MAVLink_heartbeat_message(300, 2, 3, 4, 5, 3)
    with pytest.raises(struct.error):
        Packer(mav).pack(msg)
    with pytest.raises(struct.error):
        msg.pack(mav)


def _signing(mav: mavlink.MAVLink) -> None:
    mav.signing.secret_key = bytes(range(32))
    mav.signing.sign_outgoing = True
    mav.signing.link_id = 3
    mav.signing.timestamp = 123_456_789


def test_signed_packets_are_pymavlinks() -> None:
    ours_mav = mavlink.MAVLink(None, 1, 1)
    ref_mav = mavlink.MAVLink(None, 1, 1)
    _signing(ours_mav)
    _signing(ref_mav)
    packer = Packer(ours_mav)
    for i in range(5):
        args = [i, 0.1 * i, -0.2, 3.0, 0.0, 0.0, 0.5]
        ours = packer.pack(mavlink.MAVLink_attitude_message(*args))
        assert ours == mavlink.MAVLink_attitude_message(*args).pack(ref_mav)
        assert ours[2] & mavlink.MAVLINK_IFLAG_SIGNED
    assert ours_mav.signing.timestamp == ref_mav.signing.timestamp == 123_456_794


def test_without_fastcrc_pymavlink_packs(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(packer_module, "_crc", None)
    mav = mavlink.MAVLink(None, 1, 1)
    msg = mavlink.MAVLink_heartbeat_message(1, 2, 3, 4, 5, 3)
    assert Packer(mav).pack(msg) == msg.pack(mav)


def test_what_the_bridge_sends_parses_back_in_pymavlink() -> None:
    mav = mavlink.MAVLink(None, 7, 220)
    parser = mavlink.MAVLink(None)
    text = mavlink.MAVLink_statustext_message(4, b"NAV: GPS 3D fix")
    packet = Packer(mav).pack(text)
    (msg,) = parser.parse_buffer(packet)
    assert msg.get_type() == "STATUSTEXT" and msg.text == "NAV: GPS 3D fix"
    assert (msg.get_srcSystem(), msg.get_srcComponent()) == (7, 220)


def test_datagrams_join_packets_in_order_up_to_the_limit() -> None:
    from navbridge.mavlink.packer import DATAGRAM_LIMIT, datagrams

    assert datagrams([]) == []
    assert datagrams([b"a"]) == [b"a"]
    assert datagrams([b"ab", b"cd", b"e"]) == [b"abcde"]
    packets = [bytes([i]) * 280 for i in range(9)]  # MAVLink's largest packets
    out = datagrams(packets)
    assert b"".join(out) == b"".join(packets)
    assert all(len(d) <= DATAGRAM_LIMIT for d in out)
    assert [len(d) for d in out] == [840, 840, 840]
    assert datagrams([b"x" * 10] * 3, limit=20) == [b"x" * 20, b"x" * 10]


def test_pymavlink_takes_every_packet_of_a_datagram() -> None:
    from navbridge.mavlink.packer import datagrams

    mav = mavlink.MAVLink(None, 1, 1)
    packer = Packer(mav)
    sent = [mavlink.MAVLink_attitude_message(i, 0.1, 0.2, 0.3, 0, 0, 0) for i in range(40)]
    out = datagrams([packer.pack(m) for m in sent])
    assert len(out) > 1
    parser = mavlink.MAVLink(None)
    got = [m for d in out for m in parser.parse_buffer(d) or []]
    assert [m.time_boot_ms for m in got] == list(range(40))


def test_pack_all_numbers_as_pymavlinks_send_and_leaves_out_what_cannot_pack() -> None:
    mav = mavlink.MAVLink(None, 3, 4)
    mav.seq = 254
    ref = mavlink.MAVLink(None, 3, 4)
    ref.seq = 254
    ok = [mavlink.MAVLink_attitude_message(i, 0.1, 0.2, 0.3, 0, 0, 0) for i in range(3)]
    bad = mavlink.MAVLink_heartbeat_message(300, 2, 3, 4, 5, 3)
    failed: list[tuple[Any, Exception]] = []
    packets, packed = Packer(mav).pack_all(
        [ok[0], bad, ok[1], ok[2]], lambda cls, e: failed.append((cls, e))
    )
    expected = []
    for msg in ok:
        expected.append(msg.pack(ref))
        ref.seq = (ref.seq + 1) % 256
    assert packets == expected
    assert packed == [type(m) for m in ok] and mav.seq == ref.seq == 1
    assert [cls for cls, _ in failed] == [type(bad)] and isinstance(failed[0][1], struct.error)
