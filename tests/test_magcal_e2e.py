"""Compass calibration end to end: real ground stations, the real daemon, a real pty device.

The device is a thread on the pty's master side: it streams NAV frames and answers the daemon's
0xCC commands with the simulator's calibration (navbridge.sim.calibration) on a short timing,
so each 0x04 gets an 0xA1 and a calibration reaches success in about a second. The ground
stations are MAVProxy itself under pexpect (as ArduPilot's autotest drives it), QGroundControl's
command sequence replayed with pymavlink, and ``navbridge magcal`` as a user runs it.

Every wait is for a condition, with a generous timeout; nothing asserts how long anything took.
"""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pexpect
import pytest
from helpers import REPO, Daemon, PtyDevice, drain, mavutil, nav_bytes, wait_for, write_config

from navbridge.nav.decoder import FROM_HOST, FrameDecoder
from navbridge.nav.encoder import encode_magcal_command, encode_magcal_status
from navbridge.nav.frames import MagCalAction, MagCalCommand
from navbridge.sim.calibration import CalibrationTiming, CompassCalibration

START, ACCEPT, CANCEL = 42424, 42425, 42426  # MAV_CMD_DO_{START,ACCEPT,CANCEL}_MAG_CAL
ACCEPTED = 0
MAG_CAL_SUCCESS, MAG_CAL_FAILED = 4, 5
ACCEPT_FRAME = bytes.fromhex("eb9007cc035102")  # 0xCC accept, as the device sees it
assert encode_magcal_command(MagCalAction.ACCEPT) == ACCEPT_FRAME

FAST = CalibrationTiming(duration=0.8, waiting=0.2)
SLOW = CalibrationTiming(duration=60.0, waiting=0.2)  # still running when the test acts
MAVPROXY = Path(sys.executable).with_name("mavproxy.py")
NAVBRIDGE = (sys.executable, "-m", "navbridge")


class ScriptedDevice:
    """A NAV unit on the pty's master side, run by a thread.

    ``fail_pct``/``fail_attempts``: the first ``fail_attempts`` calibrations fail on reaching
    ``fail_pct`` percent. ``silent``: polls go unanswered (the frames keep coming).
    """

    def __init__(
        self,
        pty: PtyDevice,
        compasses: int = 1,
        timing: CalibrationTiming = FAST,
        fail_pct: int | None = None,
        fail_attempts: int = 0,
    ) -> None:
        self.pty = pty
        self.calibration = CompassCalibration(compasses, timing)
        self.fail_pct = fail_pct
        self.fail_attempts = fail_attempts
        self.silent = False
        self.actions: list[MagCalAction] = []
        self._decoder = FrameDecoder(FROM_HOST)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._t0 = time.monotonic()

    def __enter__(self) -> ScriptedDevice:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(5)

    def _run(self) -> None:
        next_frame = 0.0
        while not self._stop.is_set():
            t = time.monotonic() - self._t0
            if t >= next_frame:
                self.pty.write(nav_bytes())  # 20 Hz keeps ATTITUDE flowing
                next_frame = t + 0.05
            for frame in self._decoder.feed(self.pty.read_available()):
                if isinstance(frame, MagCalCommand):
                    self._handle(MagCalAction(frame.action), t)
            time.sleep(0.005)

    def _handle(self, action: MagCalAction, t: float) -> None:
        self.actions.append(action)
        if action == MagCalAction.START:
            starts = self.actions.count(MagCalAction.START)
            self.calibration.fail_at_pct = self.fail_pct if starts <= self.fail_attempts else None
        if action == MagCalAction.QUERY and self.silent:
            return
        reply = self.calibration.handle(action, t)
        if reply is not None:
            self.pty.write(encode_magcal_status(reply))

    def count(self, action: MagCalAction) -> int:
        return self.actions.count(action)

    def wait(self, condition: Callable[[], bool], what: str, timeout: float = 10.0) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise AssertionError(f"the device never saw {what}: {self.actions}")
            time.sleep(0.02)


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def bridge(start_daemon: Callable[..., Daemon], pty: PtyDevice, *ports: int, config=None):
    args = ["run", "--serial", pty.path]
    for port in ports:
        args += ["--out", f"udp:127.0.0.1:{port}"]
    if config is not None:
        args += ["--config", str(config)]
    return start_daemon(*args)


def qgc() -> tuple[Any, int]:
    """A ground station with QGroundControl's ids (255/190)."""
    conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255, source_component=190)
    return conn, conn.port.getsockname()[1]


@pytest.fixture
def station() -> Iterator[tuple[Any, int]]:
    conn, port = qgc()
    yield conn, port
    conn.close()


def quick_polls(directory: Path) -> Path:
    """A configuration polling at 20 Hz: a check that the polls stopped needs a shorter look."""
    return write_config(directory, "[magcal]\npoll_rate = 20.0\n")


