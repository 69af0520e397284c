"""Reading the port once per frame (adapters/serial.py, docs/service.md "Reading the port"): the
real SerialPort on real pseudo-terminals, a frame in pieces as a USB adapter hands it over, a
frame cut short, ``[serial] max_latency``; the low-latency setting and the two keys' checks.

No timing is asserted beyond generous bounds (a frame arrives "within 1 s"): what is checked is
that every frame is decoded once, in order, whatever the pieces; the wake-ups saved are measured
by hand (the figures are in the closing note of the work).
"""

from __future__ import annotations

import asyncio
import fcntl
import logging
import os
import select
import termios
import time
from pathlib import Path

import pytest
from helpers import PtyDevice, nav_bytes, navbridge, running, until, write_config

from navbridge.adapters.fd_reader import READ_SIZE
from navbridge.adapters.low_latency import TIOCGSERIAL, set_low_latency
from navbridge.adapters.serial import SerialPort
from navbridge.config import SerialConfig, load_config
from navbridge.config_errors import ConfigError
from navbridge.exits import EX_CONFIG
from navbridge.nav.decoder import FrameDecoder
from navbridge.nav.encoder import encode_magcal_status
from navbridge.nav.frames import NAV_LENGTH_LEGACY, CompassCalState, MagCalStatus, NavFrame

BAUD = 460800


class Reader:
    """A SerialPort on ``device`` paced by its own decoder, as the daemon's is: the counters of
    the NAV frames' counters it decoded, in order, the calibration answers and the size of each
    read."""

    def __init__(self, device: PtyDevice, max_latency: float = 0.0) -> None:
        self.decoder = FrameDecoder()
        self.counters: list[int] = []
        self.answers: list[MagCalStatus] = []
        self.sizes: list[int] = []  # of each read handed over
        self.link = SerialPort(device.path, BAUD, on_data=self._data, reconnect_interval=30.0)
        self.link.pace(self.decoder.needed, SerialConfig(port=device.path, max_latency=max_latency))

    def _data(self, data: bytes) -> None:
        self.sizes.append(len(data))
        for frame in self.decoder.feed(data):
            if isinstance(frame, MagCalStatus):
                self.answers.append(frame)
            else:
                assert isinstance(frame, NavFrame)
                self.counters.append(frame.counter)


def write(device: PtyDevice, data: bytes) -> None:
    assert device.master is not None
    assert os.write(device.master, data) == len(data)


# -- the decoder's count of what the frame begun still needs ----------------------------------


def test_needed_counts_the_rest_of_the_frame_begun() -> None:
    frame = nav_bytes()
    for cut in range(len(frame) + 1):
        decoder = FrameDecoder()
        decoder.feed(frame[:cut])
        # Nothing known before the length byte; the rest of the frame after it; 0 once decoded.
        expected = 0 if cut < 3 or cut == len(frame) else len(frame) - cut
        assert decoder.needed() == expected, cut


def test_needed_after_noise_and_a_false_header() -> None:
    decoder = FrameDecoder()
    decoder.feed(b"\x00\x11\x22")
    assert decoder.needed() == 0
    decoder.feed(b"\xeb\x90\xff\xd1")  # claims 255 bytes
    assert decoder.needed() == 255 - 4
    decoder = FrameDecoder()
    decoder.feed(b"\x00\xeb")
    assert decoder.needed() == 0


# -- the real link on a pty --------------------------------------------------------------------


@pytest.fixture(params=["epoll", "loop"])
def port_watch(request, monkeypatch) -> str:
    """The port watched through its own epoll (Linux), and through the loop's add_reader and
    remove_reader, as where there is no epoll (macOS): the link reads the same either way."""
    if request.param == "loop":
        monkeypatch.delattr(select, "epoll")
    return request.param


@pytest.mark.usefixtures("port_watch")
async def test_a_frame_split_at_every_point_decodes_once(tmp_path: Path) -> None:
    """Each frame in two writes, cut at every byte boundary in turn, the second after the
    first has been read (the link then waits out the rest at the line's rate); a third frame of
    the series comes whole. Every frame decodes once, in order."""
    device = PtyDevice(tmp_path / "pty")
    reader = Reader(device)
    try:
        async with running(reader.link):
            length = len(nav_bytes())
            expected = []
            for cut in range(1, length):
                frame = nav_bytes(counter=cut)
                write(device, frame[:cut])
                await asyncio.sleep(0.001)
                write(device, frame[cut:])
                expected.append(cut)
                n = len(expected)
                assert await until(lambda: len(reader.counters) >= n, 1.0), cut  # noqa: B023
            assert reader.counters == expected
            assert reader.decoder.stats.bytes_skipped == 0
    finally:
        device.unplug()


