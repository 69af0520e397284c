"""The frame decoder, tested the way h11 tests its parser: the same bytes in any chunking give
the same frames, and every byte is accounted for."""

from __future__ import annotations

import dataclasses
import itertools
import random
from collections.abc import Iterable, Sequence

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from navbridge.nav.decoder import FROM_DEVICE, FROM_HOST, FrameDecoder
from navbridge.nav.encoder import encode_magcal_command, encode_magcal_status, encode_nav_frame
from navbridge.nav.frames import (
    COMPASS_LAYOUT,
    MAGCAL_STATUS_ID,
    NAV_FRAME_ID,
    NAV_LAYOUT,
    NAV_LENGTHS,
    CompassCalState,
    Frame,
    MagCalAction,
    MagCalCommand,
    MagCalStatus,
    NavFrame,
)
from navbridge.nav.framing import HEADER, checksum, encode_frame

# ---------------------------------------------------------------------------------------------
# Frames with a distinct value in every field, exact through the wire (so a swapped or
# misaligned field shows up as a wrong value, not as a rounding difference).


def _raw_value(code: str, i: int) -> float | int | bytes:
    if code == "f":
        return (i + 1) * 0.25 * (-1) ** i  # exact in float32
    if code.endswith("s"):
        return bytes((i + k) & 0xFF for k in range(int(code[:-1])))
    if code in "bhi":
        return -(i + 1)
    return i + 1


def sample_nav(counter: int = 1, length: int = 122) -> NavFrame:
    values: dict[str, object] = {}
    for i, f in enumerate(NAV_LAYOUT.fields):
        if f.spec.since > length:
            values[f.name] = None
        elif f.name == "counter":
            values[f.name] = counter
        else:
            raw = _raw_value(f.spec.struct_code, i)
            values[f.name] = f.spec.to_unit(raw)
    return NavFrame(**values)  # type: ignore[arg-type]


def sample_compass(compass_id: int, status: int = 2) -> CompassCalState:
    return CompassCalState(
        direction_x=0.5,
        direction_y=-0.25,
        direction_z=0.75,
        compass_id=compass_id,
        cal_mask=0b111,
        cal_status=status,
        attempt=1,
        completion_pct=42,
        completion_mask=bytes(range(compass_id, compass_id + 10)),
    )


def sample_status() -> MagCalStatus:
    return MagCalStatus((sample_compass(0), sample_compass(1, 3), sample_compass(2, 4)))


def nav_bytes(counter: int = 1, length: int = 122) -> bytes:
    return encode_nav_frame(sample_nav(counter, length), length)


def reframe(frame_id: int, payload: bytes) -> bytes:
    """A frame of any length and id, with a good checksum."""
    return encode_frame(frame_id, payload)


def mixed_stream(n: int = 12) -> tuple[bytes, list[Frame]]:
    """Frames of every kind the device sends, back to back, and what they decode to."""
    data = bytearray()
    expected: list[Frame] = []
    for k in range(n):
        length = NAV_LENGTHS[k % 3]
        data += nav_bytes(k, length)
        expected.append(sample_nav(k, length))
        if k % 4 == 3:
            data += encode_magcal_status(sample_status())
            expected.append(sample_status())
    return bytes(data), expected


# ---------------------------------------------------------------------------------------------
# Feeding


def feed_chunks(
    data: bytes, cuts: Iterable[int], decoder: FrameDecoder | None = None
) -> tuple[list[Frame], FrameDecoder]:
    """Feed ``data`` split at ``cuts``, checking the byte accounting after every feed."""
    decoder = decoder or FrameDecoder()
    frames: list[Frame] = []
    bounds = [0, *sorted(set(c for c in cuts if 0 < c < len(data))), len(data)]
    for a, b in itertools.pairwise(bounds):
        frames += decoder.feed(data[a:b])
        assert_accounted(decoder)
    return frames, decoder


