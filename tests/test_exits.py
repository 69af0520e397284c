"""The exit statuses: sysexits.h's numbers, and the operator's table in docs/service.md."""

from __future__ import annotations

import os
import re
from pathlib import Path

from navbridge import exits
from navbridge.exits import exit_help

SERVICE_DOC = Path(__file__).resolve().parents[1] / "docs" / "service.md"


def test_the_statuses_are_sysexits() -> None:
    for name in ("EX_OK", "EX_DATAERR", "EX_NOINPUT", "EX_UNAVAILABLE", "EX_SOFTWARE"):
        assert getattr(exits, name) == getattr(os, name)
    assert (exits.EX_CANTCREAT, exits.EX_CONFIG) == (os.EX_CANTCREAT, os.EX_CONFIG)
    assert (exits.EX_INTERRUPTED, exits.EX_TERMINATED) == (128 + 2, 128 + 15)


def test_every_status_in_the_service_table_is_declared() -> None:
    text = SERVICE_DOC.read_text(encoding="utf-8")
    table = text[text.index("| exit status | meaning | systemd |") :].split("\n\n")[0]
    numbers: set[int] = set()
    for row in table.splitlines()[2:]:
        first = row.split("|")[1]
        numbers |= {int(n) for n in re.findall(r"\d+", first)}
    declared = {v for k, v in vars(exits).items() if k.startswith("EX_")}
    assert numbers and numbers <= declared


def test_exit_help_lines_up_the_meanings() -> None:
    assert exit_help([(0, "done"), (78, "bad\nvery bad"), (130, "stopped")]) == (
        "exit status:\n  0    done\n  78   bad\n       very bad\n  130  stopped\n"
    )
