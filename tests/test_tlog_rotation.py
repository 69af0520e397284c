"""The tlog's rotation: ``--tlog-max-size`` through the real daemon on a pty, and the writer's.

A daemon logging with the smallest rotation size writes several numbered tlogs; each one reads
back alone through pymavlink (a file ends only between two records), and the parts in order hold
every message the ground station received. Like the capture's, the rotation never overwrites a
file: a name already taken is skipped.
"""

from __future__ import annotations

import os
import time

from helpers import drain, nav_bytes, read_tlog, tlog_parts, tlog_records, until_flowing

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

from navbridge.capture.tlog import TlogWriter

ROLLS = [round(0.01 * i, 4) for i in range(40)]


def test_the_daemon_rotates_the_tlog_between_messages(start_daemon, device, gcs, tmp_path) -> None:
    conn, port = gcs
    tlog = tmp_path / "flight.tlog"
    daemon = start_daemon(
        "run", "--serial", device.path, "--out", f"udp:127.0.0.1:{port}",
        "--tlog", str(tlog), "--tlog-max-size", "2k",
    )  # fmt: skip
    until_flowing(conn, device)
    for i in range(40):
        device.write(nav_bytes(counter=100 + i, roll=0.01 * i))
        time.sleep(0.05)
    received = drain(conn, 1.0)
    assert daemon.stop() == 0, daemon.log

    parts = tlog_parts(tlog)
    assert len(parts) >= 3, parts  # 40 frames' messages do not fit in 4k
    # One line in the log per file, as the capture's rotation says it.
    for part in parts:
        assert daemon.log.count(f"telemetry log to {part}\n") == 1, daemon.log
    logged = []
    for part in parts:
        assert 0 < part.stat().st_size <= 2048
        alone = read_tlog(part, strict=True)
        assert [m.get_msgbuf() for m in alone] == tlog_records(part)
        logged += alone
    # Together: every message sent, so every one the ground station received, in order.
    assert [round(m.roll, 4) for m in logged if m.get_type() == "ATTITUDE"][-40:] == ROLLS
    got = [(m.get_type(), m.get_msgbuf()) for m in received]
    sent = [(m.get_type(), m.get_msgbuf()) for m in logged]
    assert len(got) > 40 and got == sent[len(sent) - len(got) :]
    times = [m._timestamp for m in logged]
    assert times == sorted(times)


def test_the_writer_skips_a_numbered_file_that_exists(tmp_path) -> None:
    tlog = tmp_path / "t.tlog"
    taken = tmp_path / "t.1.tlog"
    taken.write_bytes(b"a previous run's log")
    mav = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    clock = iter(range(1_000_000, 2_000_000))
    writer = TlogWriter(tlog, 2048, wall_clock=lambda: float(next(clock)))
    packets = []
    for i in range(150):  # 48-byte records (no zero to trim): 42 to a file
        msg = mav.attitude_encode(i + 1, 0.01 * (i + 1), 0.1, 0.2, 0.3, 0.4, 0.5)
        packets.append(msg.pack(mav))
        writer(packets[-1], msg)
    writer.close()

    assert taken.read_bytes() == b"a previous run's log"
    # t.1.tlog was taken: the second file is t.2.tlog, and the numbering goes on from there.
    assert writer.files == [tlog] + [tmp_path / f"t.{n}.tlog" for n in (2, 3, 4)]
    assert writer.messages == 150
    # Each file as full as whole records make it (2016 of 2048 bytes), and each reads alone.
    assert {8 + len(p) for p in packets} == {48}
    assert [len(tlog_records(part)) for part in writer.files] == [42, 42, 42, 24]
    for part in writer.files:
        assert part.stat().st_size == 48 * len(tlog_records(part))
        alone = read_tlog(part, strict=True)
        assert [m.get_msgbuf() for m in alone] == tlog_records(part)
    together = [p for part in writer.files for p in tlog_records(part)]
    assert together == packets
    first = read_tlog(writer.files[1], strict=True)[0]
    assert first._timestamp == 1_000_000 + len(tlog_records(tlog))


def test_a_zero_size_never_rotates(tmp_path) -> None:
    mav = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    writer = TlogWriter(tmp_path / "t.tlog", 0)
    for i in range(100):
        msg = mav.attitude_encode(i, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        writer(msg.pack(mav), msg)
    writer.close()
    assert writer.files == [tmp_path / "t.tlog"]
    assert len(tlog_records(tmp_path / "t.tlog")) == 100