async def test_a_frame_in_many_pieces_decodes_once(tmp_path: Path) -> None:
    """One byte per write, as a slow adapter might hand a frame over: one frame."""
    device = PtyDevice(tmp_path / "pty")
    reader = Reader(device)
    try:
        async with running(reader.link):
            for byte in nav_bytes(counter=7):
                write(device, bytes([byte]))
                await asyncio.sleep(0.0002)
            assert await until(lambda: reader.counters == [7], 1.0)
    finally:
        device.unplug()


async def test_a_stream_that_keeps_coming_is_read_a_bounded_read_at_a_time(
    tmp_path: Path,
) -> None:
    """Frames written as fast as the pty takes them, for a second and more: n_tty hands a read
    over 64 bytes at a time (VMIN above 64), and the reader gathers the pieces of one read, no
    more than one read's worth; never the stream itself, which would hold the loop and its
    memory for as long as the stream outran the pieces. Every frame decodes once, in order."""
    device = PtyDevice(tmp_path / "pty")
    reader = Reader(device)
    count = 20000
    assert device.master is not None
    master = os.dup(device.master)

    def flood() -> None:
        for k in range(count):
            frame = memoryview(nav_bytes(counter=k))
            while frame:
                try:
                    frame = frame[os.write(master, frame) :]
                except BlockingIOError:
                    time.sleep(0.0005)

    try:
        async with running(reader.link):
            await asyncio.to_thread(flood)
            assert await until(lambda: len(reader.counters) >= count, 30.0), len(reader.counters)
        assert reader.counters == list(range(count))
        assert max(reader.sizes) <= READ_SIZE, max(reader.sizes)
    finally:
        os.close(master)
        device.unplug()


@pytest.mark.usefixtures("port_watch")
@pytest.mark.parametrize("kept", [3, 4, 60, 121])
async def test_a_truncated_frame_does_not_hold_up_the_next(tmp_path: Path, kept: int) -> None:
    """A frame cut short (a cable pulled mid-frame, a unit reset), then a good frame: the good
    one is decoded, within 1 s, whether it follows at once or after a pause."""
    device = PtyDevice(tmp_path / "pty")
    reader = Reader(device)
    try:
        async with running(reader.link):
            write(device, nav_bytes(counter=1)[:kept])
            write(device, nav_bytes(counter=2))
            assert await until(lambda: reader.counters == [2], 1.0), reader.counters
            write(device, nav_bytes(counter=3)[:kept])
            await asyncio.sleep(0.2)  # the wait for its rest is long over
            write(device, nav_bytes(counter=4))
            assert await until(lambda: reader.counters == [2, 4], 1.0), reader.counters
    finally:
        device.unplug()


async def test_a_false_header_claiming_a_long_frame_does_not_stop_the_reads(
    tmp_path: Path,
) -> None:
    """A false header that claims 255 bytes: the wait for its rest is cut at the longest frame
    the unit sends, and the reads go on. (The decoder keeps the frames inside the claimed
    length until it is in, by design: here the third good frame completes it.)"""
    device = PtyDevice(tmp_path / "pty")
    reader = Reader(device)
    try:
        async with running(reader.link):
            write(device, b"\xeb\x90\xff\xd1")  # 255 bytes announced, none follow
            await asyncio.sleep(0.05)
            for k in (5, 6, 7):
                write(device, nav_bytes(counter=k))
                await asyncio.sleep(0.005)
            assert await until(lambda: reader.counters == [5, 6, 7], 1.0), reader.counters
    finally:
        device.unplug()


async def test_max_latency_delivers_every_frame_in_order(tmp_path: Path) -> None:
    """``max_latency = 50``: frames written one by one, some in pieces, all arrive, in order,
    none lost, and the last within 1 s of being written."""
    device = PtyDevice(tmp_path / "pty")
    reader = Reader(device, max_latency=50)
    try:
        async with running(reader.link):
            for k in range(1, 41):
                frame = nav_bytes(counter=k)
                if k % 3:
                    write(device, frame)
                else:
                    write(device, frame[:50])
                    await asyncio.sleep(0.001)
                    write(device, frame[50:])
                await asyncio.sleep(0.005)
            assert await until(lambda: len(reader.counters) >= 40, 1.0), reader.counters
            assert reader.counters == list(range(1, 41))
    finally:
        device.unplug()


async def test_max_latency_reads_a_lone_frame(tmp_path: Path) -> None:
    """A quiet port after a burst: the next frame still comes, within 1 s."""
    device = PtyDevice(tmp_path / "pty")
    reader = Reader(device, max_latency=20)
    try:
        async with running(reader.link):
            write(device, nav_bytes(counter=1))
            assert await until(lambda: reader.counters == [1], 1.0)
            await asyncio.sleep(0.1)
            write(device, nav_bytes(counter=2))
            assert await until(lambda: reader.counters == [1, 2], 1.0)
    finally:
        device.unplug()