def assert_accounted(decoder: FrameDecoder) -> None:
    s = decoder.stats
    assert s.bytes_received == s.bytes_decoded + s.bytes_skipped + decoder.buffered


def every_byte(data: bytes) -> range:
    return range(1, len(data))


def random_cuts(data: bytes, rng: random.Random, n: int = 20) -> list[int]:
    return [rng.randrange(1, len(data)) for _ in range(n)] if len(data) > 1 else []


def decode_all_ways(data: bytes, frame_types: object = FROM_DEVICE) -> list[Frame]:
    """Decode ``data`` whole, a byte at a time and at random cuts; all must agree."""
    whole, d1 = feed_chunks(data, [], FrameDecoder(frame_types))  # type: ignore[arg-type]
    bytewise, d2 = feed_chunks(data, every_byte(data), FrameDecoder(frame_types))  # type: ignore[arg-type]
    assert bytewise == whole
    assert d2.stats == d1.stats
    rng = random.Random(len(data))
    for _ in range(5):
        split, d3 = feed_chunks(data, random_cuts(data, rng), FrameDecoder(frame_types))  # type: ignore[arg-type]
        assert split == whole
        assert d3.stats == d1.stats
    return whole


# ---------------------------------------------------------------------------------------------
# Chunking


def test_clean_stream_decodes_the_same_in_any_chunking() -> None:
    data, expected = mixed_stream()
    assert decode_all_ways(data) == expected


@settings(max_examples=60, deadline=None)
@given(cuts=st.lists(st.integers(min_value=1, max_value=2000), max_size=40))
def test_any_split_points_give_the_same_frames(cuts: list[int]) -> None:
    data, expected = mixed_stream()
    frames, decoder = feed_chunks(data, cuts)
    assert frames == expected
    assert decoder.stats.bytes_skipped == 0
    assert decoder.buffered == 0


def test_header_split_across_feeds_is_kept() -> None:
    # The trailing EB of one chunk is the first half of the next frame's header.
    frame = nav_bytes()
    decoder = FrameDecoder()
    assert decoder.feed(b"\x00\x01" + frame[:1]) == []
    assert decoder.buffered == 1
    assert decoder.feed(frame[1:]) == [sample_nav()]
    assert decoder.stats.bytes_skipped == 2


# ---------------------------------------------------------------------------------------------
# Resynchronisation


def noise_without_header(rng: random.Random, n: int) -> bytes:
    return bytes(rng.choice([b for b in range(256) if b != 0xEB]) for _ in range(n))


def test_noise_between_frames_is_skipped_and_counted() -> None:
    rng = random.Random(1)
    data = bytearray()
    noise_total = 0
    for frame in [nav_bytes(k) for k in range(6)]:
        noise = noise_without_header(rng, rng.randint(0, 40))
        noise_total += len(noise)
        data += noise + frame
    decoded = decode_all_ways(bytes(data))
    assert decoded == [sample_nav(k) for k in range(6)]
    decoder = FrameDecoder()
    decoder.feed(bytes(data))
    assert decoder.stats.bytes_skipped == noise_total
    assert decoder.stats.frames_dropped == 0


@settings(max_examples=100, deadline=None)
@given(noise=st.lists(st.binary(max_size=30), min_size=7, max_size=7), seed=st.integers(0, 99))
def test_arbitrary_noise_never_loses_a_frame(noise: list[bytes], seed: int) -> None:
    # Noise may hold EB 90 and so false headers; the real frames must still all come out. A
    # false header holds back the frames its extent covers until all its bytes are in, so the
    # stream goes on for a maximal frame's worth of (header-free) bytes after the last frame.
    frames = [nav_bytes(k, NAV_LENGTHS[k % 3]) for k in range(6)]
    data = b"".join(n + f for n, f in zip(noise, frames, strict=False)) + noise[-1] + bytes(255)
    out, decoder = feed_chunks(data, random_cuts(data, random.Random(seed)))
    assert [f for f in out if isinstance(f, NavFrame)] == [
        sample_nav(k, NAV_LENGTHS[k % 3]) for k in range(6)
    ]
    assert decoder.buffered == 0


