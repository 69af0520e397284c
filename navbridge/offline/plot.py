"""The page of ``navbridge plot`` (cli/plot.py): a flight on one page, from a capture or a tlog.

Left, over a shared time axis: roll and pitch; yaw; speeds (INS and GPS ground speed, climb);
altitudes (INS, GPS, barometric); satellites; fix type. Right: the ground track in metres east
and north of the first fix, start and end marked, and a few lines about the file. The format
follows OUT's suffix (PNG, PDF, SVG: matplotlib's). matplotlib and numpy are the optional extra
``navbridge[tools]``, imported only here.
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path
from typing import Any

from navbridge.exits import EX_DATAERR
from navbridge.nav.names import FIX_NAMES
from navbridge.offline.inputs import ToolError, read_bytes

FIGURE_SIZE = (16.0, 10.0)  # inches: a landscape page that reads on a laptop screen
DPI = 100


def load(path: Path) -> Any:
    """The series to plot from ``path``, whatever it holds."""
    from navbridge.capture.navcap import CaptureError, parse
    from navbridge.offline import plotdata

    data = read_bytes(path)
    if plotdata.is_tlog(data):
        return plotdata.from_tlog(path)
    try:
        return plotdata.from_capture(parse(data), str(path))
    except CaptureError as exc:
        raise ToolError(f"{path}: {exc}", EX_DATAERR) from None


# Lines that often coincide (INS and GPS say the same thing while the fix is good): the INS a
# broad pale band, the GPS a narrow dashed line on top, so both show where they agree.
_UNDER = {"linewidth": 3.0, "alpha": 0.45}
_OVER = {"linewidth": 1.2, "linestyle": (0, (4, 2))}


def _lines(ax: Any, series: Any, names: list[tuple[str, str, dict]], unit: str) -> None:
    for key, label, style in names:
        got = series.get(key)
        if got is not None:
            ax.plot(*got, label=label, **({"linewidth": 1.0} | style))
    ax.set_ylabel(unit)
    _finish(ax)


def _finish(ax: Any, legend: bool = True) -> None:
    if ax.lines:
        if legend:  # a panel of one line has its name in its title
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
        handlelength=3.0,  # long enough to show a dashed line as dashed
    )


def _title(ax: Any, text: str) -> None:
    ax.set_title(text, loc="left", fontsize="medium")


def render(series: Any, title: str) -> Any:
    """The page as a matplotlib Figure (Agg: no display needed)."""
    from matplotlib.figure import Figure

    # Constrained layout: every label, legend and title is inside the page, none over another.
    fig = Figure(figsize=FIGURE_SIZE, dpi=DPI, layout="constrained")
    # Two columns laid out apart, so the track's labels do not space out the time series.
    outer = fig.add_gridspec(1, 2, width_ratios=(2, 1))
    left = outer[0].subgridspec(6, 1, height_ratios=(3, 2, 3, 3, 2, 2))
    right = outer[1].subgridspec(2, 1, height_ratios=(4, 1))
    first = fig.add_subplot(left[0])
    axes = [first] + [fig.add_subplot(left[i], sharex=first) for i in range(1, 6)]
    attitude, yaw, speeds, altitudes, sats, fix = axes
    _lines(attitude, series, [("roll", "roll", {}), ("pitch", "pitch", {})], "deg")
    _title(attitude, "attitude")
    _yaw(yaw, series)
    _lines(
        speeds,
        series,
        [("speed_ins", "ground speed (INS)", _UNDER), ("speed_gps", "ground speed (GPS)", _OVER),
         ("climb", "climb", {})],
        "m/s",
    )  # fmt: skip
    _title(speeds, "speeds")
    _lines(
        altitudes,
        series,
        [("alt_ins", "INS", _UNDER), ("alt_gps", "GPS", _OVER), ("alt_baro", "baro", {})],
        "m",
    )
    _title(altitudes, "altitudes")
    _satellites(sats, series)
    _fix(fix, series)
    fix.set_xlabel(series.x_label)
    for ax in axes[:-1]:
        ax.tick_params(labelbottom=False)
    _track(fig.add_subplot(right[0]), series)
    notes = fig.add_subplot(right[1])
    notes.axis("off")
    notes.text(0, 1, "\n".join(series.notes), va="top", family="monospace", fontsize="small")
    if series.start_unix is not None:
        start = dt.datetime.fromtimestamp(series.start_unix, dt.UTC)
        title = f"{title} — {start:%Y-%m-%d %H:%M:%S} UTC"
    fig.suptitle(title)
    return fig


def _yaw(ax: Any, series: Any) -> None:
    from matplotlib.ticker import MultipleLocator

    from navbridge.offline.plotdata import break_wraps

    _title(ax, "yaw")
    got = series.get("yaw")
    if got is not None:
        x, deg = got[0], (got[1] + 180.0) % 360.0 - 180.0  # as the device reports it: ±180
        ax.plot(*break_wraps(x, deg), label="yaw", color="tab:green", linewidth=1.0)
        ax.yaxis.set_major_locator(MultipleLocator(90))
        ax.set_ylim(-200, 200)  # the whole circle, whatever part of it the flight turned through
    ax.set_ylabel("deg")
    _finish(ax, legend=False)


def _satellites(ax: Any, series: Any) -> None:
    import numpy as np
    from matplotlib.ticker import MaxNLocator

    _title(ax, "satellites")
    got = series.get("satellites")
    if got is not None:
        ax.step(*got, where="post", label="satellites", color="tab:blue", linewidth=1.0)
        seen = got[1][np.isfinite(got[1])]
        # Room above the most and below none (a line at 0 not hidden by the axis); with none
        # all along, ticks 0 and 1 rather than 0.02 steps.
        top = max(seen.max(initial=0), 1) * 1.15
        ax.set_ylim(-0.05 * top, top)
    # A count: whole numbers (0, 5, 10, 15), not the default 2.5 steps.
    ax.yaxis.set_major_locator(MaxNLocator(nbins=4, integer=True, steps=[1, 2, 5, 10]))
    ax.set_ylabel("count")
    _finish(ax, legend=False)


def _fix(ax: Any, series: Any) -> None:
    import numpy as np

    _title(ax, "fix type")
    got = series.get("fix_type")
    top = 3  # up to a 3D fix always; DGPS and RTK only when the flight had them
    if got is not None:
        ax.step(*got, where="post", label="fix type", color="tab:orange", linewidth=1.2)
        seen = got[1][np.isfinite(got[1])]
        top = int(min(max(top, seen.max(initial=0)), max(FIX_NAMES)))
    # By the names the daemon's log lines use.
    levels = [level for level in FIX_NAMES if level <= top]
    ax.set_yticks(levels, [FIX_NAMES[level] for level in levels], fontsize="small")
    ax.set_ylim(-0.5, top + 0.5)
    _finish(ax, legend=False)


def _track(ax: Any, series: Any) -> None:
    import numpy as np

    from navbridge.offline.plotdata import local_metres

    _title(ax, "ground track")
    lat, lon = series.get("lat"), series.get("lon")
    east, north = local_metres(lat[1], lon[1]) if lat and lon else (np.empty(0), np.empty(0))
    drawn = np.flatnonzero(np.isfinite(east))
    if not len(drawn):
        ax.text(0.5, 0.5, "no position (no fix)", transform=ax.transAxes, ha="center")
        ax.set_xticks([])
        ax.set_yticks([])
        return
    # NaN where there was no fix: the pen lifts there instead of drawing a straight chord.
    ax.plot(east, north, color="tab:blue", linewidth=1.2, label="track")
    first, last = drawn[0], drawn[-1]
    ax.plot(east[first], north[first], "o", color="tab:green", label="start")
    ax.plot(east[last], north[last], "s", color="tab:red", label="end")
    ax.set_aspect("equal", adjustable="datalim")  # a metre is a metre both ways
    ax.set_xlabel("east of the first fix (m)")
    ax.set_ylabel("north of the first fix (m)")
    _legend(ax, ax.get_lines()[1:])
    ax.grid(True, alpha=0.3)
