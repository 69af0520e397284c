"""Serial faults against the real daemon on real pseudo-terminals (unplug/replug of a whole pty is
in test_daemon_e2e.py): an I/O error in the middle of a frame, a device that goes silent, a
device at another baud rate, ``--baud auto``, and a device that does not read what we write.

A pty carries bytes at any speed, but the speed the daemon set on its end can be read from the
master: on Linux ``tcgetattr`` on a pty master reports the slave's termios. :class:`BaudDevice`
uses that to behave like a UART at a fixed rate: valid frames when the daemon's port is at the
device's rate, and otherwise the garbage a UART at the daemon's rate makes of them
(tests/uart.py).
"""

from __future__ import annotations

import asyncio
import contextlib
import fcntl
import os
import termios
import threading
import time
from pathlib import Path

import pytest
from helpers import (
    PtyDevice,
    Streamer,
    drain,
    isclose,
    nav_bytes,
    running,
    until,
    until_flowing,
    wait_for,
    write_config,
)
from uart import misread

from navbridge.adapters.serial import MAX_PENDING_WRITE, SerialPort
from navbridge.core.baud import BAUD_RATES

MAV_STATE_ACTIVE = 4
MAV_STATE_CRITICAL = 5

SPEEDS = {getattr(termios, f"B{rate}"): rate for rate in BAUD_RATES}
TIOCVHANGUP = 0x5437  # Linux's; Python's termios lacks the name


def run(start_daemon, device, port, *extra):
    return start_daemon("run", "--serial", device.path, "--out", f"udp:127.0.0.1:{port}", *extra)


def quick(tmp_path: Path) -> tuple[str, str]:
    """``--config`` of a configuration whose waits are shorter than the defaults' (reconnect and
    silence 1 s, HEARTBEAT 1 Hz): the same behaviour, sooner."""
    text = "[serial]\nreconnect_interval = 0.2\n[device]\nsilent_timeout = 0.5\n"
    return "--config", str(write_config(tmp_path, text + "[mavlink.rates]\nheartbeat = 5\n"))


def wait_log(daemon, text: str, timeout: float = 15.0) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        log = daemon.log
        if text in log:
            return log
        time.sleep(0.1)
    raise AssertionError(f"{text!r} not in the log within {timeout} s:\n{daemon.log}")


class BaudDevice:
    """A NAV unit at ``baud`` behind a pty, 50 frames/s: readable only at the same rate."""

    def __init__(self, device: PtyDevice, baud: int, **fields: object) -> None:
        self.device = device
        self.baud = baud
        self.frame = nav_bytes(**fields)
        self.seen: set[int] = set()  # the rates the daemon's end was set to
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    @staticmethod
    def park(device: PtyDevice) -> None:
        """Set a new pty to a rate the daemon never uses (300), before the daemon opens it: a
        BaudDevice sends nothing until the daemon's open sets a rate of its own."""
        assert device.slave is not None
        attrs = termios.tcgetattr(device.slave)
        attrs[4] = attrs[5] = termios.B300
        termios.tcsetattr(device.slave, termios.TCSANOW, attrs)

    def reader_baud(self) -> int | None:
        assert self.device.master is not None
        return SPEEDS.get(termios.tcgetattr(self.device.master)[4])

    def _run(self) -> None:
        while not self._stop.is_set():
            with contextlib.suppress(OSError, AssertionError):
                reader = self.reader_baud()
                if reader is not None:
                    self.seen.add(reader)
                    data = self.frame
                    if reader != self.baud:
                        data = misread(data, self.baud, reader)
                    self.device.write(data)
            self._stop.wait(0.02)

    def __enter__(self) -> BaudDevice:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


def test_the_master_reports_the_speed_the_daemon_set(tmp_path: Path) -> None:
    """The premise of BaudDevice, checked rather than assumed."""
    import serial

    dev = PtyDevice(tmp_path / "probe")
    try:
        with serial.Serial(dev.path, 57600) as port:
            assert SPEEDS[termios.tcgetattr(dev.master)[4]] == 57600
            port.baudrate = 460800
            assert SPEEDS[termios.tcgetattr(dev.master)[4]] == 460800
    finally:
        dev.close()