@pytest.mark.parametrize("false_length", [116, 122, 134, 200, 255])
def test_false_header_covering_a_real_frame(false_length: int) -> None:
    # EB 90 with a plausible length: its extent covers the real frame that follows, and its
    # "checksum" is whatever bytes sit there. The real frame must still come out.
    false = HEADER + bytes((false_length, NAV_FRAME_ID))
    data = false + nav_bytes(1) + nav_bytes(2) + nav_bytes(3)
    assert decode_all_ways(data) == [sample_nav(1), sample_nav(2), sample_nav(3)]
    decoder = FrameDecoder()
    decoder.feed(data)
    assert decoder.stats.bad_checksum == 1
    assert decoder.stats.bytes_skipped == len(false)


def test_false_header_of_a_status_frame_covering_a_nav_frame() -> None:
    data = HEADER + bytes((87, MAGCAL_STATUS_ID)) + nav_bytes(5) + nav_bytes(6)
    assert decode_all_ways(data) == [sample_nav(5), sample_nav(6)]


def test_false_header_at_the_end_waits_without_yielding() -> None:
    decoder = FrameDecoder()
    assert decoder.feed(nav_bytes(1) + HEADER + bytes((122, NAV_FRAME_ID)) + b"\0" * 10) == [
        sample_nav(1)
    ]
    assert decoder.buffered == 14
    assert_accounted(decoder)


@pytest.mark.parametrize("length", NAV_LENGTHS)
def test_every_truncation_is_detected_and_yields_nothing(length: int) -> None:
    frame = nav_bytes(1, length)
    after = nav_bytes(2) + nav_bytes(3)
    for cut in range(1, length):
        decoder = FrameDecoder()
        frames, decoder = feed_chunks(frame[:cut] + after, [cut, cut + 5], decoder)
        assert frames == [sample_nav(2), sample_nav(3)], f"truncated at {cut}"
        assert decoder.stats.bytes_skipped == cut
        assert decoder.stats.bytes_decoded == len(after)


@pytest.mark.parametrize("flip", [0x01, 0x80, 0xFF])
def test_every_corrupted_byte_is_detected_and_yields_nothing(flip: int) -> None:
    frame = nav_bytes(1)
    after = nav_bytes(2) + nav_bytes(3)
    for i in range(len(frame)):
        bad = bytearray(frame)
        bad[i] ^= flip
        frames, decoder = feed_chunks(bytes(bad) + after, [i, i + 1])
        assert frames == [sample_nav(2), sample_nav(3)], f"byte {i} ^ {flip:#x}"
        assert decoder.stats.bytes_skipped == len(frame)
        if i >= 2:  # a damaged header is not a candidate at all
            assert decoder.stats.frames_dropped >= 1


# ---------------------------------------------------------------------------------------------
# Lengths and ids


@pytest.mark.parametrize("length", NAV_LENGTHS)
def test_each_documented_length_decodes_with_later_fields_none(length: int) -> None:
    (frame,) = decode_all_ways(nav_bytes(7, length))
    assert frame == sample_nav(7, length)
    assert isinstance(frame, NavFrame)
    for f in NAV_LAYOUT.fields:
        present = getattr(frame, f.name) is not None
        assert present == (f.spec.since <= length), f.name
    decoder = FrameDecoder()
    decoder.feed(nav_bytes(7, length))
    assert decoder.stats.odd_length == 0
    assert decoder.stats.frames == {NAV_FRAME_ID: 1}


