"""Write the golden captures: simulated device output, each beside its expected decoding.

    .venv/bin/python tests/data/regenerate.py          # rewrite every capture
    .venv/bin/python tests/data/regenerate.py --check  # exit 1 if any file would change

Each capture NAME.bin is a byte stream as a serial port would deliver it; NAME.jsonl holds one
JSON object per frame the decoder returns (``type`` and every field, in layout order, floats at
repr precision, bytes as hex) and a last line ``{"stats": ...}`` with the decoder's counters.
Captures named ``host-*`` are what a host sends (decoded with FROM_HOST); the rest are what a
device sends. Everything is deterministic: fixed seeds, fixed GPS start times.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent.parent))
sys.path.insert(0, str(HERE.parent))  # tests/uart.py

from navbridge.mavlink.gpstime import (  # noqa: E402
    GPS_EPOCH_UNIX,
    GPS_UTC_LEAP_SECONDS,
    SECONDS_PER_WEEK,
)
from navbridge.nav.decoder import FROM_DEVICE, FROM_HOST, FrameDecoder, FrameType  # noqa: E402
from navbridge.nav.encoder import encode_magcal_command, encode_magcal_status  # noqa: E402
from navbridge.nav.frames import (  # noqa: E402
    COMPASS_LAYOUT,
    MAGCAL_STATUS_ID,
    NAV_FRAME_ID,
    NAV_LAYOUT,
    Frame,
    MagCalAction,
    MagCalStatus,
    NavFrame,
)
from navbridge.nav.framing import HEADER, encode_frame  # noqa: E402
from navbridge.sim.calibration import CalibrationTiming  # noqa: E402
from navbridge.sim.device import SimulatedDevice  # noqa: E402
from navbridge.sim.faults import parse_faults  # noqa: E402


def week_start_unix(week: int) -> float:
    """The UNIX time at which full GPS week ``week`` begins."""
    return GPS_EPOCH_UNIX + week * SECONDS_PER_WEEK - GPS_UTC_LEAP_SECONDS


# ---------------------------------------------------------------------------------------------
# The JSON form of a decoded frame. Field names come from the declarations, never from a list.


def _value(v: Any) -> Any:
    return v.hex() if isinstance(v, bytes) else v


def frame_record(frame: Frame) -> dict[str, Any]:
    if isinstance(frame, NavFrame):
        fields = {name: _value(getattr(frame, name)) for name in NAV_LAYOUT.names}
    elif isinstance(frame, MagCalStatus):
        fields = {
            "compasses": [
                {name: _value(getattr(c, name)) for name in COMPASS_LAYOUT.names}
                for c in frame.compasses
            ]
        }
    else:
        fields = {f.name: _value(getattr(frame, f.name)) for f in dataclasses.fields(frame)}
    return {"type": type(frame).__name__, **fields}


def record_line(record: dict[str, Any]) -> str:
    # json writes floats with repr(), which round-trips exactly.
    return json.dumps(record, separators=(",", ":"), allow_nan=False)


def frame_types_for(name: str) -> dict[int, FrameType]:
    return dict(FROM_HOST if name.startswith("host-") else FROM_DEVICE)


def expected_lines(name: str, data: bytes) -> list[str]:
    decoder = FrameDecoder(frame_types_for(name))
    lines = [record_line(frame_record(f)) for f in decoder.feed(data)]
    lines.append(record_line({"stats": decoder.stats.as_dict()}))
    return lines


# ---------------------------------------------------------------------------------------------
# The captures


def clean_122() -> bytes:
    """3 s at 10 Hz, default frames; GPS time crosses the end of full week 2317."""
    device = SimulatedDevice(rate_hz=10, gps_start_unix=week_start_unix(2318) - 1.5, seed=1)
    return device.advance(3.0)


def length_116() -> bytes:
    """2 s at 10 Hz of pre-2019 frames (no GPS week, no second attitude), a NAV30."""
    device = SimulatedDevice(rate_hz=10, frame_length=116, model="NAV30", seed=2)
    return device.advance(2.0)


def length_134() -> bytes:
    """2 s at 10 Hz with the second attitude, a NAV40; the 10-bit week rolls over 1023 -> 0."""
    start = week_start_unix(3072) - 1.0
    device = SimulatedDevice(rate_hz=10, frame_length=134, model="NAV40", gps_start_unix=start)
    return device.advance(2.0)


def faults() -> bytes:
    """4 s at 20 Hz through a bad line: noise, bad checksums, false headers, truncated frames."""
    config = parse_faults(
        ["noise=0.3:24", "checksum=0.1", "false-header=0.1", "truncate=0.1", "sensor=baro:1:2"]
    )
    device = SimulatedDevice(rate_hz=20, faults=config, seed=7)
    return device.advance(4.0)


def gps_loss() -> bytes:
    """8 s at 5 Hz; no fix from 2 s to 5 s; the compass needs calibration; a gyro fault at 6 s."""
    config = parse_faults(["gps-loss=2:5", "compass-cal", "sensor=gyro:6:100"])
    device = SimulatedDevice(rate_hz=5, faults=config, seed=3)
    return device.advance(8.0)


def _calibration_exchange(
    device: SimulatedDevice, schedule: Iterable[tuple[float, MagCalAction]], end: float
) -> tuple[bytes, bytes]:
    device_out = bytearray()
    host_out = bytearray()
    for t, action in schedule:
        device_out += device.advance(t)
        command = encode_magcal_command(action)
        host_out += command
        device.receive(command, t)
    device_out += device.advance(end)
    return bytes(device_out), bytes(host_out)


def _magcal() -> tuple[bytes, bytes]:
    # Start, poll at 4 Hz through waiting, step 1, step 2 and success, accept, then cancel.
    device = SimulatedDevice(
        rate_hz=10, calibration=CalibrationTiming(duration=3.0, waiting=0.5), seed=4
    )
    schedule = [(0.2, MagCalAction.QUERY), (0.25, MagCalAction.START)]
    schedule += [(0.3 + 0.25 * i, MagCalAction.QUERY) for i in range(17)]
    schedule += [
        (4.4, MagCalAction.ACCEPT),
        (4.5, MagCalAction.QUERY),
        (4.6, MagCalAction.CANCEL),
        (4.7, MagCalAction.QUERY),
    ]
    return _calibration_exchange(device, schedule, 5.0)


def magcal() -> bytes:
    """A NAV50's side of a calibration: frames and the 0xA1 replies to 0x04, to success."""
    return _magcal()[0]


