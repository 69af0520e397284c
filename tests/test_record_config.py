"""The configuration's [record] section, through the real daemon on a real pty and pymavlink.

A daemon configured with [record] capture and tlog (and no recording flag, as under systemd)
writes both: the capture decodes, through ``navbridge decode``, to the frames the device sent,
and pymavlink's own reader finds what the ground station was sent in the tlog, in numbered files
that each read alone once tlog_max_size rotates it. The flags override the section key by key;
a bad value or a file that cannot be created is one line.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
from helpers import (
    BASE_FRAME,
    REPO,
    drain,
    nav_bytes,
    navbridge,
    read_tlog,
    tlog_parts,
    tlog_records,
    until_flowing,
    write_config,
)

os.environ.setdefault("MAVLINK20", "1")

from navbridge.capture.navcap import HEADER_SIZE, parse
from navbridge.cli import build_parser
from navbridge.cli.run import _config_for_run
from navbridge.config import load_config
from navbridge.exits import EX_CANTCREAT, EX_CONFIG
from navbridge.sizes import MIN_BYTES

ROLLS = [round(0.01 * i, 4) for i in range(20)]


def daemon_config(tmp_path: Path, device: Any, port: int, record: str) -> Path:
    return write_config(
        tmp_path,
        f'[serial]\nport = "{device.path}"\n'
        f'[mavlink]\nendpoints = ["udp:127.0.0.1:{port}"]\n'
        f"[record]\n{record}",
    )


def stream(conn: Any, device: Any) -> list[Any]:
    """Flow, then 20 distinct frames (counter 100.., roll 0.00 .. 0.19): what was received."""
    until_flowing(conn, device)
    for i in range(20):
        device.write(nav_bytes(counter=100 + i, roll=0.01 * i))
        time.sleep(0.05)
    return drain(conn, 1.0)


def decoded(*files: Path) -> list[dict[str, Any]]:
    """``navbridge decode --format jsonl``'s NavFrame rows of the files, as one stream."""
    proc = navbridge("decode", *map(str, files), "--format", "jsonl", timeout=60)
    assert proc.returncode == 0, proc.stderr
    rows = [json.loads(line) for line in proc.stdout.splitlines()]
    return [r for r in rows if r["type"] == "NavFrame"]


def attitude_rolls(messages: list[Any]) -> list[float]:
    return [round(m.roll, 4) for m in messages if m.get_type() == "ATTITUDE"]


def test_a_configured_daemon_records_the_capture_and_the_tlog(
    start_daemon, device, gcs, tmp_path
) -> None:
    conn, port = gcs
    capture, tlog = tmp_path / "nav.navcap", tmp_path / "nav.tlog"
    config = daemon_config(tmp_path, device, port, f'capture = "{capture}"\ntlog = "{tlog}"\n')
    daemon = start_daemon("run", "--config", str(config))
    received = stream(conn, device)
    assert daemon.stop() == 0, daemon.log
    assert f"recording to {capture}" in daemon.log and f"telemetry log to {tlog}" in daemon.log

    # The capture: the frames that started the flow, then the 20 distinct ones, all decoded.
    frames = decoded(capture)
    assert [f["counter"] for f in frames[-20:]] == list(range(100, 120))
    assert [round(f["roll"], 4) for f in frames[-20:]] == ROLLS
    assert {f["counter"] for f in frames[:-20]} == {BASE_FRAME.counter}
    assert parse(capture.read_bytes()).timed

    # The tlog: every message sent, so every one the ground station received, in order.
    logged = read_tlog(tlog)
    assert attitude_rolls(logged)[-20:] == ROLLS
    got = [(m.get_type(), m.get_msgbuf()) for m in received]
    sent = [(m.get_type(), m.get_msgbuf()) for m in logged]
    assert len(got) > 20 and got == sent[len(sent) - len(got) :]


def test_the_flags_override_the_section_key_by_key(start_daemon, device, gcs, tmp_path) -> None:
    conn, port = gcs
    configured, flagged = tmp_path / "file.navcap", tmp_path / "flag.navcap"
    tlog = tmp_path / "file.tlog"
    config = daemon_config(
        tmp_path,
        device,
        port,
        f'capture = "{configured}"\ncapture_max_size = 0\ntlog = "{tlog}"\ntlog_max_size = "2k"\n',
    )
    daemon = start_daemon(
        "run", "--config", str(config), "--record", str(flagged), "--record-max-size", "2k",
        "--tlog-max-size", "0",
    )  # fmt: skip
    stream(conn, device)
    assert daemon.stop() == 0, daemon.log
    # --record took the place of capture, --record-max-size of capture_max_size: 20 frames of
    # 122 bytes do not fit in 2k, so there is more than one part. The file's tlog still applies.
    assert not list(tmp_path.glob("file*.navcap"))
    parts = sorted(tmp_path.glob("flag*.navcap"), key=lambda p: p.stat().st_mtime_ns)
    assert parts[0] == flagged and len(parts) > 1
    assert all(p.stat().st_size <= 2048 for p in parts)
    assert [f["counter"] for f in decoded(*parts)[-20:]] == list(range(100, 120))
    # --tlog-max-size 0 took the place of tlog_max_size: the file's tlog, in one file.
    assert tlog_parts(tlog) == [tlog] and tlog.stat().st_size > 2048
    assert attitude_rolls(read_tlog(tlog))[-20:] == ROLLS


