"""The Prometheus endpoint of the real daemon, scraped over real HTTP while frames flow.

Frames go into a real pty, MAVLink comes out to pymavlink on real UDP, and the scrape is parsed
with prometheus_client's own parser, as Prometheus would read it.
"""

from __future__ import annotations

import contextlib
import os
import socket
import time
from pathlib import Path

import pytest
from helpers import (
    MALFORMED,
    PARTIAL_HEAD,
    Streamer,
    assert_malformed_answered_400,
    closed_by_peer,
    free_tcp_port,
    http_get,
    logged_since,
    nav_bytes,
    open_at_once,
    read_answer,
    scrape,
    scrape_until,
    until_flowing,
    value,
    wait_for,
    wait_for_metrics,
    write_config,
)

from navbridge.adapters.metrics import BACKLOG, HEAD_TIMEOUT, IDLE_TIMEOUT, MAX_CONNECTIONS

# Generous: the machine running the suite may be busy on every core.
CLOSED_WITHIN = 4 * max(HEAD_TIMEOUT, IDLE_TIMEOUT)


@pytest.fixture
def bridge(start_daemon, device, gcs):
    conn, udp_port = gcs
    port = free_tcp_port()
    daemon = start_daemon(
        "run",
        "--serial",
        device.path,
        "--out",
        f"udp:127.0.0.1:{udp_port}",
        "--metrics",
        f"127.0.0.1:{port}",
    )
    wait_for_metrics(port, daemon)
    return daemon, port, conn


def test_counters_move_while_frames_flow(bridge, device):
    _daemon, port, conn = bridge
    before = scrape(port)
    assert value(before, "navbridge_device_silent") == 1.0  # nothing heard yet
    assert value(before, "navbridge_frames_decoded_total", frame="nav") == 0

    nav = "navbridge_frames_decoded_total"
    sent = "navbridge_mavlink_messages_sent_total"
    received = "navbridge_serial_bytes_received_total"
    until_flowing(conn, device)
    with Streamer(device, rate=50.0):
        wait_for(conn, "ATTITUDE")
        # Once the counters have moved, and again once they have moved on from there with the
        # device's rate measured: as fast as the daemon, rather than a fixed second each.
        first = scrape_until(
            port,
            lambda s: value(s, nav, frame="nav") > 0 and value(s, sent, type="ATTITUDE") > 0,
        )
        second = scrape_until(
            port,
            lambda s: (
                value(s, nav, frame="nav") > value(first, nav, frame="nav")
                and value(s, sent, type="ATTITUDE") > value(first, sent, type="ATTITUDE")
                and value(s, received) > value(first, received)
                and value(s, "navbridge_device_frame_rate_hz") > 0
            ),
        )

    assert 0 < value(first, nav, frame="nav") < value(second, nav, frame="nav")
    assert 0 < value(first, sent, type="ATTITUDE") < value(second, sent, type="ATTITUDE")
    assert value(second, sent, type="HEARTBEAT") >= 1
    assert value(first, received) < value(second, received)
    assert value(second, "navbridge_serial_connected") == 1.0
    assert value(second, "navbridge_device_silent") == 0.0
    assert value(second, "navbridge_device_last_frame_age_seconds") < 1.0
    assert value(second, "navbridge_device_frame_rate_hz") > 0
    assert value(second, "navbridge_gps_fix_type") == 3  # GPS_FIX_TYPE_3D_FIX
    assert value(second, "navbridge_gps_satellites") == 14
    assert value(second, "navbridge_magcal_state", navbridge_magcal_state="idle") == 1
    assert value(second, "navbridge_magcal_state", navbridge_magcal_state="running") == 0
    assert value(second, "navbridge_build_info", version=_version()) == 1
    assert value(second, "process_resident_memory_bytes") > 0

    # Once the frames stop, the age grows and the device goes silent.
    after = scrape_until(
        port,
        lambda s: (
            value(s, "navbridge_device_last_frame_age_seconds") > 1.0
            and value(s, "navbridge_device_silent") == 1.0
        ),
    )
    assert value(after, "navbridge_device_last_frame_age_seconds") > 1.0
    assert value(after, "navbridge_device_silent") == 1.0