@pytest.mark.parametrize(
    ("length", "prefix"), [(117, 116), (121, 116), (128, 122), (133, 122), (140, 134), (255, 134)]
)
def test_undocumented_longer_length_decodes_its_known_prefix(length: int, prefix: int) -> None:
    full = encode_nav_frame(sample_nav(9, 134), 134)[4:-2]  # every known field
    payload = (full + bytes(range(256)))[: length - 6]
    data = reframe(NAV_FRAME_ID, payload) + nav_bytes(10)
    frames = decode_all_ways(data)
    assert frames == [sample_nav(9, prefix), sample_nav(10)]
    decoder = FrameDecoder()
    decoder.feed(data)
    assert decoder.stats.odd_length == 1
    assert decoder.stats.frames_decoded == 2
    assert decoder.stats.bytes_decoded == len(data)


@pytest.mark.parametrize("length", [6, 7, 50, 100, 115])
def test_shorter_nav_frame_is_bad_length(length: int) -> None:
    short = reframe(NAV_FRAME_ID, nav_bytes(1)[4 : 4 + length - 6])
    assert len(short) == length
    data = short + nav_bytes(2)
    assert decode_all_ways(data) == [sample_nav(2)]
    decoder = FrameDecoder()
    decoder.feed(data)
    assert decoder.stats.bad_length == 1
    assert decoder.stats.bytes_skipped == length


def test_length_below_the_envelope_is_bad_length() -> None:
    for length in range(6):
        decoder = FrameDecoder()
        assert decoder.feed(HEADER + bytes((length, 0x42)) + nav_bytes(2)) == [sample_nav(2)]
        assert decoder.stats.bad_length == 1
        assert decoder.stats.bytes_skipped == 4


def test_short_status_frame_is_bad_length() -> None:
    short = reframe(MAGCAL_STATUS_ID, encode_magcal_status(sample_status())[4:50])
    decoder = FrameDecoder()
    assert decoder.feed(short + nav_bytes(1)) == [sample_nav(1)]
    assert decoder.stats.bad_length == 1


def test_unknown_id_with_good_checksum_is_skipped_whole() -> None:
    # Its payload holds a false header; skipped whole, it is never looked at.
    unknown = reframe(0x55, HEADER + bytes((122, NAV_FRAME_ID)) + bytes(20))
    data = nav_bytes(1) + unknown + nav_bytes(2)
    assert decode_all_ways(data) == [sample_nav(1), sample_nav(2)]
    decoder = FrameDecoder()
    decoder.feed(data)
    assert decoder.stats.unknown_id == 1
    assert decoder.stats.bytes_skipped == len(unknown)
    assert decoder.stats.bad_checksum == 0


def test_host_command_on_the_device_line_is_an_unknown_id() -> None:
    decoder = FrameDecoder(FROM_DEVICE)
    assert decoder.feed(encode_magcal_command(MagCalAction.QUERY) + nav_bytes(1)) == [sample_nav(1)]
    assert decoder.stats.unknown_id == 1


# ---------------------------------------------------------------------------------------------
# Calibration frames


def test_magcal_status_decodes_field_for_field() -> None:
    status = sample_status()
    data = encode_magcal_status(status)
    assert len(data) == 87
    assert decode_all_ways(data + nav_bytes(1)) == [status, sample_nav(1)]
    # The structs sit back to back at 27 bytes each, after the 4-byte envelope.
    assert COMPASS_LAYOUT.size == 27
    assert data[4 + 27 + 12] == 1  # compass 2's compass_id


def test_magcal_status_of_odd_length_decodes_its_three_structs() -> None:
    payload = encode_magcal_status(sample_status())[4:-2] + b"\x00\x00"
    decoder = FrameDecoder()
    assert decoder.feed(reframe(MAGCAL_STATUS_ID, payload)) == [sample_status()]
    assert decoder.stats.odd_length == 1


@pytest.mark.parametrize(
    ("action", "wire"),
    [
        (MagCalAction.START, "EB 90 07 CC 01 4F 02"),
        (MagCalAction.CANCEL, "EB 90 07 CC 02 50 02"),
        (MagCalAction.ACCEPT, "EB 90 07 CC 03 51 02"),
        (MagCalAction.QUERY, "EB 90 07 CC 04 52 02"),
    ],
)
def test_command_encoding_matches_the_manual(action: MagCalAction, wire: str) -> None:
    data = encode_magcal_command(action)
    assert data == bytes.fromhex(wire)
    assert checksum(data[:-2]) == int.from_bytes(data[-2:], "little")