def host_magcal() -> bytes:
    """The host's side of the same calibration: 0xCC commands."""
    return _magcal()[1]


def magcal_fail() -> bytes:
    """A NAV30's calibration failing at 60 %, polled at 2 Hz, 5 Hz frames."""
    device = SimulatedDevice(
        rate_hz=5,
        model="NAV30",
        faults=parse_faults(["magcal-fail=60"]),
        calibration=CalibrationTiming(duration=2.0, waiting=0.2),
    )
    schedule = [(0.1, MagCalAction.START)] + [(0.2 + 0.5 * i, MagCalAction.QUERY) for i in range(5)]
    return _calibration_exchange(device, schedule, 2.5)[0]


def odd_lengths() -> bytes:
    """Well-formed frames of undocumented lengths and ids between good ones.

    0xD1 of 118, 130 and 160 bytes (their known prefix decodes, odd_length), 0xD1 of 100 bytes
    (bad_length), an unknown id 0x55 with a false header inside (skipped whole), 0xA1 of 89.
    """
    device = SimulatedDevice(rate_hz=10, frame_length=134, seed=5)
    good = [device.advance(k / 10) for k in range(8)]
    full = good[1][4:-2]
    status = encode_magcal_status(device.calibration.status(0.0))[4:-2]
    pieces = [
        good[0],
        encode_frame(NAV_FRAME_ID, full[:112]),
        good[2],
        encode_frame(NAV_FRAME_ID, full[:124]),
        encode_frame(NAV_FRAME_ID, (full + bytes(range(26)))[:154]),
        good[3],
        encode_frame(NAV_FRAME_ID, full[:94]),
        good[4],
        encode_frame(0x55, HEADER + bytes((122, NAV_FRAME_ID)) + bytes(10)),
        good[5],
        encode_frame(MAGCAL_STATUS_ID, status + b"\x01\x02"),
        good[6],
        good[7],
    ]
    return b"".join(pieces)


def wrong_baud() -> bytes:
    """A NAV50 at 57600 baud read at 115200, then at 9600 (garbage), then at 57600 (frames).

    The garbage is what a UART at the wrong rate makes of the bits (tests/uart.py): not one
    frame may come of it; the frames of the last second all decode.
    """
    from uart import misread

    device = SimulatedDevice(rate_hz=10, seed=6)
    return (
        misread(device.advance(1.0), 57600, 115200)
        + misread(device.advance(2.0), 57600, 9600)
        + device.advance(3.0)
    )


CAPTURES: dict[str, Callable[[], bytes]] = {
    "clean-122": clean_122,
    "length-116": length_116,
    "length-134": length_134,
    "faults": faults,
    "gps-loss": gps_loss,
    "magcal": magcal,
    "host-magcal": host_magcal,
    "magcal-fail": magcal_fail,
    "odd-lengths": odd_lengths,
    "wrong-baud": wrong_baud,
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="change nothing; exit 1 if stale")
    args = parser.parse_args(argv)
    stale = []
    for name, make in CAPTURES.items():
        data = make()
        text = "\n".join(expected_lines(name, data)) + "\n"
        bin_path, jsonl_path = HERE / f"{name}.bin", HERE / f"{name}.jsonl"
        current = (
            bin_path.read_bytes() if bin_path.exists() else None,
            jsonl_path.read_text() if jsonl_path.exists() else None,
        )
        if current == (data, text):
            continue
        stale.append(name)
        if not args.check:
            bin_path.write_bytes(data)
            jsonl_path.write_text(text)
            print(f"wrote {bin_path.name} ({len(data)} bytes) and {jsonl_path.name}")
    if args.check and stale:
        print(f"stale: {', '.join(stale)}; run {Path(__file__).name} to rewrite", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
