"""Record, replay and tlog round trips with the real daemon, a real pty and pymavlink.

The live run records what it reads (``--record``) and logs what it sends (``--tlog``); a replay of
the capture must send the same ATTITUDE and GLOBAL_POSITION_INT messages, with the same values,
in the same order, at the recorded times, and pymavlink's own tlog reader must read the logs.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from helpers import (
    REPO,
    Daemon,
    PtyDevice,
    drain,
    ground_station,
    nav_bytes,
    read_tlog,
    until_flowing,
    write_config,
)

os.environ.setdefault("MAVLINK20", "1")

from navbridge.capture.navcap import HEADER_SIZE, parse

DATA = Path(__file__).resolve().parent / "data"
COMPARED = ("ATTITUDE", "GLOBAL_POSITION_INT")


def values(msg: Any) -> tuple:
    if msg.get_type() == "ATTITUDE":
        return ("ATTITUDE", msg.roll, msg.pitch, msg.yaw, msg.rollspeed, msg.yawspeed)
    return ("GLOBAL_POSITION_INT", msg.lat, msg.lon, msg.alt, msg.vx, msg.vy, msg.vz, msg.hdg)


def compared(messages: list[Any]) -> list[tuple]:
    return [values(m) for m in messages if m.get_type() in COMPARED]


def wait_exit(daemon: Any, timeout: float = 60.0) -> int:
    return daemon.proc.wait(timeout)


@pytest.fixture(scope="module")
def live_run(tmp_path_factory) -> Iterator[dict[str, Any]]:
    """A live run fed 40 distinct frames at 20 Hz, recorded and logged. Made once for the
    module: the tests only read its files and what the ground station got."""
    tmp = tmp_path_factory.mktemp("live")
    device = PtyDevice(tmp / "nav0")
    conn, port = ground_station()
    capture, tlog = tmp / "live.navcap", tmp / "live.tlog"
    daemon = Daemon(
        ["run", "--serial", device.path, "--out", f"udp:127.0.0.1:{port}",
         "--record", str(capture), "--tlog", str(tlog)],
        tmp / "daemon.log",
    )  # fmt: skip
    try:
        until_flowing(conn, device)
        for i in range(40):
            device.write(nav_bytes(counter=100 + i, roll=0.01 * i, lat=47.39 + 1e-5 * i, gps_ss=i))
            time.sleep(0.05)
        received = drain(conn, 1.0)
        assert daemon.stop() == 0, daemon.log
        yield {"capture": capture, "tlog": tlog, "received": received, "log": daemon.log}
    finally:
        daemon.stop()
        conn.close()
        device.close()


def test_the_tlog_is_what_the_ground_station_received(live_run) -> None:
    logged = read_tlog(live_run["tlog"])
    sent = compared(logged)
    assert len(sent) >= 80 + 2  # the 40 distinct frames and the ones that started the flow
    # The ground station's socket was there before the daemon started: it got every message.
    got = compared(live_run["received"])
    assert got == sent[len(sent) - len(got) :]
    times = [m._timestamp for m in logged]
    assert times == sorted(times)
    # Stamped with the host's UNIX time while the run went on.
    assert time.time() - 120 < times[0] <= times[-1] <= time.time()


def test_a_replay_sends_what_the_live_run_sent(live_run, start_daemon, gcs) -> None:
    conn, port = gcs
    replay = start_daemon(
        "run", "--replay", str(live_run["capture"]), "--out", f"udp:127.0.0.1:{port}"
    )
    received = []
    deadline = time.monotonic() + 60
    while replay.proc.poll() is None and time.monotonic() < deadline:
        received += drain(conn, 0.5)
    received += drain(conn, 0.5)
    assert wait_exit(replay) == 0, replay.log
    assert "replay finished" in replay.log
    live = compared(read_tlog(live_run["tlog"]))
    assert compared(received) == live
    distinct = [v for v in live if v[0] == "ATTITUDE"][-40:]
    assert [round(v[1], 4) for v in distinct] == [round(0.01 * i, 4) for i in range(40)]


def test_a_max_speed_replay_keeps_the_recorded_times(live_run, start_daemon, tmp_path) -> None:
    tlog = tmp_path / "replay.tlog"
    replay = start_daemon(
        "run", "--replay", str(live_run["capture"]), "--max-speed", "--out", "udp:127.0.0.1:9",
        "--tlog", str(tlog),
    )  # fmt: skip
    assert wait_exit(replay) == 0, replay.log
    live, again = read_tlog(live_run["tlog"]), read_tlog(tlog)
    assert compared(again) == compared(live)
    # Each ATTITUDE carries the arrival time of the chunk that completed its frame.
    capture = parse(live_run["capture"].read_bytes())
    arrivals = {capture.unix_time(t) for t, _ in capture.chunks}
    stamps = [m._timestamp for m in again if m.get_type() == "ATTITUDE"]
    assert all(min(abs(s - a) for a in arrivals) < 2e-6 for s in stamps)
    # ... and time_boot_ms counts from the start of the recording, as it did live.
    boot = [m.time_boot_ms for m in again if m.get_type() == "ATTITUDE"]
    assert boot == sorted(boot) and boot[-1] < 1000 * (capture.duration + 1)


def test_a_raw_dump_replays_at_the_baud_rate(start_daemon, tmp_path) -> None:
    tlog = tmp_path / "raw.tlog"
    replay = start_daemon(
        "run", "--replay", str(DATA / "clean-122.bin"), "--max-speed",
        "--out", "udp:127.0.0.1:9", "--tlog", str(tlog),
    )  # fmt: skip
    assert wait_exit(replay) == 0, replay.log
    attitude = [m for m in read_tlog(tlog) if m.get_type() == "ATTITUDE"]
    golden = (DATA / "clean-122.jsonl").read_text().splitlines()[:-1]
    assert len(attitude) == len(golden) == 31  # every frame of the capture
    # 122-byte frames at 115200 baud, 10 bits a byte: one every 10.6 ms on the wire.
    span = attitude[-1]._timestamp - attitude[0]._timestamp
    assert span == pytest.approx(30 * 122 * 10 / 115200, abs=0.01)


def test_navbridge_record_captures_a_port_with_rotation(device, tmp_path) -> None:
    out = tmp_path / "rec.navcap"
    proc = subprocess.Popen(
        [sys.executable, "-m", "navbridge", "record", "--serial", device.path,
         "-o", str(out), "--max-size", "2k"],
        cwd=REPO, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    frames = [nav_bytes(counter=i, roll=0.001 * i) for i in range(60)]
    marker = nav_bytes(counter=9999)
    try:
        # Bytes written before the port is open are flushed by the open, as on a real UART:
        # write a marker until the recorder has some, then the frames that must all be there.
        deadline = time.monotonic() + 20
        while sum(f.stat().st_size for f in tmp_path.glob("rec*.navcap")) <= HEADER_SIZE:
            assert time.monotonic() < deadline, "the recorder never read the port"
            device.write(marker)
            time.sleep(0.05)
        for frame in frames:
            device.write(frame)
            time.sleep(0.01)
        time.sleep(0.5)
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    files = sorted(tmp_path.glob("rec*.navcap"), key=lambda p: p.stat().st_mtime_ns)
    assert len(files) > 1 and f"to {out}" in err
    data = b"".join(c for f in files for _, c in parse(f.read_bytes()).chunks)
    lead, sep, rest = data.partition(b"".join(frames))
    assert sep and not rest and lead == marker * (len(lead) // len(marker))


def test_a_10_hz_capture_is_logged_at_10_hz_at_any_speed(start_daemon, tmp_path) -> None:
    # 40 s at 10 Hz as a recorder stamps it: the frames on whole seconds a millisecond late on
    # even seconds and early on odd ones. The bridge runs on the capture's clock, so the device's
    # rate is 10 Hz at 10x too (as "last 10 s: 100 frames" beside it says); a rate counted
    # between two moments read 9 or 11 Hz here.
    from navbridge.capture.navcap import pack_header, pack_records
    from navbridge.sim.device import SimulatedDevice

    device = SimulatedDevice(rate_hz=10)
    early_late = {0: 1000, 10: -1000}  # µs, by k % 20
    records = [
        pack_records(max(0, 100_000 * k + early_late.get(k % 20, 0)), device.advance(k / 10))
        for k in range(400)
    ]
    capture = tmp_path / "ten.navcap"
    capture.write_bytes(pack_header(1_600_000_000_000_000, 115200) + b"".join(records))
    config = write_config(tmp_path, "summary_interval = 1\n", "summary.toml")
    replay = start_daemon(
        "run", "--config", str(config), "--replay", str(capture), "--speed", "10",
        "--out", "udp:127.0.0.1:9",
    )  # fmt: skip
    assert wait_exit(replay) == 0, replay.log
    rates = [line.split("device connected, ")[1].split(",")[0] for line in
             replay.log.splitlines() if "device connected, " in line]  # fmt: skip
    assert len(rates) >= 2 and set(rates) == {"10 Hz"}, rates


@pytest.mark.parametrize(
    ("args", "status", "words"),
    [
        (["--replay", "nothing.navcap"], 66, "nothing.navcap: No such file"),
        (["--speed", "2"], 78, "--speed and --max-speed need --replay"),
        (["--replay", str(DATA / "clean-122.bin"), "--simulate"], 78, "drop --simulate"),
        (["--replay", str(DATA / "clean-122.bin"), "--speed", "0"], 78, "more than 0"),
        (["--simulate", "--record", "/nonexistent/dir/c.navcap"], 73, "No such file"),
    ],
)
def test_bad_run_tool_flags_are_one_line(tmp_path, args, status, words) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "navbridge", "run", "--out", "udp:127.0.0.1:9", *args],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    assert proc.returncode == status, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if not line.startswith("INFO")]
    assert len(errors) == 1 and words in errors[0], proc.stderr
    assert "Traceback" not in proc.stderr


# -- the replay link in-process: its clocks and its ticks, on a capture made here --------------


async def test_the_replay_link_runs_the_bridge_on_the_captures_time_line() -> None:
    from navbridge.capture.navcap import pack_header, pack_records
    from navbridge.capture.replay import Replay

    start_us = 1_500_000_000_000_000
    offsets = [0, 120_000, 130_000, 1_000_000]  # µs; a long quiet gap before the last chunk
    data = pack_header(start_us) + b"".join(
        pack_records(t, b"x%d" % i) for i, t in enumerate(offsets)
    )
    link = Replay(parse(data), "c.navcap", speed=None, tick_interval=0.05)
    seen: list[tuple[str, float, float]] = []
    link.on_data = lambda chunk: seen.append(("data", link.clock(), link.wall_clock()))
    link.on_tick = lambda: seen.append(("tick", link.clock(), link.wall_clock()))
    ended = []
    link.on_end = lambda: ended.append(link.connected)
    base = link.clock()
    await link.run()
    assert ended == [False] and link.bytes_read == 8
    chunks = [(round((m - base) * 1e6), w) for kind, m, w in seen if kind == "data"]
    assert chunks == [(t, (start_us + t) / 1e6) for t in offsets]
    ticks = [round((m - base) * 1e6) for kind, m, _ in seen if kind == "tick"]
    # Every 50 ms of capture time up to the last chunk, each before the chunks after it, and a
    # last one at the end.
    assert ticks[:-1] == list(range(0, 1_000_001, 50_000)) and ticks[-1] == 1_000_000
    order = [kind for kind, _, _ in seen]
    assert order[:4] == ["tick", "data", "tick", "tick"]
    assert link.write(b"\xeb\x90") is False and link.writes_dropped == 1


async def test_a_bridge_handed_a_replay_reads_it_and_runs_on_its_clocks() -> None:
    """The replay is the Bridge's byte source from construction, not a link swapped in after."""
    from navbridge.capture.navcap import pack_header, pack_records
    from navbridge.capture.replay import Replay
    from navbridge.config import Config
    from navbridge.daemon import Bridge

    start_us = 1_500_000_000_000_000
    offsets = [0, 200_000, 400_000]  # µs: 5 Hz, slower than every default rate
    data = pack_header(start_us) + b"".join(
        pack_records(t, nav_bytes(counter=i)) for i, t in enumerate(offsets)
    )
    replay = Replay(parse(data), "c.navcap", speed=None)
    bridge = Bridge(Config(), source=replay)
    assert bridge.serial is replay
    sent: list[tuple[str, float]] = []
    bridge.sinks.append(lambda _buf, name: sent.append((name, bridge.wall_clock())))
    await replay.run()
    assert bridge.core.decoder.stats.frames_decoded == 3
    times = [round(t * 1e6) for name, t in sent if name == "ATTITUDE"]
    assert times == [start_us + t for t in offsets]  # sent at the capture's times
