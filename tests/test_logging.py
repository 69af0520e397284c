"""What the real daemon logs for the journal: one line per event, the periodic summary, nothing
per frame."""

from __future__ import annotations

import re
import time

from helpers import Streamer, until_flowing, write_config


def log_lines(daemon, pattern: str, timeout: float = 10.0) -> list[str]:
    """The daemon's log lines once one matches ``pattern``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        lines = daemon.log.splitlines()
        if any(re.search(pattern, line) for line in lines):
            return lines
        time.sleep(0.1)
    raise AssertionError(f"no log line matching {pattern!r}; log:\n{daemon.log}")


def summarised_frames(lines: list[str]) -> int:
    """The frames the periodic summaries among ``lines`` count, all together."""
    return sum(
        int(m.group(1)) for line in lines if (m := re.search(r"; last [^:]*: (\d+) frames", line))
    )


def test_events_and_summary_not_frames(start_daemon, device, gcs, tmp_path):
    conn, port = gcs
    config = write_config(tmp_path, "summary_interval = 1.0\n")
    daemon = start_daemon(
        "run", "--config", str(config), "--serial", device.path, "--out", f"udp:127.0.0.1:{port}"
    )
    until_flowing(conn, device)
    with Streamer(device, rate=200.0):
        lines = log_lines(daemon, r"INFO navbridge: .*; last 1 s: [1-9]\d* frames, 0 dropped")
        # Until the summaries count 100 frames more than the first did (not a fixed time).
        first = summarised_frames(lines)
        deadline = time.monotonic() + 10
        while summarised_frames(daemon.log.splitlines()) < first + 100:
            assert time.monotonic() < deadline, daemon.log
            time.sleep(0.1)
    lines = log_lines(daemon, r"WARNING navbridge: device silent: no frame for 1 s")

    assert any(
        re.fullmatch(r"INFO navbridge: device streaming: (\d+ Hz, )?3D fix, 14 satellites", line)
        for line in lines
    ), lines
    summary = next(line for line in lines if "; last 1 s: " in line)
    assert summary.startswith("INFO navbridge: device connected, ")
    tail = r"mavlink out [1-9]\d*, in 0 \(bad 0, refused 0\); 1 client\(s\)$"
    assert re.search(tail, summary), summary
    # Well over 100 frames went through; the log has a handful of lines, not one per frame.
    assert len(daemon.log.splitlines()) < 30


def test_no_summary_when_interval_is_zero(start_daemon, device, gcs, tmp_path):
    conn, port = gcs
    config = write_config(tmp_path, "summary_interval = 0\n")
    daemon = start_daemon(
        "run", "--config", str(config), "--serial", device.path, "--out", f"udp:127.0.0.1:{port}"
    )
    until_flowing(conn, device)
    with Streamer(device, rate=50.0):
        log_lines(daemon, r"device streaming")
        time.sleep(2.5)
    assert "; last " not in daemon.log


def test_losing_the_fix_is_a_warning(start_daemon, device, gcs):
    conn, port = gcs
    daemon = start_daemon("run", "--serial", device.path, "--out", f"udp:127.0.0.1:{port}")
    until_flowing(conn, device)
    with Streamer(device, rate=50.0):
        log_lines(daemon, r"device streaming: .*3D fix")
    with Streamer(device, rate=50.0, gps_status=1, satellite_num=3):
        lines = log_lines(daemon, r"WARNING navbridge: GPS: no fix, 3 satellites")
    with Streamer(device, rate=50.0):
        lines = log_lines(daemon, r"INFO navbridge: GPS: 3D fix, 14 satellites")
    assert not any("device silent" in line for line in lines)  # the frames never stopped
