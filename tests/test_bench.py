"""The benchmark in its tiny mode: it runs the real daemon and writes every figure. No timing is
asserted: the figures depend on the machine; this checks that they are all there."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from helpers import REPO

from navbridge.bench.floor import build_c_relay
from navbridge.bench.report import FIGURES, OPTIONAL_FIGURES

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
    table = (tmp_path / "results.md").read_text()
    assert "| CPU per frame at 200 Hz (the whole daemon) |" in table
    assert "| `--web`, no page open |" in table and "| `--web`, 3 pages open |" in table
    assert table in proc.stdout  # printed as written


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
