"""The frame decoder: bytes in, frames out, every dropped byte accounted for.

No I/O and no clock, in the manner of h11: feed it whatever chunks the serial port produced and
it returns the complete frames they finished. ::

    decoder = FrameDecoder()
    for frame in decoder.feed(chunk):
        ...

Resynchronisation: the decoder looks for the header ``EB 90``. A candidate is checked as soon as
its length and id are known (a length no frame of that id can have is dropped at once), then, when
all N bytes are in, by its checksum. Whenever a candidate fails, the search resumes at the byte
after its ``EB``, so a real frame that starts inside a false one is never lost.

Accounting: ``bytes_received == bytes_decoded + bytes_skipped + buffered`` at all times.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from zlib import adler32

from navbridge.nav.frames import (
    COMPASS_LAYOUT,
    MAGCAL_COMMAND_ID,
    MAGCAL_COMMAND_LENGTH,
    MAGCAL_STATUS_ID,
    MAGCAL_STATUS_LENGTH,
    NAV_FRAME_ID,
    NAV_LAYOUT,
    NAV_LENGTH_LEGACY,
    NAV_LENGTHS,
    CompassCalState,
    Frame,
    MagCalCommand,
    MagCalStatus,
)
from navbridge.nav.framing import HEADER, MIN_FRAME_LENGTH, checksum

# Compact the buffer once this many consumed bytes sit at its front.
_COMPACT_AT = 4096
_Bytes = bytes | bytearray | memoryview
_HEADER_0, _HEADER_1 = HEADER


@dataclass(frozen=True, slots=True)
class FrameType:
    """What the decoder knows of one frame id."""

    frame_id: int
    min_length: int  # shorter frames are rejected as bad length
    lengths: tuple[int, ...]  # the documented lengths; others at or above min_length decode
    decode: Callable[[_Bytes, int, int], Frame]  # (buffer, payload offset, N) -> frame


_COMPASS_SIZE = COMPASS_LAYOUT.size


def _decode_magcal_status(buf: _Bytes, offset: int, length: int) -> MagCalStatus:
    states = tuple(
        CompassCalState(*COMPASS_LAYOUT.unpack(buf, offset + i * _COMPASS_SIZE, 0))
        for i in range(3)
    )
    return MagCalStatus(states)  # type: ignore[arg-type]


def _decode_magcal_command(buf: _Bytes, offset: int, length: int) -> MagCalCommand:
    return MagCalCommand(buf[offset])


NAV = FrameType(NAV_FRAME_ID, NAV_LENGTH_LEGACY, NAV_LENGTHS, NAV_LAYOUT.build)
MAGCAL_STATUS = FrameType(
    MAGCAL_STATUS_ID, MAGCAL_STATUS_LENGTH, (MAGCAL_STATUS_LENGTH,), _decode_magcal_status
)
MAGCAL_COMMAND = FrameType(
    MAGCAL_COMMAND_ID, MAGCAL_COMMAND_LENGTH, (MAGCAL_COMMAND_LENGTH,), _decode_magcal_command
)

# What the host hears from the device, and what the device (the simulator) hears from the host.
FROM_DEVICE: Mapping[int, FrameType] = {NAV.frame_id: NAV, MAGCAL_STATUS.frame_id: MAGCAL_STATUS}
FROM_HOST: Mapping[int, FrameType] = {MAGCAL_COMMAND.frame_id: MAGCAL_COMMAND}


@dataclass(slots=True)
class DecoderStats:
    """Counters of everything the decoder saw. Never reset; the caller takes differences."""

    bytes_received: int = 0
    bytes_decoded: int = 0  # bytes of frames that were returned
    bytes_skipped: int = 0  # every other byte: noise, false headers, rejected frames
    frames: dict[int, int] = field(default_factory=dict)  # decoded, by frame id
    bad_checksum: int = 0
    bad_length: int = 0  # a length no frame of its id can have (shorter than its layout)
    unknown_id: int = 0  # well-formed frames of an id we do not decode, skipped whole
    odd_length: int = 0  # decoded, but of an undocumented length (its known prefix decoded)

    @property
    def frames_decoded(self) -> int:
        return sum(self.frames.values())

    @property
    def frames_dropped(self) -> int:
        return self.bad_checksum + self.bad_length + self.unknown_id

    def as_dict(self) -> dict[str, int]:
        return {
            "bytes_received": self.bytes_received,
            "bytes_decoded": self.bytes_decoded,
            "bytes_skipped": self.bytes_skipped,
            "frames_decoded": self.frames_decoded,
            "bad_checksum": self.bad_checksum,
            "bad_length": self.bad_length,
            "unknown_id": self.unknown_id,
            "odd_length": self.odd_length,
        }


class FrameDecoder:
    """Incremental decoder of NAV frames; see the module docstring."""

    def __init__(self, frame_types: Mapping[int, FrameType] = FROM_DEVICE) -> None:
        self._types = dict(frame_types)
        self._buf = bytearray()
        self._pos = 0  # bytes before this index are consumed
        self.stats = DecoderStats()

    @property
    def buffered(self) -> int:
        """Bytes received but not yet decoded or skipped (an incomplete frame, or part of one)."""
        return len(self._buf) - self._pos

    def needed(self) -> int:
        """Bytes still to come before the frame begun in the buffer can complete (then be
        decoded or rejected); 0 when none is begun or its length is not in yet. The serial
        port's reader sleeps that long rather than wake for each part (adapters/serial.py)."""
        have = len(self._buf) - self._pos
        if have < 3:
            return 0
        # After feed() the buffer starts at a header whenever it holds 2 bytes or more.
        return max(0, self._buf[self._pos + 2] - have)

    def feed(self, data: bytes | bytearray | memoryview) -> list[Frame]:
        """Add ``data`` and return the frames it completed, in stream order."""
        stats = self.stats
        length = len(data)
        if not self._buf and length >= MIN_FRAME_LENGTH and data[2] == length:
            # The usual read: nothing pending and exactly one frame, decoded where it lies. What
            # the loop below does with it, without copying it into the buffer and out again.
            ftype = self._types.get(data[3])
            if (
                ftype is not None
                and data[0] == _HEADER_0
                and data[1] == _HEADER_1
                and length >= ftype.min_length
                # framing.checksum of all but the checksum's two bytes, without their copy: a
                # frame's N is one byte, so Adler-32's low half is 1 + its bytes' sum, unreduced.
                and (adler32(data) & 0xFFFF) - 1 - data[-2] - data[-1] == (data[-2] | data[-1] << 8)
            ):
                if length not in ftype.lengths:
                    stats.odd_length += 1
                frame = ftype.decode(data, 4, length)
                stats.bytes_received += length
                stats.frames[ftype.frame_id] = stats.frames.get(ftype.frame_id, 0) + 1
                stats.bytes_decoded += length
                return [frame]
        stats.bytes_received += length
        buf = self._buf
        buf += data
        pos = self._pos
        end = len(buf)
        out: list[Frame] = []
        while pos < end:
            start = buf.find(HEADER, pos)
            if start < 0:
                # Keep a trailing EB: it may be the first half of a header.
                keep = end - 1 if end > pos and buf[end - 1] == HEADER[0] else end
                stats.bytes_skipped += keep - pos
                pos = keep
                break
            if start > pos:
                stats.bytes_skipped += start - pos
                pos = start
            if end - pos < 4:
                break  # length and id not here yet
            length = buf[pos + 2]
            ftype = self._types.get(buf[pos + 3])
            if length < MIN_FRAME_LENGTH or (ftype is not None and length < ftype.min_length):
                stats.bad_length += 1
                stats.bytes_skipped += 1
                pos += 1
                continue
            if end - pos < length:
                break  # wait for the rest of the candidate
            body_end = pos + length - 2
            if checksum(buf[pos:body_end]) != (buf[body_end] | buf[body_end + 1] << 8):
                stats.bad_checksum += 1
                stats.bytes_skipped += 1
                pos += 1
                continue
            if ftype is None:
                stats.unknown_id += 1
                stats.bytes_skipped += length
                pos += length
                continue
            if length not in ftype.lengths:
                stats.odd_length += 1
            out.append(ftype.decode(buf, pos + 4, length))
            stats.frames[ftype.frame_id] = stats.frames.get(ftype.frame_id, 0) + 1
            stats.bytes_decoded += length
            pos += length
        if pos >= _COMPACT_AT or pos == end:
            del buf[:pos]
            pos = 0
        self._pos = pos
        return out