# -- what the kernel holds (termios VMIN) must not be held for ever ------------------------------

_COMPASS = CompassCalState(0.0, 0.0, 1.0, 0, 0b001, 2, 1, 40, bytes(10))  # step 1, 40 %
ANSWER = encode_magcal_status(MagCalStatus((_COMPASS,) * 3))  # 87 bytes


async def stream(device: PtyDevice, reader: Reader, counters: range) -> None:
    """NAV frames one by one, each read before the next: the reader then expects whole ones."""
    for k in counters:
        write(device, nav_bytes(counter=k))
        assert await until(lambda: reader.counters[-1:] == [k], 1.0), reader.counters  # noqa: B023


async def test_a_lone_short_answer_is_read_when_nothing_follows(tmp_path: Path) -> None:
    """The unit's calibration answer (87 bytes) after NAV frames (122), the stream stopped:
    fewer bytes than a NAV frame, and none after them. It is still read."""
    device = PtyDevice(tmp_path / "pty")
    reader = Reader(device)
    try:
        async with running(reader.link):
            await stream(device, reader, range(1, 6))
            write(device, ANSWER)
            assert await until(lambda: len(reader.answers) == 1, 5.0)
            assert reader.answers[0].compasses[0].completion_pct == 40
            await stream(device, reader, range(6, 8))  # and the stream goes on when it comes back
    finally:
        device.unplug()


@pytest.mark.parametrize("kept", [10, 60, 121])
async def test_a_frame_cut_off_for_good_does_not_hold_up_the_next_frames(
    tmp_path: Path, kept: int
) -> None:
    """A unit reset mid-frame: its NAV frame (122 bytes) cut off, the rest never sent, and the
    unit back with shorter frames (116 bytes, an older firmware's). Each is read before the
    next is sent, the last one too. (At least 6 bytes kept: the decoder rejects the cut frame
    once its claimed 122 bytes are in, which with fewer takes the second short frame.)"""
    device = PtyDevice(tmp_path / "pty")
    reader = Reader(device)
    try:
        async with running(reader.link):
            await stream(device, reader, range(1, 4))
            write(device, nav_bytes(counter=4)[:kept])
            await asyncio.sleep(0.01)  # read on its own: the reader awaits the rest
            for k in range(5, 9):
                write(device, nav_bytes(NAV_LENGTH_LEGACY, counter=k))
                assert await until(lambda: reader.counters[-1:] == [k], 5.0), reader.counters  # noqa: B023
            assert reader.counters == [1, 2, 3, 5, 6, 7, 8]
    finally:
        device.unplug()


async def test_the_port_reads_and_keeps_its_speed_after_a_baud_change(tmp_path: Path) -> None:
    """``--baud auto`` changes the open port's speed: the reads go on, frames in pieces too,
    and the port stays at the new speed (the reader's own termios changes must not put the old
    one back)."""
    device = PtyDevice(tmp_path / "pty")
    reader = Reader(device)
    try:
        async with running(reader.link):
            await stream(device, reader, range(1, 4))
            reader.link.set_baud(115200)
            for k in range(4, 8):
                frame = nav_bytes(counter=k)
                for piece in (frame[:30], frame[30:61], frame[61:]):
                    write(device, piece)
                    await asyncio.sleep(0.002)
                assert await until(lambda: reader.counters[-1:] == [k], 1.0), reader.counters  # noqa: B023
            await stream(device, reader, range(8, 10))
            assert reader.counters == list(range(1, 10))
            assert device.slave is not None
            speeds = termios.tcgetattr(device.slave)[4:6]
            assert speeds == [termios.B115200, termios.B115200]
    finally:
        device.unplug()


async def test_another_reader_of_the_port_is_reported(tmp_path: Path, caplog) -> None:
    """Bytes the poll announced taken before the read (another program reading the tty, made
    to happen here by flushing the port's input just before the read): said once, the link
    stays up, and frames go on being read."""
    device = PtyDevice(tmp_path / "pty")
    reader = Reader(device)
    link = reader.link
    loop = asyncio.get_running_loop()
    try:
        async with running(link):
            await stream(device, reader, range(1, 4))
            assert device.slave is not None
            slave = device.slave
            for k in range(4, 7):
                write(device, nav_bytes(counter=k))
                time.sleep(0.05)  # without yielding: the bytes wait for the loop's next poll
                loop.call_soon(termios.tcflush, slave, termios.TCIFLUSH)  # runs before the read
                await asyncio.sleep(0)
                await asyncio.sleep(0.05)
            await stream(device, reader, range(7, 9))
            assert reader.counters == [1, 2, 3, 7, 8]
            assert link.empty_reads >= 1
            assert link.connected and link.connects == 1
        said = [r.getMessage() for r in caplog.records]
        assert len([m for m in said if "another program is reading" in m]) == 1, said
        assert not any("reconnecting" in m for m in said)
    finally:
        device.unplug()