def test_the_device_vanishing_mid_frame(start_daemon, device, gcs, tmp_path):
    """The master closes with half a frame sent: reads fail with EIO. The daemon reconnects, the
    half frame is never delivered, and the next whole frame is."""
    conn, port = gcs
    d = run(start_daemon, device, port, *quick(tmp_path))
    until_flowing(conn, device)
    half = nav_bytes(roll=0.25)
    device.write(half[: len(half) // 2])
    time.sleep(0.2)
    assert device.master is not None
    os.close(device.master)  # the slave stays open here: the daemon's read gets EIO
    device.master = None
    wait_for(conn, "STATUSTEXT", condition=lambda m: "serial port lost" in m.text)
    os.close(device.slave)
    device.slave = None
    device.plug()
    got = set()
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and 0.321 not in got:
        device.write(nav_bytes(roll=0.321))
        msg = conn.recv_match(type="ATTITUDE", blocking=True, timeout=0.1)
        if msg is not None:
            got.add(round(msg.roll, 3))
    assert got == {0.321}, f"{got}\n{d.log}"  # never the half frame's 0.25
    log = wait_log(d, "reconnecting")
    assert "Traceback" not in log
    assert d.proc.poll() is None


def test_a_device_that_goes_silent_and_comes_back(start_daemon, device, gcs, tmp_path):
    conn, port = gcs
    d = run(start_daemon, device, port, *quick(tmp_path))
    until_flowing(conn, device)
    with Streamer(device):
        wait_for(conn, "HEARTBEAT", condition=lambda m: m.system_status == MAV_STATE_ACTIVE)
    # Silence: the port stays open, no byte comes.
    text = wait_for(conn, "STATUSTEXT", condition=lambda m: "no data from device" in m.text)
    assert text.severity == 2  # MAV_SEVERITY_CRITICAL
    wait_for(conn, "HEARTBEAT", condition=lambda m: m.system_status == MAV_STATE_CRITICAL)
    with Streamer(device):
        wait_for(conn, "STATUSTEXT", condition=lambda m: "receiving device data" in m.text)
        wait_for(conn, "HEARTBEAT", condition=lambda m: m.system_status == MAV_STATE_ACTIVE)
    assert d.proc.poll() is None


def test_a_device_at_another_baud_rate_is_reported_once(start_daemon, device, gcs):
    conn, port = gcs
    BaudDevice.park(device)
    d = run(start_daemon, device, port)  # 115200, the default
    wait_for(conn, "HEARTBEAT")
    with BaudDevice(device, 57600) as unit:
        log = wait_log(d, "try --baud auto")
        time.sleep(4.0)  # longer than the detector's window: it must not say it again
        log = d.log
        assert unit.seen == {115200}
    lines = [line for line in log.splitlines() if "no valid frame" in line]
    assert len(lines) == 1, log
    assert lines[0].startswith("WARNING") and "at 115200 baud" in lines[0]
    assert conn.recv_match(type="ATTITUDE", blocking=False) is None  # garbage never became data


def test_baud_auto_finds_the_rate_and_keeps_it_across_a_replug(start_daemon, device, gcs, tmp_path):
    conn, port = gcs
    BaudDevice.park(device)
    d = run(start_daemon, device, port, "--baud", "auto", *quick(tmp_path))
    with BaudDevice(device, 460800, roll=0.123) as unit:
        att = wait_for(conn, "ATTITUDE", timeout=30)
        assert isclose(att.roll, 0.123)
        log = wait_log(d, "NAV frames at 460800 baud")
        assert "no NAV frames at 115200 baud, trying 230400" in log
        assert unit.seen >= {115200, 230400, 460800}
    device.unplug()
    wait_for(conn, "STATUSTEXT", condition=lambda m: "serial port lost" in m.text)
    device.plug(termios.B300)  # parked before the link appears: the daemon cannot race it
    with BaudDevice(device, 460800, roll=0.456) as unit:
        wait_for(conn, "ATTITUDE", timeout=15, condition=lambda m: isclose(m.roll, 0.456))
        assert unit.seen == {460800}  # reopened at the rate found: no second search
    assert d.log.count("trying") == log.count("trying")
    assert "Traceback" not in d.log


def test_a_device_that_does_not_read_never_stalls_the_frames(start_daemon, device, gcs):
    """The device stops taking input (output suspended on the tty, as a device holding CTS low
    would): our writes queue, frames keep flowing, and the queue drains when it reads again."""
    conn, port = gcs
    run(start_daemon, device, port)
    until_flowing(conn, device)
    assert device.slave is not None
    termios.tcflow(device.slave, termios.TCOOFF)
    with Streamer(device, rate=50.0, roll=0.2):
        # A calibration: the start and 5 polls a second, none of which can reach the device.
        conn.mav.command_long_send(1, 0, 42424, 0, 0, 0, 1, 0, 0, 0, 0)
        assert wait_for(conn, "COMMAND_ACK").result == 0
        rolls = [m.roll for m in drain(conn, 2.0) if m.get_type() == "ATTITUDE"]
        assert len(rolls) >= 40 and all(isclose(r, 0.2) for r in rolls)
        assert device.read_available() == b""
        termios.tcflow(device.slave, termios.TCOON)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and device.received.count(b"\xeb\x90\x07\xcc") < 5:
            device.read_available()
            time.sleep(0.05)
    assert device.received.startswith(b"\xeb\x90\x07\xcc\x01\x4f\x02")  # the start came first
    assert device.received.count(b"\xeb\x90\x07\xcc\x04") >= 4  # then the queued polls


async def test_writes_to_a_device_that_never_reads_are_bounded(tmp_path: Path) -> None:
    """SerialPort itself on a real pty: a flood of writes the device never takes is bounded by
    MAX_PENDING_WRITE (the rest dropped and counted) while every frame sent is still read."""
    dev = PtyDevice(tmp_path / "stuck")
    received = bytearray()
    link = SerialPort(dev.path, 115200, on_data=received.extend)
    try:
        async with running(link):
            assert dev.slave is not None
            termios.tcflow(dev.slave, termios.TCOOFF)
            command = b"\xeb\x90\x07\xcc\x04\x52\x02"
            frame = nav_bytes()
            for _ in range(20):
                for _ in range(500):
                    link.write(command)
                dev.write(frame)
                await asyncio.sleep(0.01)  # the loop reads between bursts of writes
            await until(lambda: len(received) >= 20 * len(frame), timeout=30)
            assert bytes(received) == frame * 20
            accepted = link.bytes_written // len(command)
            assert link.writes_overflowed == 10_000 - accepted
            # The bound, plus what the kernel took.
            assert link.bytes_written <= MAX_PENDING_WRITE + 4096
            termios.tcflow(dev.slave, termios.TCOON)
    finally:
        dev.close()


async def test_a_read_that_finds_nothing_is_not_an_unplug(tmp_path: Path, caplog) -> None:
    """Another reader of the tty (ModemManager probing, a terminal) can take the bytes the
    poll announced; pyserial's VMIN=0 then makes the read return nothing, as an unplugged
    adapter's does. Made to happen here on purpose: bytes arrive, the loop sees the port
    readable, and the input queue is flushed (in a callback that runs just before the read, in
    the same loop iteration). The link must stay up and go on reading, not drop the port for
    its reconnect interval."""
    dev = PtyDevice(tmp_path / "pty")
    received = bytearray()
    link = SerialPort(dev.path, 115200, on_data=received.extend, reconnect_interval=30.0)
    loop = asyncio.get_running_loop()
    try:
        async with running(link):
            assert dev.slave is not None
            slave = dev.slave
            for _ in range(3):
                dev.write(b"lost")
                time.sleep(0.05)  # without yielding: the bytes wait for the loop's next poll
                loop.call_soon(termios.tcflush, slave, termios.TCIFLUSH)  # runs before the read
                await asyncio.sleep(0)
                await asyncio.sleep(0.05)
            assert received == b""  # each time, the read found nothing
            frame = nav_bytes()
            dev.write(frame)
            await until(lambda: bytes(received) == frame)
            assert bytes(received) == frame
            assert link.connected
            assert link.connects == 1
            assert link.empty_reads == 3
        # Another program taking the bytes is the likely cause, and is said once.
        said = [r.getMessage() for r in caplog.records]
        assert len([m for m in said if "another program is reading" in m]) == 1
        assert not any("reconnecting" in m for m in said)
    finally:
        dev.close()


async def test_a_tty_that_hangs_up_is_a_lost_device(tmp_path: Path) -> None:
    """What an unplugged USB adapter's tty does: hung up, it reads 0 bytes and polls POLLHUP.
    TIOCVHANGUP does that to a pty (it needs CAP_SYS_ADMIN: skipped without it)."""
    dev = PtyDevice(tmp_path / "pty")
    link = SerialPort(dev.path, 115200, on_data=lambda _: None, reconnect_interval=30.0)
    try:
        async with running(link):
            assert dev.slave is not None
            try:
                fcntl.ioctl(dev.slave, TIOCVHANGUP)
            except PermissionError:
                pytest.skip("TIOCVHANGUP needs CAP_SYS_ADMIN")
            assert await until(lambda: not link.connected)
    finally:
        dev.close()


async def test_a_second_reader_of_the_port_waits_until_it_is_free(tmp_path: Path, caplog) -> None:
    """Two navbridges on one device would each lose the frames the other read: the second
    waits, saying the port is in use, and takes it over once the first lets go."""
    dev = PtyDevice(tmp_path / "pty")
    first = SerialPort(dev.path, 115200, on_data=lambda _: None)
    received = bytearray()
    second = SerialPort(dev.path, 115200, on_data=received.extend, reconnect_interval=0.1)
    try:
        async with running(first) as first_task, running(second, connected=False):
            await asyncio.sleep(0.5)
            assert not second.connected
            waiting = [r.getMessage() for r in caplog.records if "waiting for" in r.getMessage()]
            assert waiting == [
                f"waiting for {dev.path}: in use by another program, which holds "
                "its lock (another navbridge?)"
            ]
            first_task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await first_task
            assert await until(lambda: second.connected)
            frame = nav_bytes()
            dev.write(frame)
            assert await until(lambda: bytes(received) == frame)
    finally:
        dev.close()
