"""systemd's notify protocol, spoken by the real daemon to a real AF_UNIX datagram socket.

The test plays systemd: it binds the socket, names it in $NOTIFY_SOCKET (a path, or '@name' in
the abstract namespace), sets a small $WATCHDOG_USEC, and reads what the daemon sends: READY=1
once the endpoint is open, WATCHDOG=1 again and again, STATUS= lines that follow the device,
STOPPING=1 on SIGTERM.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from helpers import PtyDevice, Streamer, until_flowing, wait_for, write_config
from pymavlink import mavutil

from navbridge.adapters.notify import Notifier

WATCHDOG_USEC = 400_000  # pings expected every 0.2 s
CONNECTED = re.compile(r"^STATUS=device connected, (\d+ Hz, )?3D fix, 14 satellites$", re.M)


class NotifySocket:
    """What systemd listens on: one datagram per notification, "KEY=value" lines."""

    def __init__(self, address: str) -> None:
        # "@name" is the abstract namespace: a leading NUL byte for the kernel.
        self.env = address
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind("\0" + address[1:] if address.startswith("@") else address)
        self.received: list[str] = []

    def read(self, seconds: float) -> list[str]:
        """Every notification that arrives in the next ``seconds``."""
        out = []
        deadline = time.monotonic() + seconds
        while (remaining := deadline - time.monotonic()) > 0:
            self.sock.settimeout(remaining)
            try:
                out.append(self.sock.recv(4096).decode())
            except TimeoutError:
                break
        self.received += out
        return out

    def wait_for(self, condition: Callable[[str], bool], timeout: float = 10.0) -> str:
        deadline = time.monotonic() + timeout
        while (remaining := deadline - time.monotonic()) > 0:
            self.sock.settimeout(remaining)
            try:
                message = self.sock.recv(4096).decode()
            except TimeoutError:
                break
            self.received.append(message)
            if condition(message):
                return message
        raise AssertionError(f"no such notification within {timeout} s; got {self.received}")

    def statuses(self) -> list[str]:
        return [
            line.removeprefix("STATUS=")
            for message in self.received
            for line in message.splitlines()
            if line.startswith("STATUS=")
        ]

    def close(self) -> None:
        self.sock.close()


@pytest.fixture(params=["path", "abstract"])
def notify_socket(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[NotifySocket]:
    if request.param == "path":
        address = str(tmp_path / "notify")
    else:
        address = f"@navbridge-test-{os.getpid()}-{time.monotonic_ns()}"
    ns = NotifySocket(address)
    yield ns
    ns.close()


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def lines(message: str) -> set[str]:
    return set(message.splitlines())


def test_ready_watchdog_status_stopping(start_daemon, notify_socket, tmp_path):
    link = tmp_path / "nav0"  # no device yet: the daemon waits for it
    port = free_udp_port()
    # Shorter than the defaults (1 s each): the device is found and declared silent sooner.
    config = write_config(
        tmp_path, "[serial]\nreconnect_interval = 0.2\n[device]\nsilent_timeout = 0.5\n"
    )
    daemon = start_daemon(
        "run",
        "--config",
        str(config),
        "--serial",
        str(link),
        "--out",
        f"udpin:127.0.0.1:{port}",
        env={"NOTIFY_SOCKET": notify_socket.env, "WATCHDOG_USEC": str(WATCHDOG_USEC)},
    )
    ready = notify_socket.wait_for(lambda m: "READY=1" in lines(m))
    assert f"STATUS=waiting for {link}" in lines(ready)

    # READY=1 means the endpoint is open: one datagram sent now is heard and answered.
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255)
    try:
        gcs.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, 0, 0, 0, 0)
        assert wait_for(gcs, "HEARTBEAT", timeout=5.0).get_srcSystem() == 1

        # Pings again and again (every 0.2 s, half of 0.4 s): five of them, however long this
        # machine takes to send them.
        for _ in range(5):
            notify_socket.wait_for(lambda m: "WATCHDOG=1" in lines(m))

        device = PtyDevice(link)
        try:
            notify_socket.wait_for(lambda m: f"STATUS={link} open, no frames yet" in lines(m))
            until_flowing(gcs, device)
            with Streamer(device, rate=50.0):
                # The rate is what the daemon measured: whatever this machine's timing gave.
                notify_socket.wait_for(lambda m: CONNECTED.search(m) is not None)
            notify_socket.wait_for(lambda m: "STATUS=device silent for" in m)
        finally:
            device.close()
    finally:
        gcs.close()

    # The device's whole story, in order, as `systemctl status` showed it.
    kinds = []
    for status in notify_socket.statuses():
        kind = status.split(",")[0].split(" for ")[0]
        if not kinds or kinds[-1] != kind:
            kinds.append(kind)
    assert kinds[:4] == ["waiting", f"{link} open", "device connected", "device silent"]

    assert daemon.stop(signal.SIGTERM) == 0
    # Sent before the daemon exited: waiting in the socket (an AssertionError if it never came).
    notify_socket.wait_for(lambda m: "STOPPING=1" in lines(m), timeout=2.0)
    assert "navbridge stopped" in daemon.log


def test_a_reload_says_reloading_then_ready(start_daemon, notify_socket, tmp_path):
    # systemctl reload's SIGHUP (ExecReload=): systemd sees the reload begin and end.
    daemon = start_daemon(
        "run",
        "--serial",
        str(tmp_path / "nav0"),
        "--out",
        f"udp:127.0.0.1:{free_udp_port()}",
        env={"NOTIFY_SOCKET": notify_socket.env},
    )
    notify_socket.wait_for(lambda m: "READY=1" in lines(m))
    daemon.proc.send_signal(signal.SIGHUP)
    notify_socket.wait_for(lambda m: "RELOADING=1" in lines(m))
    notify_socket.wait_for(lambda m: "READY=1" in lines(m))
    assert daemon.stop(signal.SIGTERM) == 0
    assert "SIGHUP: nothing to reload" in daemon.log


def test_bad_config_exits_78_without_ready(start_daemon, notify_socket, tmp_path):
    bad = write_config(tmp_path, "[serial]\nspeed = 115200\n", "bad.toml")
    daemon = start_daemon("run", "--config", str(bad), env={"NOTIFY_SOCKET": notify_socket.env})
    daemon.proc.wait(30)
    assert daemon.stop() == 78  # EX_CONFIG: the unit's RestartPreventExitStatus
    assert notify_socket.read(0.2) == []
    assert daemon.log.strip().splitlines() == [
        f"navbridge: config error: {bad}: serial.speed: unknown key"
    ]


# -- the watchdog's interval, as systemd hands it over ---------------------------------------


def test_watchdog_interval_is_half_of_watchdog_usec():
    assert Notifier({"WATCHDOG_USEC": "400000"}).watchdog_interval == 0.2
    # A long WatchdogSec is not shortened: half of 30 s, not some maximum.
    assert Notifier({"WATCHDOG_USEC": "30000000"}).watchdog_interval == 15.0
    assert (
        Notifier({"WATCHDOG_USEC": "10000000", "WATCHDOG_PID": str(os.getpid())}).watchdog_interval
        == 5.0
    )
    assert Notifier({}).watchdog_interval is None


def test_watchdog_meant_for_another_process_is_not_ours():
    # systemd names the main process; a child that inherited the environment must not ping.
    env = {"WATCHDOG_USEC": "400000", "WATCHDOG_PID": str(os.getpid() + 1)}
    assert Notifier(env).watchdog_interval is None
    for bad in ("", "0", "-5", "soon"):
        assert Notifier({"WATCHDOG_USEC": bad}).watchdog_interval is None