def port_open(conn: Any) -> None:
    # SerialPort drops writes until the port is open; an ATTITUDE proves it is.
    wait_for(conn, "ATTITUDE", timeout=15)


def command(conn: Any, cmd: int, *params: float, target: tuple[int, int] = (1, 1)) -> int:
    p = [float(x) for x in params] + [0.0] * (7 - len(params))
    conn.mav.command_long_send(*target, cmd, 0, *p)
    return wait_for(conn, "COMMAND_ACK", condition=lambda m: m.command == cmd).result


def reports(conn: Any, count: int, timeout: float = 15.0) -> list[Any]:
    got = [wait_for(conn, "MAG_CAL_REPORT", timeout=timeout) for _ in range(count)]
    return sorted(got, key=lambda m: m.compass_id)


def text(conn: Any, fragment: str, timeout: float = 10.0) -> Any:
    return wait_for(conn, "STATUSTEXT", timeout, lambda m: fragment in m.text)


# -- MAVProxy -------------------------------------------------------------------------------


def test_mavproxy_magcal_start_succeeds_and_the_device_saves_once(
    start_daemon, device, gcs, tmp_path
):
    probe, probe_port = gcs
    mpx_port = free_udp_port()
    with ScriptedDevice(device, compasses=3) as dev:
        bridge(start_daemon, device, mpx_port, probe_port)
        port_open(probe)
        mpx = pexpect.spawn(
            str(MAVPROXY),
            [
                f"--master=udpin:127.0.0.1:{mpx_port}",
                "--nodtr",
                "--no-state",
                "--default-modules=calibration",
            ],
            cwd=str(tmp_path),
            encoding="utf-8",
            timeout=20,
            env={**os.environ, "MAVLINK20": "1"},
        )
        try:
            mpx.expect("Detected vehicle 1:1")
            mpx.sendline("magcal start")
            mpx.expect("Got COMMAND_ACK: DO_START_MAG_CAL: ACCEPTED")
            results: dict[int, str] = {}
            accepts = 0
            # MAVProxy answers every report with an ACCEPT; the lines may interleave.
            while len(results) < 3 or accepts < 3:
                i = mpx.expect(
                    [
                        r"Calibration of compass (\d) (SUCCESS|FAILED)",
                        r"Got COMMAND_ACK: DO_ACCEPT_MAG_CAL: (\w+)",
                    ]
                )
                if i == 0:
                    results[int(mpx.match.group(1))] = mpx.match.group(2)
                else:
                    assert mpx.match.group(1) == "ACCEPTED"  # already saved: no error shown
                    accepts += 1
        finally:
            mpx.terminate(force=True)
        assert results == {0: "SUCCESS", 1: "SUCCESS", 2: "SUCCESS"}
        dev.wait(lambda: MagCalAction.ACCEPT in dev.actions, "0x03")
        drain(probe, 0.5)  # a 0x03 that an ACCEPT would wrongly cause reaches the pty too
    assert device.received.count(ACCEPT_FRAME) == 1  # autosave's, and none for the 3 ACCEPTs
    assert dev.actions[0] == MagCalAction.START
    assert dev.actions.index(MagCalAction.ACCEPT) > dev.actions.index(MagCalAction.QUERY)


# -- QGroundControl ----------------------------------------------------------------------------


def test_qgroundcontrol_sequence(start_daemon, device, station):
    conn, port = station
    with ScriptedDevice(device, compasses=3) as dev:
        bridge(start_daemon, device, port)
        port_open(conn)
        assert command(conn, CANCEL) == ACCEPTED  # QGC's probe before it starts
        dev.wait(lambda: dev.count(MagCalAction.CANCEL) == 1, "the probe's 0x02")
        # QGC: its compass mask, no retry, autosave, no delay, no autoreboot; component 1.
        assert command(conn, START, 0b111, 0, 1, 0, 0) == ACCEPTED
        progress = wait_for(conn, "MAG_CAL_PROGRESS")
        assert progress.cal_mask == 0b111
        got = reports(conn, 3)
        assert [(r.compass_id, r.cal_status, r.autosaved) for r in got] == [
            (0, MAG_CAL_SUCCESS, 1),
            (1, MAG_CAL_SUCCESS, 1),
            (2, MAG_CAL_SUCCESS, 1),
        ]
        text(conn, "saved")
        # The reports go out before the 0x03 is written: wait for the device to get it.
        dev.wait(lambda: MagCalAction.ACCEPT in dev.actions, "0x03")
    assert dev.actions[:2] == [MagCalAction.CANCEL, MagCalAction.START]
    assert dev.count(MagCalAction.QUERY) >= 2
    assert dev.count(MagCalAction.ACCEPT) == 1  # the bridge saved by itself: QGC never accepts
    assert dev.actions.index(MagCalAction.ACCEPT) > dev.actions.index(MagCalAction.QUERY)


