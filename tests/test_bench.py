"""The benchmark in its tiny mode: it runs the real daemon and writes every figure. No timing is
asserted: the figures depend on the machine; this checks that they are all there."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import REPO

from navbridge.bench.adapters import (
    BITS_PER_BYTE,
    DEFAULT_BAUD,
    MAX_LATENCY_MS,
    parse_lateness,
    parse_modes,
    table,
)
from navbridge.bench.adapters import run as run_adapters
from navbridge.bench.floor import build_c_relay
from navbridge.bench.report import FIGURES, OPTIONAL_FIGURES
from navbridge.bench.schedules import CP210X_CHUNKS, FTDI_PACKET, MODES, late, schedule
from navbridge.bench.stream import FRAME_LENGTH

STEP_FIELDS = (
    "rate_hz",
    "achieved_hz",
    "sent",
    "delivered",
    "lost",
    "cpu_us_per_frame",
    "cpu_share",
    "latency_ms_p50",
    "latency_ms_p99",
    "latency_ms_max",
)


def test_quick_benchmark_writes_every_figure(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "navbridge.bench", "--quick", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=180,
    )
    assert proc.returncode == 0, proc.stderr
    result = json.loads((tmp_path / "results.json").read_text())
    figures = result["figures"]
    missing = [name for name in FIGURES if figures.get(name) is None]
    assert not missing, missing
    # The C floor is measured wherever relay.c builds (a C compiler and libc's headers).
    if build_c_relay(tmp_path):
        assert all(figures[name] is not None for name in OPTIONAL_FIGURES), figures
        assert result["floor_c"]["delivered"] > 0
    assert set(result["targets"]) == {
        "ratio",
        "ratio_fast",
        "latency_p99",
        "cpu_share_200hz",
        "lossless_to_5000hz",
        "startup",
        "rss",
    }
    steps = result["daemon"]["steps"]
    assert [s["rate_hz"] for s in steps] == [200.0, 1000.0]
    for step in steps:
        assert all(step[name] is not None for name in STEP_FIELDS), step
        assert step["sent"] == step["delivered"] + step["lost"]
    # Every packet of the 200 Hz step was parsed by pymavlink, CRCs and all.
    assert result["daemon"]["pymavlink_checked"] > 0
    assert result["daemon"]["pymavlink_rejected"] == 0
    # The same 200 Hz step with the web console: no page open, then three pages reading it.
    no_page, with_pages = result["web"]
    assert (no_page["pages"], with_pages["pages"]) == (0, 3)
    for run in (no_page, with_pages):
        step = run["step"]
        assert step["rate_hz"] == 200.0
        assert all(step[name] is not None for name in STEP_FIELDS), step
        assert step["sent"] == step["delivered"] + step["lost"]
        assert run["idle_cpu_share"] > 0 and run["peak_rss_mb"] > 0
    assert no_page["states_per_s"] == [] and no_page["messages"] == []
    # Each page was really updated while the frames went in.
    assert len(with_pages["states_per_s"]) == 3
    assert all(rate > 0 for rate in with_pages["states_per_s"]), with_pages
    assert all(n > 0 for n in with_pages["messages"]), with_pages
    assert figures["pages_states_per_s_min"] > 0
    # Every delivery mode ran in the first daemon and woke it; the max_latency daemon ran them
    # again, or was skipped because the daemon under test does not know the key.
    assert_adapter_runs(result["adapters"], figures)
    table = (tmp_path / "results.md").read_text()
    assert "| CPU per frame at 200 Hz (the whole daemon) |" in table
    assert "| `--web`, no page open |" in table and "| `--web`, 3 pages open |" in table
    assert "| `cp210x` |" in table and "| `ftdi1` |" in table
    assert table in proc.stdout  # printed as written


def assert_adapter_runs(adapters: dict, figures: dict) -> None:
    plain = [s for s in adapters["steps"] if not s["max_latency_ms"]]
    held = [s for s in adapters["steps"] if s["max_latency_ms"]]
    assert [s["mode"] for s in plain] == list(MODES)
    # Each mode's figures are its rounds' together (the modes taken in turn).
    per_round = round(adapters["rate_hz"] * adapters["seconds"] / adapters["rounds"])
    assert adapters["rounds"] == 2
    for s in adapters["steps"]:
        assert s["sent"] == 2 * per_round, s
        assert s["wakeups_per_frame"] > 0, s
        # The daemon's own count, from its metrics: it woke for the frames it delivered.
        assert s["loop_wakeups_per_frame"] * s["sent"] >= s["delivered"] / 4, s
        assert s["sent"] == s["delivered"] + s["lost"] and s["delivered"] > 0, s
        assert s["baud"] == DEFAULT_BAUD and s["rate_hz"] == 200.0
        assert all(s[name] is not None for name in STEP_FIELDS if name != "achieved_hz"), s
        assert s["writer_error_us_max"] is not None and s["writes_per_frame"] >= 1
    for mode in MODES:
        for name in (
            "wakeups_per_frame",
            "loop_wakeups_per_frame",
            "cpu_share",
            "cpu_ratio",
            "latency_ms_p99",
            "lost",
        ):
            assert figures.get(f"{mode}_{name}") is not None, (mode, name)
    assert figures["whole_cpu_ratio"] == 1.0
    if held:
        assert [s["mode"] for s in held] == list(MODES)
        assert all(s["max_latency_ms"] == MAX_LATENCY_MS for s in held)
        assert figures["max_latency_cp210x_cpu_ratio"] is not None
        assert adapters["max_latency_note"] == ""
    else:
        assert "rejects `[serial] max_latency`" in adapters["max_latency_note"]


def test_adapter_schedules_deliver_every_byte_once_in_order() -> None:
    """Each mode's writes cover the frames' bytes once, in order, at the line's timing: a
    write never comes before its last byte has arrived on the line."""
    count, rate, size = 50, 200.0, FRAME_LENGTH
    byte_ns = BITS_PER_BYTE * 1e9 / DEFAULT_BAUD

    def arrived(g: int) -> float:
        return (g // size) * 1e9 / rate + (g % size + 1) * byte_ns

    for mode in MODES:
        writes = schedule(mode, count, rate, DEFAULT_BAUD)
        ends = [end for _, end in writes]
        assert ends == sorted(set(ends)) and ends[-1] == count * size, mode
        assert [t for t, _ in writes] == sorted(t for t, _ in writes), mode
        for at, end in writes:
            assert at >= arrived(end - 1) - 1e-6, (mode, at, end)
        if mode.startswith("ftdi"):
            assert max(_sizes(writes)) <= FTDI_PACKET, mode
    assert len(schedule("whole", count, rate, DEFAULT_BAUD)) == count
    assert len(schedule("cp210x", count, rate, DEFAULT_BAUD)) == count * CP210X_CHUNKS


def _sizes(writes: list[tuple[float, int]]) -> list[int]:
    ends = [end for _, end in writes]
    return [b - a for a, b in zip([0, *ends[:-1]], ends, strict=True)]


def test_ftdi_schedule_full_packets_and_the_latency_timer() -> None:
    """A full 62-byte packet goes when its 62nd byte arrives; a remainder waits for the timer,
    which restarts at every transfer; no packet holds more than 62 bytes."""
    byte_ns = BITS_PER_BYTE * 1e9 / DEFAULT_BAUD
    # One frame: 62 bytes at once, the other 60 one timer after that transfer.
    for mode, timer_ms in (("ftdi16", 16.0), ("ftdi1", 1.0)):
        writes = schedule(mode, 1, 200.0, DEFAULT_BAUD)
        assert _sizes(writes) == [62, 60] if mode == "ftdi16" else max(_sizes(writes)) <= 62
        if mode == "ftdi16":
            assert writes[0] == (pytest.approx(62 * byte_ns), 62)
            assert writes[1] == (pytest.approx(62 * byte_ns + timer_ms * 1e6), FRAME_LENGTH)
        else:  # the timer (free-running from the start) expires before 62 bytes are in
            assert writes[0] == (pytest.approx(1e6), int(1e6 // byte_ns))
    # At 200 Hz with a 16 ms timer, a frame's remainder leaves with the next frame's first
    # bytes (the packet fills before the timer expires), and the last one with the timer.
    writes = schedule("ftdi16", 3, 200.0, DEFAULT_BAUD)
    assert [e for _, e in writes] == [62, 124, 186, 248, 310, 366]
    assert writes[1][0] == pytest.approx(5e6 + 2 * byte_ns)
    assert writes[-1][0] == pytest.approx(writes[-2][0] + 16e6)


def test_late_writes_stay_in_order_within_the_lateness() -> None:
    """Each write up to 1 ms after its time, at random, never before the write before it; the
    same seed gives the same writes; 0 ms leaves the schedule as it was."""
    on_time = schedule("cp210x", 200, 200.0, DEFAULT_BAUD)
    writes = late(on_time, 1.0, seed=3)
    assert [end for _, end in writes] == [end for _, end in on_time]
    assert [t for t, _ in writes] == sorted(t for t, _ in writes)
    delays = [w - t for (w, _), (t, _) in zip(writes, on_time, strict=True)]
    assert min(delays) >= 0 and max(delays) <= 1e6
    assert max(delays) > 0.5e6  # late indeed, not by a rounding
    assert late(on_time, 1.0, seed=3) == writes and late(on_time, 1.0, seed=4) != writes
    assert late(on_time, 0.0) == on_time


def test_the_adapter_table_gives_each_lateness_its_rows() -> None:
    def step(mode: str, lateness: float, share: float) -> dict:
        return {
            **dict.fromkeys(("writes_per_frame", "wakeups_per_frame", "latency_ms_p50")),
            **dict.fromkeys(("latency_ms_p99", "latency_ms_max", "line_latency_ms_p99")),
            **dict.fromkeys(("writer_error_us_p99", "writer_error_us_max")),
            **{"mode": mode, "max_latency_ms": 0.0, "lateness_ms": lateness, "lost": 0},
            "cpu_share": share,
        }

    result = {
        **{"rate_hz": 200.0, "baud": DEFAULT_BAUD, "seconds": 1, "rounds": 1},
        **{"max_latency_ms": 0.0, "max_latency_note": "", "daemon_code": ""},
        "lateness_ms": [0.0, 1.0],
        "steps": [
            step("whole", 0.0, 0.05),
            step("cp210x", 0.0, 0.06),
            step("whole", 1.0, 0.04),
            step("cp210x", 1.0, 0.06),
        ],
    }
    rows = [line for line in table(result) if line.startswith("| `")]
    # Each ratio is to whole frames delivered alike.
    assert [row.split(" | ")[2] for row in rows] == ["", "", "≤ 1 ms", "≤ 1 ms"]
    assert [row.split(" | ")[7] for row in rows] == ["1.00", "1.20", "1.00", "1.50"]
    assert "each write up to 1 ms late, at random" in table(result)[0]


def test_adapter_modes_are_validated() -> None:
    assert parse_modes("whole, ftdi1") == ["whole", "ftdi1"]
    assert parse_modes("") == []
    with pytest.raises(argparse.ArgumentTypeError, match="usb9"):
        parse_modes("whole,usb9")
    with pytest.raises(ValueError, match="cannot carry"):
        schedule("whole", 10, 200.0, 9600)
    assert parse_lateness("0, 1") == [0.0, 1.0]
    for bad in ("", "soon", "-1", "1,500"):
        with pytest.raises(argparse.ArgumentTypeError, match="milliseconds from 0 to 100"):
            parse_lateness(bad)


def test_adapter_runs_go_on_without_a_daemon_that_rejects_max_latency(tmp_path: Path) -> None:
    # A daemon that exits 78 on the key (an older tree's; here, a value out of range) is
    # skipped with a note, and the daemon beside it is measured all the same.
    result = run_adapters(
        tmp_path,
        200.0,
        0.2,
        ["whole"],
        warmup_seconds=0.2,
        max_latency_ms=-5,
        rounds=1,
        settle=0.05,
    ).as_dict()
    assert [(s["mode"], s["max_latency_ms"]) for s in result["steps"]] == [("whole", 0.0)]
    assert result["steps"][0]["delivered"] > 0
    note = result["max_latency_note"]
    assert note.startswith("not run: the daemon under test rejects `[serial] max_latency` (exit 78")
    assert "max_latency" in note.split("(exit 78: ", 1)[1], note  # its own line, naming the key
    assert "bench.toml" in note and str(tmp_path) not in note
    assert f"`max_latency = -5`: {note}." in table(result)


@pytest.mark.parametrize("module", ["navbridge.bench", "navbridge.bench.adapters"])
def test_a_line_too_slow_for_the_rate_is_one_line_not_a_traceback(module: str) -> None:
    run = subprocess.run(
        [sys.executable, "-m", module, "--baud", "115200", "--rate", "200"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 2
    assert "Traceback" not in run.stderr
    assert "115200 baud cannot carry 122-byte frames at 200 Hz (at most 94)" in run.stderr


def test_the_downloads_benchmark_prints_the_stream_s_gap_and_the_memory(tmp_path: Path) -> None:
    run = subprocess.run(
        [sys.executable, "-m", "navbridge.bench.downloads", "--capture-mb", "1", "--seconds", "3"],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=180,
    )
    assert run.returncode == 0, run.stderr
    assert "Traceback" not in run.stderr
    downloads, figures = run.stdout.splitlines()[-2:]
    # Two asked for at once: one made, the other refused while it is.
    assert downloads.startswith("downloads: 200 (2.4 MB in "), downloads
    assert ", 429 (a CSV or a track is being made for another download" in downloads
    for words in ("longest ATTITUDE gap at 200 Hz: ", "daemon RSS growth: ", "CSV worker peak: "):
        assert words in figures, figures
    result = json.loads(run.stdout[run.stdout.index("{") : run.stdout.rindex("}") + 1])
    assert result["attitude_sent"] == 600 and result["worker_peak_mb"] > 0


def test_the_web_safety_benchmark_redoes_each_figure_of_the_table(tmp_path: Path) -> None:
    run = subprocess.run(
        [sys.executable, "-m", "navbridge.bench.web_safety", "--quick", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    assert "Traceback" not in run.stderr
    table = (tmp_path / "web_safety.md").read_text()
    assert table in run.stdout  # printed as written
    rows = [line for line in table.splitlines() if line.startswith("| ")][2:]
    assert [row.split(" | ")[0] for row in rows] == [
        "| Rebinding: reads (`Host`/`Origin` `evil.example:PORT`)",
        "| Rebinding: commands",
        "| Rebinding: MAG_CAL_PROGRESS at the ground station; RATE_SYS_STATUS",
        "| 60 web calibration commands in " + rows[3].split(" in ", 1)[1].split(" | ")[0],
        "| Planted symlink (to a file outside): its download; listed",
        "| Two CSVs of a 1 MB capture at once: longest ATTITUDE gap at 200 Hz",
        "| Two CSVs at once: the daemon's RSS growth",
        "| 356 half-open connections at RLIMIT_NOFILE=256: all closed after",
        "| Half-open: a real `GET /api/state`",
        "| Half-open: the daemon's log meanwhile",
        "| Half-open: ATTITUDE at the ground station (the device at 200 Hz)",
    ]
    assert all(row.count(" | ") == 3 for row in rows), rows
    result = json.loads((tmp_path / "web_safety.json").read_text())
    assert set(result["targets"]) == {
        "rebinding_reads",
        "rebinding_commands",
        "rebinding_nothing_done",
        "commands",
        "symlink",
        "gap",
        "rss",
        "closed",
        "answered",
        "log",
    }
    # Every part measured something: each status asked for, each figure a number.
    assert set(result["rebinding"]["reads"]) == {"/", "/api/state", "/api/recordings", "/ws"}
    assert len(result["rebinding"]["commands"]) == 3
    assert sum(result["commands"]["statuses"].values()) == 60
    assert result["symlink"]["regular_status"] == 200 and result["symlink"]["regular_listed"]
    assert result["downloads"]["attitude_sent"] == 600
    half_open = result["half_open"]
    assert half_open["connections"] == 356 and half_open["requests"] > 0
    assert half_open["attitude_hz"] > 0 and half_open["log_lines"] >= 0


def test_the_readme_table_is_the_benchmark_output() -> None:
    """The README's performance table is bench/results.md as the benchmark wrote it."""
    results = (REPO / "bench" / "results.md").read_text()
    readme = (REPO / "README.md").read_text()
    assert results.strip() in readme
    written = json.loads((REPO / "bench" / "results.json").read_text())
    assert written["machine"]["commit"] in results


