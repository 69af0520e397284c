"""``navbridge plot`` on a raw dump, a capture and a tlog written by the real daemon."""

from __future__ import annotations

import json
import struct
import subprocess
import sys
from pathlib import Path

import pytest

from navbridge.cli import main
from navbridge.tools.capture import pack_header, pack_records

DATA = Path(__file__).resolve().parent / "data"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data.startswith(PNG_SIGNATURE), "not a PNG"
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def assert_a_readable_page(path: Path) -> None:
    assert png_size(path) == (1600, 1000)
    assert path.stat().st_size > 50_000, "a page of plots is not that small"
    import matplotlib.image

    pixels = matplotlib.image.imread(path)
    assert pixels.std() > 0.05, "the page is blank"


def capture_of(name: str) -> bytes:
    raw = (DATA / f"{name}.bin").read_bytes()
    step = 200  # 200 bytes every 20 ms
    records = b"".join(
        pack_records(20_000 * i, raw[i * step : (i + 1) * step])
        for i in range(len(raw) // step + 1)
    )
    return pack_header(1_600_000_000_000_000, 115200) + records


def test_plot_of_a_raw_dump(tmp_path) -> None:
    out = tmp_path / "report.png"
    assert main(["plot", str(DATA / "gps-loss.bin"), "-o", str(out)]) == 0
    assert_a_readable_page(out)


def test_plot_of_a_capture_draws_its_decoded_values(tmp_path) -> None:
    from navbridge.tools.plot import load, render

    path = tmp_path / "flight.navcap"
    path.write_bytes(capture_of("gps-loss"))
    out = tmp_path / "report.png"
    assert main(["plot", str(path), "-o", str(out)]) == 0
    assert_a_readable_page(out)
    # What is drawn is what the frames hold: the satellites, and a track only with a fix.
    frames = [json.loads(x) for x in (DATA / "gps-loss.jsonl").read_text().splitlines()[:-1]]
    fig = render(load(path), "t")
    sats = next(line for ax in fig.axes for line in ax.lines if line.get_label() == "satellites")
    assert list(sats.get_ydata()) == [f["satellite_num"] for f in frames]
    assert 0 in sats.get_ydata()  # the no-fix part
    # Over the arrival times: the last frame came with the last chunk, 20 ms per chunk.
    last_chunk = (len((DATA / "gps-loss.bin").read_bytes()) - 1) // 200
    assert sats.get_xdata()[-1] == pytest.approx(0.02 * last_chunk)
    track = next(ax for ax in fig.axes if ax.get_title(loc="left") == "ground track")
    lat = track.lines[0].get_ydata()
    assert list(lat) == [f["lat"] for f in frames if f["gps_status"] >= 2]


def test_plot_of_a_tlog_from_the_daemon(start_daemon, tmp_path) -> None:
    tlog = tmp_path / "flight.tlog"
    replay = start_daemon(
        "run", "--replay", str(DATA / "gps-loss.bin"), "--max-speed",
        "--out", "udp:127.0.0.1:9", "--tlog", str(tlog),
    )  # fmt: skip
    assert replay.proc.wait(60) == 0, replay.log
    out = tmp_path / "report.png"
    assert main(["plot", str(tlog), "-o", str(out)]) == 0
    assert_a_readable_page(out)
    from navbridge.tools.plot import load

    series = load(tlog)
    assert series.source == "tlog"
    assert {"roll", "alt_baro", "alt_gps", "alt_ins", "satellites", "fix_type", "lat"} <= set(
        series.data
    )


@pytest.mark.parametrize(
    ("out", "status", "words"),
    [("/nonexistent/dir/r.png", 73, "No such file"), ("r.nosuchformat", 73, "nosuchformat")],
)
def test_a_bad_output_is_one_line(tmp_path, out, status, words) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "navbridge", "plot", str(DATA / "clean-122.bin"), "-o", out],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    assert proc.returncode == status
    assert len(proc.stderr.splitlines()) == 1 and words in proc.stderr, proc.stderr


def test_without_matplotlib_plot_says_how_to_install_it(tmp_path) -> None:
    # As in test_tools_decode: None in sys.modules makes the import fail as if not installed.
    code = (
        "import sys; sys.modules['matplotlib'] = None; from navbridge.cli import main; "
        f"sys.exit(main(['plot', {str(DATA / 'clean-122.bin')!r}, '-o', 'x.png']))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=tmp_path
    )
    assert proc.returncode == 69
    assert proc.stderr.strip() == (
        "navbridge plot: matplotlib is not installed: pip install 'navbridge[tools]'"
    )