def test_drops_by_reason_and_mavlink_in(bridge, device):
    _daemon, port, conn = bridge
    until_flowing(conn, device)
    frame = bytearray(nav_bytes())
    frame[-1] ^= 0xFF  # the checksum
    for _ in range(3):
        device.write(bytes(frame))
    device.write(nav_bytes())

    # An unsupported command, and a packet with a bad CRC, from the ground station.
    conn.mav.command_long_send(1, 1, 31999, 0, 0, 0, 0, 0, 0, 0, 0)
    wait_for(conn, "COMMAND_ACK")
    packet = bytearray(conn.mav.heartbeat_encode(6, 8, 0, 0, 0).pack(conn.mav))
    packet[-1] ^= 0xFF
    conn.write(bytes(packet))  # to every client heard: the daemon
    samples = scrape_until(
        port,
        lambda s: (
            value(s, "navbridge_frames_dropped_total", reason="checksum") >= 3
            and value(s, "navbridge_mavlink_bad_total") >= 1
        ),
    )
    dropped = value(samples, "navbridge_frames_dropped_total", reason="checksum")
    bad = value(samples, "navbridge_mavlink_bad_total")
    assert dropped == 3
    assert value(samples, "navbridge_frames_dropped_total", reason="length") == 0
    assert bad >= 1
    assert value(samples, "navbridge_mavlink_commands_total", result="unsupported") == 1
    assert value(samples, "navbridge_mavlink_messages_received_total") >= 1
    assert value(samples, "navbridge_serial_bytes_skipped_total") >= 3 * len(frame)


def test_the_longest_hold_of_the_event_loop_is_a_gauge(bridge, device):
    _daemon, port, conn = bridge
    until_flowing(conn, device)
    with Streamer(device, rate=50.0):
        wait_for(conn, "ATTITUDE")
        samples = scrape(port)
    lag = value(samples, "navbridge_loop_lag_seconds")
    worst = value(samples, "navbridge_loop_lag_max_seconds")
    # Passes of callbacks ran (frames were bridged), and the recent ones are among all since.
    assert 0.0 < lag <= worst


def test_the_loop_counts_its_wake_ups_about_one_a_frame(bridge, device):
    _daemon, port, conn = bridge
    until_flowing(conn, device)
    frame = nav_bytes(122)
    before = scrape(port)
    decoded = value(before, "navbridge_frames_decoded_total", frame="nav")
    sent = 100
    for _ in range(sent):  # each frame a write of its own, 20 ms apart: a wake-up each
        device.write(frame)
        time.sleep(0.02)
    after = scrape_until(
        port, lambda s: value(s, "navbridge_frames_decoded_total", frame="nav") >= decoded + sent
    )
    assert value(after, "navbridge_frames_decoded_total", frame="nav") >= decoded + sent
    woke = value(after, "navbridge_loop_wakeups_total") - value(
        before, "navbridge_loop_wakeups_total"
    )
    # About one a frame: fewer only where the daemon was kept from running for 20 ms and more
    # (frames that wait together are one read), on a busy machine; the scrapes, the timers and
    # the heartbeats add a few.
    assert sent / 4 <= woke <= 2 * sent + 50, woke


def test_other_paths_and_methods(bridge):
    _daemon, port, _conn = bridge
    assert http_get(port, "/nothing").status == 404
    head = http_get(port, "/metrics", method="HEAD")
    assert head.status == 200 and head.body == b""  # type: ignore[attr-defined]
    assert http_get(port, "/metrics", method="POST").status == 405
    assert b"/metrics" in http_get(port, "/").body  # type: ignore[attr-defined]


def test_metrics_port_in_use_is_a_one_line_config_error(start_daemon, gcs):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        daemon = start_daemon(
            "run", "--serial", "/nonexistent", "--out", "udp:127.0.0.1:9", "--metrics",
            f"127.0.0.1:{port}",
        )  # fmt: skip
        assert daemon.proc.wait(30) == 78
    last = daemon.log.strip().splitlines()[-1]
    assert last.startswith(f"navbridge: metrics.listen: 127.0.0.1:{port}: cannot open: ")
    assert "Traceback" not in daemon.log