# -- the calibration's other ends -------------------------------------------------------------


def test_cancel_mid_way_sends_0x02_and_stops_the_polls(start_daemon, device, station, tmp_path):
    conn, port = station
    with ScriptedDevice(device, timing=SLOW) as dev:
        bridge(start_daemon, device, port, config=quick_polls(tmp_path))
        port_open(conn)
        assert command(conn, START, 0, 0, 1) == ACCEPTED
        wait_for(conn, "MAG_CAL_PROGRESS", condition=lambda m: m.completion_pct > 0)
        assert command(conn, CANCEL) == ACCEPTED
        text(conn, "cancelled")
        dev.wait(lambda: MagCalAction.CANCEL in dev.actions, "0x02")
        at_cancel = len(dev.actions)
        later = drain(conn, 0.5)  # 10 poll periods
    assert dev.actions[at_cancel - 1] == MagCalAction.CANCEL
    assert dev.actions[at_cancel:] == []
    assert not [m for m in later if m.get_type() in ("MAG_CAL_PROGRESS", "MAG_CAL_REPORT")]
    assert MagCalAction.ACCEPT not in dev.actions


def test_failure_without_retry_reports_failed(start_daemon, device, station, tmp_path):
    conn, port = station
    with ScriptedDevice(device, fail_pct=30, fail_attempts=1) as dev:
        bridge(start_daemon, device, port, config=quick_polls(tmp_path))
        port_open(conn)
        assert command(conn, START, 0, 0, 1) == ACCEPTED
        (report,) = reports(conn, 1)
        assert (report.cal_status, report.autosaved) == (MAG_CAL_FAILED, 0)
        text(conn, "Compass 0 calibration failed")
        at_report = len(dev.actions)
        drain(conn, 0.5)  # 10 poll periods
    assert dev.count(MagCalAction.START) == 1
    assert MagCalAction.ACCEPT not in dev.actions
    assert MagCalAction.QUERY not in dev.actions[at_report:]  # polls stopped


def test_the_journal_says_failed_before_the_ground_station_hears_it(start_daemon, device, station):
    conn, port = station
    with ScriptedDevice(device, fail_pct=30, fail_attempts=1):
        d = bridge(start_daemon, device, port)
        port_open(conn)
        assert command(conn, START, 0, 0, 1) == ACCEPTED
        (report,) = reports(conn, 1)
        assert report.cal_status == MAG_CAL_FAILED
        # Logged on the event, not on the next look at the state a second later.
        assert "WARNING navbridge: compass calibration: failed" in d.log


def test_failure_with_retry_starts_again_and_then_succeeds(start_daemon, device, station):
    conn, port = station
    with ScriptedDevice(device, fail_pct=30, fail_attempts=1) as dev:
        bridge(start_daemon, device, port)
        port_open(conn)
        assert command(conn, START, 0, 1, 1) == ACCEPTED
        text(conn, "retrying")
        (report,) = reports(conn, 1)  # no FAILED report for the failed attempt
        assert (report.cal_status, report.autosaved) == (MAG_CAL_SUCCESS, 1)
        dev.wait(lambda: MagCalAction.ACCEPT in dev.actions, "0x03")
    starts = [i for i, a in enumerate(dev.actions) if a == MagCalAction.START]
    assert len(starts) == 2
    assert MagCalAction.QUERY in dev.actions[starts[0] : starts[1]]
    assert dev.count(MagCalAction.ACCEPT) == 1
    assert dev.actions.index(MagCalAction.ACCEPT) > starts[1]


def test_a_silent_device_ends_the_calibration_as_failed(start_daemon, device, station, tmp_path):
    conn, port = station
    config = write_config(tmp_path, "[magcal]\ntimeout = 1.0\n")
    with ScriptedDevice(device, timing=SLOW) as dev:
        bridge(start_daemon, device, port, config=config)
        port_open(conn)
        assert command(conn, START, 0, 0, 1) == ACCEPTED
        wait_for(conn, "MAG_CAL_PROGRESS")
        dev.silent = True
        (report,) = reports(conn, 1)
        assert report.cal_status == MAG_CAL_FAILED
        silent = text(conn, "silent")
        assert silent.severity == 3  # MAV_SEVERITY_ERROR
        dev.wait(lambda: MagCalAction.CANCEL in dev.actions, "0x02 after the timeout")
    assert MagCalAction.ACCEPT not in dev.actions


