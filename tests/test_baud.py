"""The baud-rate watch and hunt on their own: the decoder's real counters, the time passed in.

A "line" here is a real FrameDecoder fed either real frames (the rate is right) or the garbage a
UART makes of a stream at another rate (tests/uart.py resamples the bits), so the counters the
hunter sees are the ones the daemon's decoder produces.
"""

from __future__ import annotations

from typing import Any

import pytest
from helpers import Line

from navbridge.core.baud import (
    BAUD_RATES,
    DWELL,
    FACTORY_BAUD,
    PROOF_BYTES,
    BaudHunter,
    WrongBaudDetector,
)
from navbridge.nav.decoder import FrameDecoder


def look(part: Any, now: float, stats: Any, connected: bool) -> Any:
    """A line watcher's tick (core/output.py's shape): its note, or None."""
    out = part.tick(now, 0.0, connected, stats)
    return out.events[0] if out.events else None


def run(hunter: BaudHunter, line: Line, seconds: float) -> list[str]:
    notes = []
    end = line.now + seconds
    while line.now < end:
        line.step(hunter.baud)
        note = look(hunter, line.now, line.decoder.stats, line.connected)
        if note is not None:
            notes.append(note.message)
    return notes


@pytest.mark.parametrize("device_baud", BAUD_RATES)
def test_the_hunt_finds_every_rate(device_baud: int) -> None:
    hunter = BaudHunter()
    line = Line(device_baud)
    notes = run(hunter, line, len(BAUD_RATES) * DWELL * 1.5)
    assert hunter.locked and hunter.baud == device_baud == hunter.good
    assert notes[-1] == (
        f"NAV frames at {device_baud} baud; set serial.baud = {device_baud} to skip the search"
    )
    # It went round at most once, one rate at a time.
    assert hunter.switches == (BAUD_RATES.index(device_baud) - BAUD_RATES.index(FACTORY_BAUD)) % 8


def test_at_the_factory_rate_there_is_no_search() -> None:
    hunter = BaudHunter()
    notes = run(hunter, Line(FACTORY_BAUD), 1.0)
    assert hunter.locked and hunter.switches == 0 and len(notes) == 1


def test_a_fast_stream_of_garbage_is_left_before_the_dwell() -> None:
    # PROOF_BYTES of garbage without a frame settle it: no need to wait DWELL seconds.
    hunter = BaudHunter()
    line = Line(921600, rate_hz=200.0)
    run(hunter, line, 0.5)
    assert hunter.switches >= 1
    assert line.decoder.stats.bytes_received >= PROOF_BYTES


def test_a_silent_line_is_not_hunted() -> None:
    hunter = BaudHunter()
    stats = FrameDecoder().stats
    for i in range(200):
        assert look(hunter, i * 0.1, stats, True) is None
    assert hunter.baud == FACTORY_BAUD and hunter.switches == 0


def test_the_rate_found_is_kept_across_a_reconnect() -> None:
    hunter = BaudHunter()
    line = Line(460800)
    run(hunter, line, 20.0)
    assert hunter.locked and hunter.good == 460800
    line.connected = False
    run(hunter, line, 1.0)
    assert not hunter.locked and hunter.baud == 460800
    line.connected = True
    before = hunter.switches
    notes = run(hunter, line, 1.0)
    assert hunter.locked and hunter.switches == before  # locked again at once, no search
    assert notes == ["NAV frames at 460800 baud; set serial.baud = 460800 to skip the search"]


def test_a_unit_that_changes_its_rate_is_hunted_again() -> None:
    hunter = BaudHunter()
    line = Line(115200)
    run(hunter, line, 1.0)
    assert hunter.locked
    line.device_baud = 57600
    notes = run(hunter, line, 40.0)
    assert any("NAV frames stopped at 115200 baud" in n for n in notes)
    assert hunter.locked and hunter.baud == 57600


def test_a_reconnect_mid_hunt_resumes_where_it_was() -> None:
    hunter = BaudHunter()
    line = Line(57600)  # the last rate the hunt tries
    while hunter.switches < 2:
        run(hunter, line, 0.05)
    mid = hunter.baud
    assert mid != FACTORY_BAUD and not hunter.locked
    line.connected = False
    run(hunter, line, 0.5)
    assert hunter.baud == mid  # nothing was found yet, so nothing to go back to


def test_first_rate_must_be_hunted() -> None:
    with pytest.raises(ValueError, match="not one of the rates"):
        BaudHunter(first=12345)


def test_the_detector_says_it_once_and_suggests_auto() -> None:
    detector = WrongBaudDetector(115200)
    line = Line(57600)
    notes = []
    for _ in range(400):  # 20 s of garbage
        line.step(115200)
        note = look(detector, line.now, line.decoder.stats, True)
        if note is not None:
            notes.append(note)
    assert len(notes) == 1
    assert notes[0].warning
    assert "at 115200 baud but no valid frame" in notes[0].message
    assert "--baud auto" in notes[0].message


def test_the_detector_rearms_after_frames_and_reconnects() -> None:
    detector = WrongBaudDetector(115200)
    line = Line(57600)

    def run_for(seconds: float, connected: bool = True) -> int:
        count = 0
        end = line.now + seconds
        while line.now < end:
            line.step(115200)
            count += look(detector, line.now, line.decoder.stats, connected) is not None
        return count

    assert run_for(5) == 1
    line.device_baud = 115200  # right now: frames
    assert run_for(2) == 0
    line.device_baud = 57600
    assert run_for(5) == 1  # a new episode
    assert run_for(1, connected=False) == 0
    assert run_for(5) == 1  # and after a reconnect


def test_the_detector_is_quiet_with_good_frames_or_none() -> None:
    detector = WrongBaudDetector(115200)
    line = Line(115200)
    for _ in range(200):
        line.step(115200)
        assert look(detector, line.now, line.decoder.stats, True) is None
    idle = FrameDecoder().stats
    for i in range(200):
        assert look(detector, i * 0.1, idle, True) is None