def test_bad_metrics_flag_is_a_one_line_config_error(start_daemon):
    daemon = start_daemon("run", "--metrics", "9108")
    assert daemon.proc.wait(30) == 78
    assert daemon.log.strip() == (
        "navbridge: config error: command line: metrics.listen (--metrics): '9108' is not "
        "HOST:PORT (e.g. 127.0.0.1:9108)"
    )


def _version() -> str:
    from navbridge import __version__

    return __version__


def listening_tcp_sockets(pid: int) -> set[int]:
    """Inodes of the TCP sockets process ``pid`` listens on, from /proc."""
    listening = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(table) as f:
            for row in f.readlines()[1:]:
                fields = row.split()
                if fields[3] == "0A":  # TCP_LISTEN
                    listening.add(int(fields[9]))
    fds = Path(f"/proc/{pid}/fd")
    inodes = set()
    for fd in fds.iterdir():
        with contextlib.suppress(OSError):
            target = os.readlink(fd)
            if target.startswith("socket:["):
                inodes.add(int(target[8:-1]))
    return listening & inodes


def test_metrics_off_by_default(start_daemon, device, gcs):
    conn, udp_port = gcs
    daemon = start_daemon("run", "--serial", device.path, "--out", f"udp:127.0.0.1:{udp_port}")
    wait_for(conn, "HEARTBEAT")
    assert listening_tcp_sockets(daemon.proc.pid) == set()
    assert "metrics on" not in daemon.log


def test_listening_sockets_are_seen(bridge):
    # The check above can fail: with --metrics the same look finds the endpoint's socket.
    daemon, _port, _conn = bridge
    assert len(listening_tcp_sockets(daemon.proc.pid)) == 1


def test_scrape_cost_benchmark():
    """Prints what one scrape costs the event loop (collect and encode), in-process."""
    from prometheus_client.exposition import generate_latest

    from navbridge.adapters.metrics import registry_for
    from navbridge.config import Config
    from navbridge.daemon import Bridge

    bridge = Bridge(Config())
    bridge.on_serial_data(nav_bytes() * 50)
    registry = registry_for(bridge)
    rounds = 200
    start = time.perf_counter()
    for _ in range(rounds):
        body = generate_latest(registry)
    per_scrape = (time.perf_counter() - start) / rounds
    assert b'navbridge_frames_decoded_total{frame="nav"} 50.0' in body
    print(f"\none scrape: {per_scrape * 1e3:.2f} ms, {len(body)} bytes")


def test_mqtt_counters_with_a_real_broker(start_daemon, device, gcs, broker):
    conn, udp_port = gcs
    port = free_tcp_port()
    daemon = start_daemon(
        "run", "--serial", device.path, "--out", f"udp:127.0.0.1:{udp_port}",
        "--mqtt", broker.url, "--metrics", f"127.0.0.1:{port}",
    )  # fmt: skip
    wait_for_metrics(port, daemon)
    until_flowing(conn, device)
    with Streamer(device, rate=50.0):
        samples = scrape_until(
            port, lambda s: value(s, "navbridge_mqtt_published_total") >= 5, timeout=20
        )
        published = value(samples, "navbridge_mqtt_published_total")
    assert value(samples, "navbridge_mqtt_connected") == 1.0
    assert value(samples, "navbridge_mqtt_connects_total") == 1
    assert published >= 5
    assert value(samples, "navbridge_mqtt_dropped_total") == 0
    assert value(samples, "navbridge_mqtt_commands_refused_total") == 0