def test_commands_for_another_system_or_component_are_ignored(start_daemon, device, station):
    conn, port = station
    with ScriptedDevice(device) as dev:
        bridge(start_daemon, device, port)
        port_open(conn)
        for target in ((7, 1), (7, 0), (1, 99)):
            for cmd in (CANCEL, START, ACCEPT):
                conn.mav.command_long_send(*target, cmd, 0, 0, 0, 1, 0, 0, 0, 0)
                conn.mav.command_int_send(*target, 0, cmd, 0, 0, 0, 0, 1, 0, 0, 0, 0)
        # Then one that is ours: its ACK comes after every earlier command was handled.
        conn.mav.command_long_send(1, 1, 31000, 0, 0, 0, 0, 0, 0, 0, 0)
        acks = []
        while not acks or acks[-1].command != 31000:
            acks.append(wait_for(conn, "COMMAND_ACK"))
        drain(conn, 0.5)
    assert [a.command for a in acks] == [31000]
    assert dev.actions == []
    assert device.received == b""


# -- navbridge magcal ---------------------------------------------------------------------------


def navbridge_magcal(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*NAVBRIDGE, "magcal", *args],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPO,
    )


def simulated_bridge(start_daemon: Callable[..., Daemon], *extra: str) -> int:
    """``navbridge run --simulate`` sending to a free port, once its port is open."""
    port = free_udp_port()
    probe = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=254)
    try:
        start_daemon("run", "--simulate", "--out", f"udp:127.0.0.1:{port}", *extra)
        port_open(probe)
    finally:
        probe.close()
    return port


def test_navbridge_magcal_start_against_the_simulator(start_daemon):
    port = simulated_bridge(start_daemon, "--sim-cal-duration", "1.5")
    done = navbridge_magcal("start", "--connect", f"udpin:127.0.0.1:{port}", "--timeout", "30")
    assert done.returncode == 0, done.stdout + done.stderr
    out = done.stdout
    assert "start: ACCEPTED by system 1 component 1" in out
    for compass in range(3):  # the simulator is a NAV50
        assert f"compass {compass}:" in out and "running step" in out
        assert f"compass {compass}: success, saved" in out
    assert "calibration SUCCESS, saved" in out
    assert "\x1b[" not in out  # plain lines without a terminal
    assert done.stderr == ""


def test_navbridge_magcal_start_against_a_failing_simulator(start_daemon):
    port = simulated_bridge(
        start_daemon, "--sim-cal-duration", "1.5", "--sim-fault", "magcal-fail=50"
    )
    done = navbridge_magcal("start", "--connect", f"udpin:127.0.0.1:{port}", "--timeout", "30")
    assert done.returncode == 1, done.stdout + done.stderr
    assert "compass 0: failed" in done.stdout
    assert "calibration FAILED" in done.stdout
    assert "Traceback" not in done.stderr


def test_navbridge_magcal_ctrl_c_cancels(start_daemon, device):
    port = free_udp_port()
    with ScriptedDevice(device, timing=SLOW) as dev:
        probe = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=254)
        try:
            bridge(start_daemon, device, port)
            port_open(probe)
        finally:
            probe.close()
        tool = subprocess.Popen(
            [*NAVBRIDGE, "magcal", "start", "--connect", f"udpin:127.0.0.1:{port}"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=REPO,
        )
        try:
            seen = ""
            deadline = time.monotonic() + 20
            while "running step one" not in seen:
                assert time.monotonic() < deadline, seen
                ready, _, _ = select.select([tool.stdout], [], [], 0.5)
                if ready:
                    seen += tool.stdout.readline()
            tool.send_signal(signal.SIGINT)
            out, err = tool.communicate(timeout=20)
        finally:
            if tool.poll() is None:
                tool.kill()
        dev.wait(lambda: MagCalAction.CANCEL in dev.actions, "0x02 from the tool's CANCEL")
    assert tool.returncode == 130, seen + out + err
    assert "cancel: ACCEPTED" in out
    assert "Traceback" not in err


def test_navbridge_magcal_without_a_daemon_is_one_line():
    port = free_udp_port()
    done = navbridge_magcal("cancel", "--connect", f"udpin:127.0.0.1:{port}")
    assert done.returncode == 69
    assert done.stderr.count("\n") == 1 and "no HEARTBEAT" in done.stderr
    assert done.stdout == ""


def test_navbridge_magcal_reaches_a_udpin_endpoint_with_udpout(start_daemon, device):
    port = free_udp_port()
    with ScriptedDevice(device) as dev:
        start_daemon("run", "--serial", device.path, "--out", f"udpin:127.0.0.1:{port}")
        # The daemon answers only once the tool's HEARTBEAT has made it a peer.
        done = navbridge_magcal("cancel", "--connect", f"udpout:127.0.0.1:{port}")
        assert done.returncode == 0, done.stdout + done.stderr
        assert done.stdout == "cancel: ACCEPTED\n"
        dev.wait(lambda: MagCalAction.CANCEL in dev.actions, "0x02")
