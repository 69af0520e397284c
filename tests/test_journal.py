"""Log lines for journald: a syslog priority on each line when stderr is the journal stream.

The real daemon writes to a real file that the test names in $JOURNAL_STREAM as systemd would
("DEVICE:INODE" of stderr); journald itself cannot run here, the prefixes are what it parses.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from helpers import Daemon


def run_briefly(log: Path, journal_stream: str | None = None) -> list[str]:
    """The daemon waiting for a missing port, stopped once it said so: its log's lines.

    ``journal_stream``: $JOURNAL_STREAM; by default the log file's own DEVICE:INODE (the daemon's
    log is opened over the file made here, so the inode is the one its stderr writes to).
    """
    args = ["run", "--serial", str(log.with_name("none")), "--out", "udp:127.0.0.1:9"]
    log.touch()
    st = os.stat(log)
    daemon = Daemon(args, log, {"JOURNAL_STREAM": journal_stream or f"{st.st_dev}:{st.st_ino}"})
    try:
        deadline = time.monotonic() + 20
        while "waiting for" not in daemon.log and time.monotonic() < deadline:
            time.sleep(0.1)
    finally:
        status = daemon.stop()
    assert status == 0
    return daemon.log.splitlines()


def test_priorities_when_stderr_is_the_journal(tmp_path):
    got = run_briefly(tmp_path / "journal.log")
    assert any(line.startswith("<6>INFO navbridge: navbridge up:") for line in got)
    assert any(line.startswith("<4>WARNING navbridge.serial: waiting for") for line in got)
    assert all(line.startswith(("<6>", "<4>")) for line in got), got


def test_plain_lines_when_stderr_is_something_else(tmp_path):
    # JOURNAL_STREAM inherited from a unit but stderr redirected to a file: no prefixes.
    got = run_briefly(tmp_path / "plain.log", "1:2")
    assert any(line.startswith("WARNING navbridge.serial: waiting for") for line in got)
    assert not any(line.startswith("<") for line in got)