def test_mqtt_drops_while_the_broker_is_away(start_daemon, device, gcs, tmp_path):
    conn, udp_port = gcs
    port = free_tcp_port()
    config = write_config(
        tmp_path, f'[mqtt]\nurl = "mqtt://127.0.0.1:{free_tcp_port()}"\nqueue_size = 2\n'
    )
    daemon = start_daemon(
        "run", "--config", str(config), "--serial", device.path,
        "--out", f"udp:127.0.0.1:{udp_port}", "--metrics", f"127.0.0.1:{port}",
    )  # fmt: skip
    wait_for_metrics(port, daemon)
    until_flowing(conn, device)
    with Streamer(device, rate=50.0):
        samples = scrape_until(
            port, lambda s: value(s, "navbridge_mqtt_dropped_total") > 0, timeout=20
        )
        dropped = value(samples, "navbridge_mqtt_dropped_total")
    assert dropped > 0
    assert value(samples, "navbridge_mqtt_connected") == 0.0
    assert value(samples, "navbridge_mqtt_queued") == 2


# --- The endpoint as a face strangers can reach ---


@pytest.fixture
def endpoint(start_daemon):
    """A daemon on the simulator with its metrics on a free port, once it answers."""
    port = free_tcp_port()
    daemon = start_daemon(
        "run", "--simulate", "--out", "udp:127.0.0.1:9", "--metrics", f"127.0.0.1:{port}"
    )
    wait_for_metrics(port, daemon)
    return daemon, port


@pytest.mark.parametrize("kind", MALFORMED)
def test_a_malformed_request_is_answered_400_and_logs_nothing(endpoint, kind: str):
    daemon, port = endpoint
    logged = len(daemon.log.splitlines())
    # Alone, and after a scrape answered on the same connection.
    scrape_head = b"GET /metrics HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"
    assert_malformed_answered_400(port, MALFORMED[kind], scrape_head)
    assert http_get(port).status == 200
    new = logged_since(daemon, logged)
    assert new == [], "\n".join(new)


def test_connections_that_never_finish_asking_are_closed(endpoint):
    daemon, port = endpoint
    silent = socket.create_connection(("127.0.0.1", port))
    partial = socket.create_connection(("127.0.0.1", port))
    partial.sendall(PARTIAL_HEAD % port)
    blank = socket.create_connection(("127.0.0.1", port))
    blank.sendall(b"\r\n\r\n")  # empty lines before a request line: no head yet
    idle = socket.create_connection(("127.0.0.1", port), timeout=10)
    idle.sendall(b"GET /metrics HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
    assert read_answer(idle).startswith(b"HTTP/1.1 200")  # then nothing more: idle
    for name, sock in [("silent", silent), ("partial", partial), ("blank", blank), ("idle", idle)]:
        assert closed_by_peer(sock, CLOSED_WITHIN), f"{name}: still open after {CLOSED_WITHIN} s"
        sock.close()
    assert http_get(port).status == 200
    assert "Traceback" not in daemon.log


def test_a_flood_of_connections_is_held_to_the_cap(endpoint):
    daemon, port = endpoint
    fds = Path(f"/proc/{daemon.proc.pid}/fd")
    before = len(list(fds.iterdir()))
    logged = len(daemon.log.splitlines())
    socks = open_at_once(port, 10 * MAX_CONNECTIONS)  # every other one sends half a head
    try:
        deadline = time.monotonic() + 30
        while not any("closed at once" in line for line in daemon.log.splitlines()[logged:]):
            assert time.monotonic() < deadline, daemon.log
            time.sleep(0.2)
        # While the flood holds all its sockets, the daemon holds at most the cap's, and some
        # bursts of accepts in flight (a refused socket is accepted, handed to its protocol and
        # closed over three passes of the loop; more passes' worth on a machine busy on every
        # core). Without the cap it would hold all 160.
        held = len(list(fds.iterdir())) - before
        assert held <= MAX_CONNECTIONS + 5 * BACKLOG, held
    finally:
        for sock in socks:
            sock.close()
    deadline = time.monotonic() + CLOSED_WITHIN
    while True:
        with contextlib.suppress(OSError):
            if http_get(port).status == 200:
                break
        assert time.monotonic() < deadline, daemon.log
        time.sleep(0.2)
    new = daemon.log.splitlines()[logged:]
    assert len(new) <= 3, "\n".join(new)  # the first refusal, and a summary line or two
    assert "Traceback" not in daemon.log
