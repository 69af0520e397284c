"""Properties of the frame decoder, for all inputs hypothesis can find (h11's and gpsd's manner).

1. Any byte string, in any chunking, never raises, and the accounting holds after every feed:
   ``bytes_received == bytes_decoded + bytes_skipped + buffered``.
2. Valid frames of every kind the device sends (0xD1 of 116, 122 and 134 bytes, 0xA1 of 87) with
   noise between them, split at arbitrary points, yield every frame exactly once and in order,
   and every byte that was not part of a frame is counted as skipped.
3. Damaged frames (a byte changed, truncated) never yield, and never hide the good frames
   around them.

What "noise" must exclude for property 2 to be true at all
----------------------------------------------------------
The checksum is 16 bits, so a run of noise that starts ``EB 90 N id`` and happens to have the
right sum at N-2 *is* a frame: no decoder can tell it from one, and if it is long enough it
covers the real frame after it. Such a run is a false positive by chance (1 in 65536 per false
header), not a decoder fault. So two cases are tested:

- noise with no ``EB 90`` in it at all: the stream is then exactly "frames and bytes that cannot
  start one". Junctions need no extra rule: noise ending in ``EB`` before a frame gives
  ``EB EB 90``, whose header is the frame's own; noise starting with ``90`` after a frame ending
  in ``EB`` makes a header that straddles the frame's end, but the decoder has consumed that
  frame by then and never looks back.
- noise full of false headers (``EB 90`` + any length and id, including lengths that reach into
  the next real frame): an example is discarded (``assume``) only when some ``EB 90`` outside
  the real frames would pass every check the decoder makes (a length its id allows, the bytes
  present, the checksum right) -- the chance false positive above, decided by an independent
  reading of the stream (:func:`chance_frames`), not by the decoder. Streams end with 255 zero
  bytes, which settle every pending false header (a candidate of at most 255 bytes whose checksum
  bytes are zeros would need a byte sum of 65536, more than 255 bytes can hold), so "every frame
  yields" does not depend on data that has not arrived yet.
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from hypothesis import assume, event, given, settings
from hypothesis import strategies as st

from navbridge.nav.decoder import FROM_DEVICE, FROM_HOST, FrameDecoder, FrameType
from navbridge.nav.frames import MAGCAL_STATUS_ID, MAGCAL_STATUS_LENGTH, NAV_FRAME_ID, NAV_LENGTHS
from navbridge.nav.framing import HEADER, MIN_FRAME_LENGTH, checksum, encode_frame

# Every pending false header is settled by this many bytes that cannot complete it (see above).
SETTLE = bytes(255)

# (frame id, length) of everything a device sends.
DEVICE_KINDS = [(NAV_FRAME_ID, n) for n in NAV_LENGTHS] + [(MAGCAL_STATUS_ID, MAGCAL_STATUS_LENGTH)]


@dataclass(frozen=True)
class Stream:
    data: bytes
    frames: list[bytes]  # the real frames, in order
    starts: list[int]  # where each begins in data


def no_header(data: bytes) -> bytes:
    """``data`` with every EB 90 broken (the 90 becomes 91)."""
    out = bytearray(data)
    for i in range(len(out) - 1):
        if out[i] == 0xEB and out[i + 1] == 0x90:
            out[i + 1] = 0x91
    return bytes(out)


@st.composite
def device_frame(draw: st.DrawFn, index: int) -> bytes:
    """A valid frame of any kind, its payload random but for a 4-byte index up front."""
    frame_id, length = draw(st.sampled_from(DEVICE_KINDS))
    rest = draw(st.binary(min_size=length - 10, max_size=length - 10))
    return encode_frame(frame_id, index.to_bytes(4, "little") + rest)


def false_header() -> st.SearchStrategy[bytes]:
    """``EB 90 N id`` and a few bytes: N any length (also past the next real frame), id mostly
    one the decoder knows."""
    ids = st.sampled_from([NAV_FRAME_ID, MAGCAL_STATUS_ID]) | st.integers(0, 255)
    return st.builds(
        lambda n, i, tail: HEADER + bytes((n, i)) + tail,
        st.integers(0, 255),
        ids,
        st.binary(max_size=8),
    )


# Built once, not at each gap of each example: making the strategies anew was most of the
# false-header test's time.
@functools.cache
def noise(with_headers: bool) -> st.SearchStrategy[bytes]:
    plain = st.binary(max_size=40).map(no_header)
    if not with_headers:
        return plain
    return st.lists(plain | false_header(), max_size=4).map(b"".join)


@st.composite
def streams(draw: st.DrawFn, with_headers: bool) -> Stream:
    count = draw(st.integers(0, 12))
    frames = [draw(device_frame(i)) for i in range(count)]
    gaps = [draw(noise(with_headers)) for _ in range(count + 1)]
    data = bytearray()
    starts = []
    for gap, frame in zip(gaps, frames, strict=False):
        data += gap
        starts.append(len(data))
        data += frame
    data += gaps[-1]
    data += SETTLE
    return Stream(bytes(data), frames, starts)


def chance_frames(stream: Stream, types: dict[int, FrameType]) -> list[int]:
    """Positions outside the real frames where the bytes would pass as a frame (any id)."""
    inside = set()
    for start, frame in zip(stream.starts, stream.frames, strict=True):
        inside.update(range(start, start + len(frame)))
    data = stream.data
    found = []
    pos = data.find(HEADER)
    while pos >= 0:
        if pos not in inside and pos + 3 < len(data):
            length = data[pos + 2]
            ftype = types.get(data[pos + 3])
            min_length = ftype.min_length if ftype else MIN_FRAME_LENGTH
            end = pos + length
            if (
                length >= min_length
                and end <= len(data)
                and checksum(data[pos : end - 2]) == int.from_bytes(data[end - 2 : end], "little")
            ):
                found.append(pos)
        pos = data.find(HEADER, pos + 1)
    return found


def feed_checked(decoder: FrameDecoder, chunks: Iterable[bytes]) -> list[str]:
    """Feed every chunk, checking the accounting after each; the frames as their repr."""
    out = []
    for chunk in chunks:
        out.extend(repr(f) for f in decoder.feed(chunk))
        s = decoder.stats
        assert s.bytes_received == s.bytes_decoded + s.bytes_skipped + decoder.buffered
        assert decoder.buffered >= 0
    return out


def split(data: bytes, cuts: Sequence[int]) -> list[bytes]:
    bounds = [0, *sorted({c for c in cuts if 0 < c < len(data)}), len(data)]
    return [data[a:b] for a, b in itertools.pairwise(bounds)]


def alone(frame: bytes) -> str:
    """What a fresh decoder makes of the frame by itself: the reference for one frame."""
    (decoded,) = FrameDecoder().feed(frame)
    return repr(decoded)


cut_lists = st.lists(st.integers(0, 4000), max_size=40)
# Random bytes rarely hold EB 90; streams made of these pieces hold little else.
HEADERISH = st.sampled_from([b"\xeb", b"\x90", HEADER, b"\x00", b"\xff"])


# ---------------------------------------------------------------------------------------------
# 1. Any bytes


@settings(max_examples=500, deadline=None)
@given(data=st.binary(max_size=2000), cuts=cut_lists, host=st.booleans())
def test_any_bytes_never_raise_and_are_accounted_for(
    data: bytes, cuts: list[int], host: bool
) -> None:
    types = FROM_HOST if host else FROM_DEVICE
    whole = FrameDecoder(types)
    pieces = FrameDecoder(types)
    assert feed_checked(pieces, split(data, cuts)) == feed_checked(whole, [data])
    assert pieces.stats == whole.stats
    assert whole.buffered < 256  # at most one unfinished candidate is ever held


@settings(max_examples=300, deadline=None)
@given(data=st.lists(HEADERISH | st.binary(max_size=3), max_size=400).map(b"".join))
def test_header_heavy_bytes_never_raise(data: bytes) -> None:
    decoder = FrameDecoder()
    feed_checked(decoder, split(data, range(0, len(data), 3)))


# ---------------------------------------------------------------------------------------------
# 2. Frames with noise between them


def check_every_frame_once_in_order(stream: Stream, cuts: list[int]) -> None:
    decoder = FrameDecoder()
    got = feed_checked(decoder, split(stream.data, cuts))
    assert got == [alone(f) for f in stream.frames]
    s = decoder.stats
    framed = sum(len(f) for f in stream.frames)
    assert s.bytes_decoded == framed
    assert s.bytes_skipped == len(stream.data) - framed  # every other byte, counted
    assert decoder.buffered == 0
    assert s.frames_decoded == len(stream.frames)
    assert s.odd_length == 0


@settings(max_examples=300, deadline=None)
@given(stream=streams(with_headers=False), cuts=cut_lists)
def test_frames_in_headerless_noise_yield_once_in_order(stream: Stream, cuts: list[int]) -> None:
    event(f"{len(stream.frames) // 4 * 4}+ frames")
    check_every_frame_once_in_order(stream, cuts)


@settings(max_examples=300, deadline=None)
@given(stream=streams(with_headers=True), cuts=cut_lists)
def test_frames_among_false_headers_yield_once_in_order(stream: Stream, cuts: list[int]) -> None:
    assume(not chance_frames(stream, dict(FROM_DEVICE)))
    false = stream.data.count(HEADER) - len(stream.frames)
    event(f"false headers: {min(false, 10)}{'+' if false >= 10 else ''}")
    check_every_frame_once_in_order(stream, cuts)


# ---------------------------------------------------------------------------------------------
# 3. Damaged frames


@st.composite
def damaged(draw: st.DrawFn) -> tuple[bytes, bytes, bytes]:
    """(good frame before, a damaged frame, good frame after)."""
    before = draw(device_frame(1))
    victim = bytearray(draw(device_frame(2)))
    after = draw(device_frame(3))
    how = draw(st.sampled_from(["flip", "truncate"]))
    if how == "flip":
        # Any byte but the header (a changed header is simply not a frame: noise).
        at = draw(st.integers(2, len(victim) - 1))
        victim[at] ^= draw(st.integers(1, 255))
    else:
        victim = victim[: draw(st.integers(1, len(victim) - 1))]
    event(how)
    return before, bytes(victim), after


@settings(max_examples=300, deadline=None)
@given(case=damaged(), cuts=cut_lists)
def test_a_damaged_frame_never_yields_nor_hides_its_neighbours(
    case: tuple[bytes, bytes, bytes], cuts: list[int]
) -> None:
    before, victim, after = case
    data = before + victim + after + SETTLE
    stream = Stream(data, [before, after], [0, len(before) + len(victim)])
    # A changed length byte moves the checksum: it can match by chance, like any false header.
    assume(not chance_frames(stream, dict(FROM_DEVICE)))
    decoder = FrameDecoder()
    got = feed_checked(decoder, split(data, cuts))
    assert got == [alone(before), alone(after)]
    s = decoder.stats
    assert s.bytes_skipped == len(victim) + len(SETTLE)
    if len(victim) >= 2:  # a header: the candidate is rejected and counted
        assert s.frames_dropped >= 1


@settings(max_examples=200, deadline=None)
@given(frame=device_frame(0), at=st.integers(4, 200), delta=st.integers(1, 255))
def test_one_changed_byte_of_payload_or_checksum_is_always_detected(
    frame: bytes, at: int, delta: int
) -> None:
    """No chance about it: changing one byte changes the 16-bit sum by 1..255."""
    damaged_frame = bytearray(frame)
    at = at % (len(frame) - 4) + 4
    damaged_frame[at] = (damaged_frame[at] + delta) % 256
    data = bytes(damaged_frame) + SETTLE
    # Only the frame itself is in question: not a chance frame inside its payload.
    assume(chance_frames(Stream(data, [], []), dict(FROM_DEVICE)) in ([], [0]))
    decoder = FrameDecoder()
    assert feed_checked(decoder, [data]) == []
    assert decoder.stats.bad_checksum >= 1


# ---------------------------------------------------------------------------------------------
# 4. A read of exactly one frame (decoded where it lies) ends as any other chunking of it


@st.composite
def one_frame_reads(draw: st.DrawFn) -> bytes:
    """Whole frames of every kind, some odd lengths, ids and checksums, some damaged."""
    frame_id = draw(st.sampled_from([NAV_FRAME_ID, MAGCAL_STATUS_ID, 0x42]))
    length = draw(st.sampled_from([*NAV_LENGTHS, MAGCAL_STATUS_LENGTH, MIN_FRAME_LENGTH, 120]))
    payload = draw(st.binary(min_size=length - 6, max_size=length - 6))
    frame = bytearray(encode_frame(frame_id, payload))
    if draw(st.booleans()):
        at = draw(st.integers(0, len(frame) - 1))
        frame[at] = draw(st.integers(0, 255))
    return bytes(frame)


@settings(max_examples=500, deadline=None)
@given(data=one_frame_reads())
def test_a_one_frame_read_decodes_as_its_bytes_one_by_one(data: bytes) -> None:
    whole, bytewise = FrameDecoder(), FrameDecoder()
    got = feed_checked(whole, [data])
    assert got == feed_checked(bytewise, [data[i : i + 1] for i in range(len(data))])
    assert whole.stats == bytewise.stats
    assert whole.buffered == bytewise.buffered