def test_a_child_ends_when_its_parent_is_killed() -> None:
    """The benchmark's daemons and relays (and the suite's) never outlive a killed parent: one
    left behind would read the next run's pty and take its bytes."""
    parent = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import subprocess, time\n"
            "from navbridge.bench.children import die_with_parent\n"
            "child = subprocess.Popen(['sleep', '60'], preexec_fn=die_with_parent)\n"
            "print(child.pid, flush=True)\n"
            "time.sleep(60)\n",
        ],
        stdout=subprocess.PIPE,
        text=True,
        cwd=REPO,
    )
    assert parent.stdout is not None
    child = int(parent.stdout.readline())
    parent.kill()
    parent.wait()
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and _running(child):
        time.sleep(0.05)
    assert not _running(child)


def _running(pid: int) -> bool:
    """Whether ``pid`` is a live process (not gone, not a zombie waiting to be reaped)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_the_paced_loops_each_print_their_cpu_per_frame(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from navbridge.bench import baseline

    figures = {}
    for kind in ("pymavlink", "bridge", "sleep"):
        assert baseline.main([kind, "200", "20"]) == 0
        ready, line = capsys.readouterr().out.splitlines()
        assert ready == "ready"
        figures[kind] = json.loads(line)["paced_us"]
    assert all(value > 0 for value in figures.values())


def test_versus_times_each_tree_in_a_process_of_its_own_and_refuses_what_is_not_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from navbridge.bench import versus

    assert (
        versus.main([str(REPO), "--rounds", "1", "--frames", "200", "--repeat", "1", "--no-daemon"])
        == 0
    )
    out = capsys.readouterr().out
    medians = out.split("medians of 1 rounds")[1].splitlines()[1:]
    assert len(medians) == 3 and all(
        " in process " in line and " µs (" in line for line in medians[:2]
    )
    # This tree's floor: its parts back to back, as a share of its whole in-process path.
    assert medians[2].startswith("this tree's work alone, in process: ")
    assert " of its whole path)" in medians[2]
    assert versus.main([str(tmp_path), "--rounds", "1", "--no-daemon"]) == 2
    assert "not a tree of navbridge" in capsys.readouterr().err