# -- low latency ---------------------------------------------------------------------------------


def test_low_latency_leaves_a_pty_alone(tmp_path: Path, caplog) -> None:
    """A pty has neither setting: nothing is done and nothing said above debug."""
    device = PtyDevice(tmp_path / "pty")
    try:
        assert device.slave is not None
        with pytest.raises(OSError):
            fcntl.ioctl(device.slave, TIOCGSERIAL, bytes(72))  # no serial_struct to change
        with caplog.at_level(logging.DEBUG, "navbridge"):
            assert set_low_latency(device.slave, device.path) is None
        assert not [r for r in caplog.records if r.levelno >= logging.INFO]
    finally:
        device.unplug()


async def test_the_link_on_a_pty_says_nothing_of_low_latency(tmp_path: Path, caplog) -> None:
    device = PtyDevice(tmp_path / "pty")
    reader = Reader(device)
    try:
        with caplog.at_level(logging.INFO, "navbridge"):
            async with running(reader.link):
                write(device, nav_bytes(counter=1))
                assert await until(lambda: reader.counters == [1], 1.0)
        said = [r.getMessage() for r in caplog.records]
        assert not [m for m in said if "latency" in m], said
        assert not [r for r in caplog.records if r.levelno >= logging.WARNING], said
    finally:
        device.unplug()


def fake_ftdi(root: Path, timer: str) -> Path:
    """A sysfs tree with ftdi_sio's latency_timer for ttyUSB0, and a device path named so.
    There is no FTDI adapter on the machines the tests run on: a fake sysfs root is the only
    way to exercise the attribute."""
    attribute = root / "sys" / "class" / "tty" / "ttyUSB0" / "device" / "latency_timer"
    attribute.parent.mkdir(parents=True)
    attribute.write_text(timer)
    node = root / "dev" / "ttyUSB0"
    node.parent.mkdir()
    node.touch()
    return attribute


def test_low_latency_sets_the_latency_timer(tmp_path: Path) -> None:
    attribute = fake_ftdi(tmp_path, "16\n")
    device = PtyDevice(tmp_path / "pty")  # the ioctl fails on it: the attribute does the work
    try:
        assert device.slave is not None
        done = set_low_latency(device.slave, str(tmp_path / "dev" / "ttyUSB0"), tmp_path / "sys")
        assert done == "low latency on (latency timer 16 -> 1 ms)"
        assert attribute.read_text().strip() == "1"
    finally:
        device.unplug()


def test_low_latency_already_on_says_nothing(tmp_path: Path) -> None:
    attribute = fake_ftdi(tmp_path, "1\n")
    device = PtyDevice(tmp_path / "pty")
    try:
        assert device.slave is not None
        path = str(tmp_path / "dev" / "ttyUSB0")
        assert set_low_latency(device.slave, path, tmp_path / "sys") is None
        assert attribute.read_text().strip() == "1"
    finally:
        device.unplug()


# -- the keys ------------------------------------------------------------------------------------


def test_the_keys_default_and_take_their_range(tmp_path: Path) -> None:
    assert load_config().serial.low_latency is True
    assert load_config().serial.max_latency == 0
    config = write_config(tmp_path, "[serial]\nlow_latency = false\nmax_latency = 1000\n")
    serial = load_config(config).serial
    assert (serial.low_latency, serial.max_latency) == (False, 1000)


@pytest.mark.parametrize(
    ("line", "key"),
    [
        ("max_latency = -1", "serial.max_latency"),
        ("max_latency = 1001", "serial.max_latency"),
        ("max_latency = 'soon'", "serial.max_latency"),
        ("low_latency = 'maybe'", "serial.low_latency"),
        ("low_latency = 2", "serial.low_latency"),
    ],
)
def test_bad_values_name_the_key(tmp_path: Path, line: str, key: str) -> None:
    config = write_config(tmp_path, f"[serial]\n{line}\n")
    with pytest.raises(ConfigError, match=key):
        load_config(config)


def test_a_bad_value_exits_78_with_one_line(tmp_path: Path) -> None:
    config = write_config(tmp_path, "[serial]\nmax_latency = 5000\n", "bad.toml")
    result = navbridge("check-config", str(config))
    assert result.returncode == EX_CONFIG
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "serial.max_latency: 5000 is not a number at least 0 and at most 1000" in lines[0]


def test_the_keys_are_documented() -> None:
    repo = Path(__file__).resolve().parent.parent
    example = (repo / "config" / "navbridge.toml").read_text()
    service = (repo / "docs" / "service.md").read_text()
    for key in ("low_latency", "max_latency"):
        assert f"\n{key} = " in example, key
        assert key in service, key