def test_the_configured_tlog_rotates(start_daemon, device, gcs, tmp_path) -> None:
    conn, port = gcs
    tlog = tmp_path / "nav.tlog"
    config = daemon_config(tmp_path, device, port, f'tlog = "{tlog}"\ntlog_max_size = "2k"\n')
    daemon = start_daemon("run", "--config", str(config))
    received = stream(conn, device)
    assert daemon.stop() == 0, daemon.log
    # Numbered files of at most 2k, each whole and read alone, one log line each; in order they
    # hold every message the ground station received.
    parts = tlog_parts(tlog)
    assert len(parts) > 1
    logged = []
    for part in parts:
        assert f"telemetry log to {part}\n" in daemon.log
        assert 0 < part.stat().st_size <= 2048
        alone = read_tlog(part, strict=True)
        assert [m.get_msgbuf() for m in alone] == tlog_records(part)
        logged += alone
    assert attitude_rolls(logged)[-20:] == ROLLS
    got = [(m.get_type(), m.get_msgbuf()) for m in received]
    sent = [(m.get_type(), m.get_msgbuf()) for m in logged]
    assert len(got) > 20 and got == sent[len(sent) - len(got) :]


def test_the_flags_merge_into_the_section(tmp_path) -> None:
    path = write_config(
        tmp_path,
        '[record]\ncapture = "a.navcap"\ncapture_max_size = "1G"\ntlog = "a.tlog"\n'
        'tlog_max_size = "500k"\n',
    )
    record = load_config(path).record
    assert (record.capture, record.capture_max_size, record.tlog, record.tlog_max_size) == (
        Path("a.navcap"),
        1024**3,
        Path("a.tlog"),
        500 * 1024,
    )
    # Unset, each key is off or the --record-max-size default.
    assert load_config(None).record.model_dump() == {
        "capture": None,
        "capture_max_size": 64 * 1024**2,
        "tlog": None,
        "tlog_max_size": 64 * 1024**2,
    }
    for flags, expected in [
        ([], ("a.navcap", 1024**3, "a.tlog", 500 * 1024)),
        (["--record", "b.navcap"], ("b.navcap", 1024**3, "a.tlog", 500 * 1024)),
        (["--record-max-size", "0"], ("a.navcap", 0, "a.tlog", 500 * 1024)),
        (["--tlog", "b.tlog"], ("a.navcap", 1024**3, "b.tlog", 500 * 1024)),
        (["--tlog-max-size", "2k"], ("a.navcap", 1024**3, "a.tlog", 2048)),
    ]:
        args = build_parser().parse_args(["run", "--config", str(path), *flags])
        record = _config_for_run(args).record
        got = (str(record.capture), record.capture_max_size, str(record.tlog), record.tlog_max_size)
        assert got == expected


def test_the_example_section_is_valid_once_uncommented(tmp_path) -> None:
    text = (REPO / "config" / "navbridge.toml").read_text()
    section = text.split("\n[record]\n", 1)[1].split("\n[", 1)[0]
    keys = re.findall(r"^#? ?([a-z_]+ = .*)$", section, re.MULTILINE)
    assert {k.split(" = ")[0] for k in keys} == {
        "capture",
        "capture_max_size",
        "tlog",
        "tlog_max_size",
    }
    path = write_config(tmp_path, "[record]\n" + "\n".join(keys) + "\n", "example.toml")
    record = load_config(path).record
    assert record.capture == Path("/var/lib/navbridge/nav.navcap")
    assert record.capture_max_size == record.tlog_max_size == 64 * 1024**2


def run_navbridge(tmp_path: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return navbridge(*args, timeout=60, cwd=tmp_path)


def one_error_line(proc: subprocess.CompletedProcess[str]) -> str:
    errors = [line for line in proc.stderr.splitlines() if not line.startswith("INFO")]
    assert len(errors) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    return errors[0]


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("capture_max_size = -1", "record.capture_max_size: -1 is not a size"),
        ("capture_max_size = 'big'", "record.capture_max_size: 'big' is not a size"),
        ("capture_max_size = true", "record.capture_max_size: True is not a size"),
        ("capture_max_size = 1.5", "record.capture_max_size: 1.5 is not a size"),
        ("capture_max_size = 100", "record.capture_max_size: 100 is too small"),
        ("capture = 5", "record.capture: 5 is not a path"),
        ("capture = ''", "record.capture: an empty path"),
        ("tlog = ['a.tlog']", "record.tlog:"),
        ("tlog_max_size = -1", "record.tlog_max_size: -1 is not a size"),
        ("tlog_max_size = 'big'", "record.tlog_max_size: 'big' is not a size"),
        ("tlog_max_size = 100", "record.tlog_max_size: 100 is too small for a telemetry log"),
        ("capture_size = 1", "record.capture_size: unknown key"),
    ],
)
@pytest.mark.parametrize("command", ["check-config", "run"])
def test_a_bad_value_is_one_line_naming_the_key(tmp_path, text, key, command) -> None:
    path = write_config(tmp_path, f"[record]\n{text}\n", "bad.toml")
    args = [command, str(path)] if command == "check-config" else ["run", "--config", str(path)]
    proc = run_navbridge(tmp_path, *args)
    assert proc.returncode == EX_CONFIG, proc.stderr
    assert key in one_error_line(proc)


@pytest.mark.parametrize("key", ["capture", "tlog"])
def test_a_file_that_cannot_be_created_is_one_line(tmp_path, key) -> None:
    path = write_config(tmp_path, f'[record]\n{key} = "/nonexistent/dir/x"\n')
    proc = run_navbridge(
        tmp_path, "run", "--config", str(path), "--simulate", "--out", "udp:127.0.0.1:9"
    )
    assert proc.returncode == EX_CANTCREAT, proc.stderr
    line = one_error_line(proc)
    assert line == "navbridge run: /nonexistent/dir/x: No such file or directory"


def test_the_smallest_rotation_size_holds_a_capture_header_and_a_kilobyte() -> None:
    # sizes.py writes the header's size as a number, so as not to import the capture format.
    assert MIN_BYTES == HEADER_SIZE + 1024
