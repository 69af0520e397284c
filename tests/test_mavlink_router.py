"""navbridge behind the real mavlink-router, configured as docs/ground-stations.md says.

The router is not a Python package and CI cannot fetch it, so the tests that run it need its
binary: NAVBRIDGE_MAVLINK_ROUTER=/path/to/mavlink-routerd (or a mavlink-routerd on the PATH);
without one they skip. docs/ground-stations.md says how to build it. The README's table is
checked against the same documented configurations without the router.

Each router test takes the documented pair of blocks (the router's ini, navbridge's toml) as
written, with a free port for 14560, and puts a pymavlink ground station on a second router
endpoint.
"""

from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import time
import tomllib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from helpers import REPO, drain, ground_station, nav_bytes, until_flowing, wait_for
from pymavlink import mavutil

from navbridge.mavlink.dialect import mavlink

GUIDE = REPO / "docs" / "ground-stations.md"
README = REPO / "README.md"
DOC_PORT = "14560"


def documented_pairs() -> dict[str, tuple[str, str]]:
    """The mavlink-router section's configurations: mode -> (router ini, navbridge endpoint)."""
    section = GUIDE.read_text().split("## mavlink-router\n", 1)[1].split("\n## ", 1)[0]
    pairs = {}
    for ini, toml in re.findall(r"```ini\n(.*?)```\s*```toml\n(.*?)```", section, re.DOTALL):
        mode = re.search(r"^Mode = (\w+)$", ini, re.MULTILINE).group(1)
        pairs[mode] = (ini, tomllib.loads(toml)["mavlink"]["endpoints"][0])
    return pairs


def test_the_readme_table_names_each_router_mode_as_the_router_does():
    rows = [r for r in README.read_text().splitlines() if r.startswith("| mavlink-router")]
    assert len(rows) == 2
    pairs = documented_pairs()
    assert set(pairs) == {"Server", "Normal"}
    for row in rows:
        label, endpoint, router = (cell.strip() for cell in row.split("|")[1:4])
        mode = re.search(r"Mode = (\w+)", router).group(1)
        assert f"{mode} mode" in label, row  # the row's name is the Mode it tells to set
        assert not re.search(r"\] *\w+ *=", router), row  # the router refuses keys on that line
        kind = endpoint.strip("`").split(":")[0]
        assert kind == pairs[mode][1].split(":")[0], row  # as in docs/ground-stations.md


def router_binary() -> str | None:
    return os.environ.get("NAVBRIDGE_MAVLINK_ROUTER") or shutil.which("mavlink-routerd")


needs_router = pytest.mark.skipif(
    router_binary() is None,
    reason="no mavlink-router: NAVBRIDGE_MAVLINK_ROUTER=/path/to/mavlink-routerd",
)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def router(tmp_path: Path) -> Iterator[Callable[[str], Path]]:
    """Start the real router with a configuration; its log is returned, and it is stopped."""
    started: list[subprocess.Popen[bytes]] = []

    def start(conf: str) -> Path:
        path = tmp_path / f"router{len(started)}.conf"
        # TCP off (its default port 5760 may be taken); statistics every second, to the log.
        path.write_text(f"[General]\nTcpServerPort = 0\nReportStats = true\n\n{conf}")
        (tmp_path / "router.d").mkdir(exist_ok=True)
        log = tmp_path / f"router{len(started)}.log"
        with open(log, "wb") as out:
            proc = subprocess.Popen(
                [router_binary(), "-c", str(path), "-d", str(tmp_path / "router.d")],
                stdout=out,
                stderr=subprocess.STDOUT,
            )
        started.append(proc)
        want = conf.count("[UdpLink")
        deadline = time.monotonic() + 10
        while log.read_text(errors="replace").count("Opened UDP") < want:
            assert proc.poll() is None, f"the router stopped: {log.read_text(errors='replace')}"
            assert time.monotonic() < deadline, log.read_text(errors="replace")
            time.sleep(0.05)
        return log

    yield start
    for proc in started:
        proc.terminate()
        proc.wait(10)


def documented(mode: str, port: int) -> tuple[str, str]:
    """The documented ini and navbridge endpoint for ``mode``, on ``port`` and the loopback."""
    ini, endpoint = documented_pairs()[mode]
    return ini.replace(DOC_PORT, str(port)), endpoint.replace(DOC_PORT, str(port)).replace(
        "0.0.0.0", "127.0.0.1"
    )


