"""The client libraries companion computers and ground stations are built on, against the real
daemon: MAVSDK (its native Python binding, no server process) and MAVProxy under pexpect.

The daemon runs with its built-in simulated device (a real pty, a 3D fix from the start). Every
wait is for a condition with a generous timeout; nothing asserts how long anything took.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import pexpect
import pytest
from helpers import free_udp_port, ground_station, wait_for

MAVPROXY = Path(sys.executable).with_name("mavproxy.py")


def simulated(start_daemon, *ports: int):
    args = ["run", "--simulate"]
    for port in ports:
        args += ["--out", f"udp:127.0.0.1:{port}"]
    return start_daemon(*args)


# -- MAVSDK ------------------------------------------------------------------------------------


def test_mavsdk_reports_home_and_health_all_ok(start_daemon):
    """The usual app start-up: wait for health_all_ok (gyro, accel and mag calibrated, local and
    global position, home), then read home. MAVSDK connects after home was set, so it has home
    only by asking for it (REQUEST_MESSAGE HOME_POSITION, every 2 s until it has it)."""
    try:
        import mavsdk
        from mavsdk.plugins.telemetry import Telemetry
    except Exception as exc:  # no wheel here (ImportError), or its native library did not load
        pytest.skip(f"MAVSDK cannot be imported on this platform: {exc!r}")

    probe, probe_port = ground_station()
    mavsdk_port = free_udp_port()
    sdk = mavsdk.Mavsdk(
        mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
    )
    try:
        simulated(start_daemon, probe_port, mavsdk_port)
        # A 3D fix has been through the bridge: home is set before MAVSDK listens.
        wait_for(probe, "GPS_RAW_INT", timeout=15, condition=lambda m: m.fix_type >= 3)
        assert sdk.add_any_connection(f"udpin://127.0.0.1:{mavsdk_port}") == (
            mavsdk.ConnectionResult.SUCCESS
        )
        system = sdk.first_autopilot(15.0)
        assert system is not None, "MAVSDK found no autopilot"
        telemetry = Telemetry(system)
        deadline = time.monotonic() + 20.0
        while not telemetry.health_all_ok():
            assert time.monotonic() < deadline, vars(telemetry.health())
            time.sleep(0.1)
        home = telemetry.home()
        announced = wait_for(probe, "HOME_POSITION")  # what the probe was sent unasked
        assert home.latitude_deg == pytest.approx(announced.latitude * 1e-7, abs=1e-7)
        assert home.longitude_deg == pytest.approx(announced.longitude * 1e-7, abs=1e-7)
        assert home.absolute_altitude_m == pytest.approx(announced.altitude * 1e-3, abs=1e-3)
    finally:
        sdk.destroy()
        probe.close()


# -- MAVProxy ----------------------------------------------------------------------------------


def test_mavproxy_gets_the_parameters_without_an_ftp_timeout_or_a_fence_breach(
    start_daemon, tmp_path
):
    """With its default modules MAVProxy first asks for the parameters by MAVFTP: a NAK makes it
    fall back to PARAM_REQUEST_LIST at once, where unanswered it retries for about 12 s. Its
    fence module says "fence breach" when SYS_STATUS's GEOFENCE health bit is clear."""
    port = free_udp_port()
    mpx = pexpect.spawn(
        str(MAVPROXY),
        [f"--master=udpin:127.0.0.1:{port}", "--nodtr", "--no-state", "--streamrate", "-1"],
        cwd=str(tmp_path),
        encoding="utf-8",
        timeout=30,
        env={**os.environ, "MAVLINK20": "1"},
    )
    try:
        mpx.expect("Waiting for heartbeat")
        simulated(start_daemon, port)
        mpx.expect("Detected vehicle 1:1")
        seen = mpx.before
        outcome = mpx.expect(
            [r"Received (\d+) parameters", "FTP: request timed out", "fence breach"]
        )
        seen += mpx.before + mpx.after
        assert outcome == 0, seen
        assert int(mpx.match.group(1)) > 0
        mpx.sendline("status")  # a round trip: whatever came meanwhile has been printed
        mpx.expect("Counters:")
        seen += mpx.before
    finally:
        mpx.terminate(force=True)
    assert "fence breach" not in seen
    assert "FTP" not in seen