def test_commands_decode_on_the_host_line() -> None:
    data = b"".join(encode_magcal_command(a) for a in MagCalAction) + b"\x00junk"
    frames = decode_all_ways(data, FROM_HOST)
    assert frames == [MagCalCommand(int(a)) for a in MagCalAction]


def test_nav_frames_are_unknown_on_the_host_line() -> None:
    decoder = FrameDecoder(FROM_HOST)
    assert decoder.feed(nav_bytes(1) + encode_magcal_command(MagCalAction.START)) == [
        MagCalCommand(MagCalAction.START)
    ]
    assert decoder.stats.unknown_id == 1


# ---------------------------------------------------------------------------------------------
# Fuzz: arbitrary bytes never raise, and the accounting always holds


def _pieces() -> st.SearchStrategy[bytes]:
    frames: Sequence[bytes] = [
        nav_bytes(1, 116),
        nav_bytes(2, 122),
        nav_bytes(3, 134),
        encode_magcal_status(sample_status()),
        encode_magcal_command(MagCalAction.QUERY),
    ]
    frame = st.sampled_from(frames)
    truncated = st.tuples(frame, st.integers(1, 133)).map(lambda p: p[0][: p[1]])
    header = st.tuples(st.integers(0, 255), st.integers(0, 255)).map(lambda p: HEADER + bytes(p))
    return st.one_of(frame, truncated, header, st.binary(max_size=20))


@settings(max_examples=200, deadline=None)
@given(pieces=st.lists(_pieces(), max_size=15), cuts=st.lists(st.integers(1, 3000), max_size=20))
def test_fuzz_accounting_and_chunking(pieces: list[bytes], cuts: list[int]) -> None:
    data = b"".join(pieces)
    whole, d1 = feed_chunks(data, [])
    split, d2 = feed_chunks(data, cuts)
    assert split == whole
    assert d2.stats == d1.stats
    assert d1.stats.frames_decoded == len(whole)


def test_decimal_scaled_fields_decode_to_their_decimal_value() -> None:
    decoder = FrameDecoder()
    for raw in (48828, 9999, 49221, 12345678):
        frame = dataclasses.replace(sample_nav(), alt=raw / 100, hdop=(raw % 65536) / 100)
        (decoded,) = decoder.feed(encode_nav_frame(frame))
        assert isinstance(decoded, NavFrame)
        assert decoded.alt == raw / 100
        assert decoded.hdop == (raw % 65536) / 100


def test_a_frame_type_with_another_decode_uses_it() -> None:
    nav = FROM_DEVICE[NAV_FRAME_ID]
    raw = dataclasses.replace(nav, decode=lambda buf, offset, n: bytes(buf[offset : offset + 2]))
    data = encode_nav_frame(sample_nav(), 122)
    assert FrameDecoder({NAV_FRAME_ID: raw}).feed(data) == [data[4:6]]
    assert FrameDecoder({NAV_FRAME_ID: raw}).feed(data + data) == [data[4:6]] * 2


def test_what_is_left_of_a_read_is_kept_not_the_callers_buffer() -> None:
    # A read that ends inside a frame: the decoder keeps its own copy of the rest, so a caller
    # reusing its buffer for the next read loses nothing.
    data = encode_nav_frame(sample_nav(), 122)
    chunk = bytearray(data + data[:50])
    decoder = FrameDecoder()
    assert len(decoder.feed(chunk)) == 1
    chunk[:] = bytes(len(chunk))
    (frame,) = decoder.feed(data[50:])
    assert frame == FrameDecoder().feed(data)[0]
    assert decoder.stats.bytes_skipped == 0 and decoder.buffered == 0