def answers_through_the_router(gcs: Any) -> None:
    """What a ground station does on connecting: the stream, a command, the parameters."""
    att = wait_for(gcs, "ATTITUDE")
    assert (att.get_srcSystem(), att.get_srcComponent()) == (1, 1)
    gcs.mav.command_long_send(
        1, 1, 512, 0, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0
    )
    ack = wait_for(gcs, "COMMAND_ACK", condition=lambda m: m.command == 512)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    wait_for(gcs, "AUTOPILOT_VERSION")
    gcs.mav.param_request_list_send(1, 1)
    first = wait_for(gcs, "PARAM_VALUE")
    names = {first.param_id}
    while len(names) < first.param_count:
        names.add(wait_for(gcs, "PARAM_VALUE").param_id)


@needs_router
def test_recommended_router_listens_and_navbridge_sends(router, start_daemon):
    port = free_udp_port()
    ini, endpoint = documented("Server", port)
    assert endpoint.startswith("udp:")
    gcs, gcs_port = ground_station()
    try:
        router(f"{ini}\n[UdpLink gcs]\nMode = Normal\nAddress = 127.0.0.1\nPort = {gcs_port}\n")
        start_daemon("run", "--simulate", "--out", endpoint)
        answers_through_the_router(gcs)  # the ground station has sent nothing before this
    finally:
        gcs.close()


@needs_router
def test_router_sending_reaches_navbridge_once_a_ground_station_speaks(router, start_daemon):
    port = free_udp_port()
    ini, endpoint = documented("Normal", port)
    assert endpoint.startswith("udpin:")
    listener, listener_port = ground_station()  # the router sends to it (Normal mode)
    speaker_port = free_udp_port()  # the router listens for it (Server mode)
    speaker = mavutil.mavlink_connection(f"udpout:127.0.0.1:{speaker_port}", source_system=254)
    try:
        router(
            f"{ini}\n[UdpLink listener]\nMode = Normal\nAddress = 127.0.0.1\n"
            f"Port = {listener_port}\n\n[UdpLink speaker]\nMode = Server\n"
            f"Address = 127.0.0.1\nPort = {speaker_port}\n"
        )
        start_daemon("run", "--simulate", "--out", endpoint)
        # As documented: the router starts nothing of its own, so navbridge has no peer and a
        # ground station that only listens gets nothing...
        assert drain(listener, 3.0) == []
        # ...until something on another router endpoint sends into the router.
        speaker.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        wait_for(listener, "ATTITUDE")
        answers_through_the_router(speaker)
    finally:
        listener.close()
        speaker.close()


@needs_router
def test_batched_datagrams_pass_the_router_whole(router, start_daemon, device):
    """Frames that arrive together leave as datagrams of up to 1024 bytes; the router reads
    1120 bytes of a datagram and silently cuts the rest, so every ATTITUDE must come through."""
    port = free_udp_port()
    ini, endpoint = documented("Server", port)
    gcs, gcs_port = ground_station()
    # The router sends each packet as a datagram of its own: room for a burst of them.
    gcs.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 * 1024 * 1024)
    try:
        log = router(
            f"{ini}\n[UdpLink gcs]\nMode = Normal\nAddress = 127.0.0.1\nPort = {gcs_port}\n"
        )
        start_daemon("run", "--serial", device.path, "--out", endpoint)
        until_flowing(gcs, device)
        drain(gcs, 0.5)
        bursts, per_burst = 10, 12
        for n in range(bursts):
            # Frames that arrive together: their messages fill datagrams up to the limit.
            device.write(
                b"".join(nav_bytes(roll=0.01 * (n * per_burst + i)) for i in range(per_burst))
            )
            time.sleep(0.2)
        got = [m for m in drain(gcs, 2.0) if m.get_type() == "ATTITUDE"]
        stats = log.read_text(errors="replace")
    finally:
        gcs.close()
    assert len(got) == bursts * per_burst
    assert gcs.mav.total_receive_errors == 0
    crc_errors = re.findall(r"CRC error: (\d+)", stats)  # the router's statistics
    assert crc_errors and set(crc_errors) == {"0"}
