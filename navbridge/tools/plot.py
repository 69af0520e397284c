"""``navbridge plot FILE -o report.png``: a flight on one page, from a capture or a tlog.

Left, over a shared time axis: attitude; speeds (INS and GPS ground speed, climb); altitudes
(INS, GPS, barometric); satellites and fix type. Right: the ground track, start and end marked,
and a few lines about the file. The format follows OUT's suffix (PNG, PDF, SVG: matplotlib's).
matplotlib and numpy are the optional extra ``navbridge[tools]``, imported only here.
"""

from __future__ import annotations

import argparse
import datetime as dt
import math
import sys
from pathlib import Path
from typing import Any

from navbridge.nav.frames import FIX_NAMES
from navbridge.tools.extras import require
from navbridge.tools.inputs import EX_CANTCREAT, EX_DATAERR, ToolError, read_bytes

DESCRIPTION = """\
Plot a capture, a raw dump or a tlog on one page: attitude, speeds, altitudes (INS, GPS, baro),
satellites and fix type over time, and the ground track. The format follows OUT's suffix."""

FIGURE_SIZE = (16.0, 10.0)  # inches: a landscape page that reads on a laptop screen
DPI = 100


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path, metavar="FILE", help="capture, raw dump or .tlog")
    parser.add_argument(
        "-o", "--output", type=Path, required=True, metavar="OUT", help="e.g. report.png"
    )
    parser.add_argument("--title", help="the page's title (default: the file's name)")


def load(path: Path) -> Any:
    """The series to plot from ``path``, whatever it holds."""
    from navbridge.tools import plotdata
    from navbridge.tools.capture import CaptureError, parse

    data = read_bytes(path)
    if plotdata.is_tlog(data):
        return plotdata.from_tlog(path)
    try:
        return plotdata.from_capture(parse(data), str(path))
    except CaptureError as exc:
        raise ToolError(f"{path}: {exc}", EX_DATAERR) from None


def _lines(ax: Any, series: Any, names: list[tuple[str, str]], unit: str) -> None:
    for key, label in names:
        got = series.get(key)
        if got is not None:
            ax.plot(*got, label=label, linewidth=1.0)
    ax.set_ylabel(unit)
    if ax.lines:
        _legend(ax, ax.lines)
    else:
        ax.text(0.5, 0.5, "no data", transform=ax.transAxes, ha="center", color="grey")
    ax.grid(True, alpha=0.3)


def _legend(ax: Any, handles: list[Any]) -> None:
    # Above the axes, right of the panel's title: never over the data.
    ax.legend(
        handles,
        [h.get_label() for h in handles],
        loc="lower right",
        bbox_to_anchor=(1.0, 1.0),
        ncols=len(handles),
        fontsize="small",
        frameon=False,
        borderaxespad=0.1,
    )


def render(series: Any, title: str) -> Any:
    """The page as a matplotlib Figure (Agg: no display needed)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=FIGURE_SIZE, dpi=DPI, layout="constrained")
    # Two columns laid out apart, so the track's labels do not space out the time series.
    outer = fig.add_gridspec(1, 2, width_ratios=(2, 1))
    left, right = outer[0].subgridspec(4, 1), outer[1].subgridspec(4, 1)
    attitude = fig.add_subplot(left[0])
    axes = [attitude] + [fig.add_subplot(left[i], sharex=attitude) for i in (1, 2, 3)]
    _lines(axes[0], series, [("roll", "roll"), ("pitch", "pitch"), ("yaw", "yaw")], "deg")
    axes[0].set_title("attitude", loc="left", fontsize="medium")
    _lines(
        axes[1],
        series,
        [("speed_ins", "ground speed (INS)"), ("speed_gps", "ground speed (GPS)"),
         ("climb", "climb")],
        "m/s",
    )  # fmt: skip
    axes[1].set_title("speeds", loc="left", fontsize="medium")
    _lines(
        axes[2],
        series,
        [("alt_ins", "INS"), ("alt_gps", "GPS"), ("alt_baro", "baro")],
        "m",
    )
    axes[2].set_title("altitudes", loc="left", fontsize="medium")
    _satellites(axes[3], series)
    axes[3].set_xlabel(series.x_label)
    for ax in axes[:3]:
        ax.tick_params(labelbottom=False)
    _track(fig.add_subplot(right[:3]), series)
    notes = fig.add_subplot(right[3])
    notes.axis("off")
    notes.text(0, 1, "\n".join(series.notes), va="top", family="monospace", fontsize="small")
    if series.start_unix is not None:
        start = dt.datetime.fromtimestamp(series.start_unix, dt.UTC)
        title = f"{title} — {start:%Y-%m-%d %H:%M:%S} UTC"
    fig.suptitle(title)
    return fig


def _satellites(ax: Any, series: Any) -> None:
    ax.set_title("satellites and fix", loc="left", fontsize="medium")
    sats = series.get("satellites")
    if sats is not None:
        ax.step(*sats, where="post", label="satellites", color="tab:blue", linewidth=1.0)
    ax.set_ylabel("satellites")
    ax.grid(True, alpha=0.3)
    fix = series.get("fix_type")
    if fix is not None:
        right = ax.twinx()
        right.step(*fix, where="post", color="tab:orange", label="fix type", linewidth=1.0)
        right.set_ylim(-0.5, len(FIX_NAMES) - 0.5)
        right.set_yticks(list(FIX_NAMES), list(FIX_NAMES.values()), fontsize="small")
        _legend(ax, ax.get_lines() + right.get_lines())


def _track(ax: Any, series: Any) -> None:
    from matplotlib.ticker import MaxNLocator

    ax.set_title("ground track", loc="left", fontsize="medium")
    lat, lon = series.get("lat"), series.get("lon")
    if lat is None or lon is None:
        ax.text(0.5, 0.5, "no position (no fix)", transform=ax.transAxes, ha="center")
        ax.set_xticks([])
        ax.set_yticks([])
        return
    y, x = lat[1], lon[1]
    ax.plot(x, y, color="tab:blue", linewidth=1.2)
    ax.plot(x[0], y[0], "o", color="tab:green", label="start")
    ax.plot(x[-1], y[-1], "s", color="tab:red", label="end")
    ax.xaxis.set_major_locator(MaxNLocator(5))
    # Metres east and north at the same scale: a degree of longitude is cos(lat) as long.
    ax.set_aspect(1.0 / max(math.cos(math.radians(float(y.mean()))), 1e-6), adjustable="datalim")
    ax.set_xlabel("longitude (deg)")
    ax.set_ylabel("latitude (deg)")
    ax.ticklabel_format(useOffset=False, style="plain")
    ax.tick_params(axis="x", labelrotation=30)
    _legend(ax, ax.get_lines()[1:])
    ax.grid(True, alpha=0.3)


def main(args: argparse.Namespace) -> int:
    require("numpy")
    require("matplotlib")
    series = load(args.file)
    fig = render(series, args.title or args.file.name)
    try:
        fig.savefig(args.output)
    except OSError as exc:
        raise ToolError(f"{args.output}: {exc.strerror or exc}", EX_CANTCREAT) from None
    except ValueError as exc:  # an unknown format suffix
        raise ToolError(f"{args.output}: {exc}", EX_CANTCREAT) from None
    width, height = (round(v * DPI) for v in FIGURE_SIZE)
    print(f"navbridge plot: wrote {args.output} ({width}x{height} px)", file=sys.stderr)
    return 0
