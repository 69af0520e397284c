"""How ``navbridge magcal`` shows a calibration: rich progress bars on a terminal, lines otherwise.

A terminal gets one live bar per compass. Anything else (a pipe, a log, a test) gets plain lines,
one when a compass changes status or passes another PROGRESS_STEP percent, since rich's live
display draws nothing when its output is not a terminal.
"""

from __future__ import annotations

from typing import Protocol

from rich.console import Console
from rich.progress import BarColumn, Progress, TaskID, TaskProgressColumn, TextColumn

from navbridge.mavlink.dialect import SEVERITY_NAMES, mavlink

PROGRESS_STEP = 10  # percent between two plain progress lines of one compass


def status_name(cal_status: int) -> str:
    """MAG_CAL_RUNNING_STEP_ONE -> "running step one"."""
    entry = mavlink.enums["MAG_CAL_STATUS"].get(cal_status)
    if entry is None:
        return f"status {cal_status}"
    return entry.name.removeprefix("MAG_CAL_").lower().replace("_", " ")


class View(Protocol):
    def progress(self, compass: int, cal_status: int, pct: int, attempt: int) -> None: ...

    def text(self, severity: int, text: str) -> None:
        """A STATUSTEXT from the daemon."""

    def line(self, text: str) -> None:
        """A line of the tool's own, kept above the bars."""

    def close(self) -> None: ...


class PlainView:
    """Progress as plain lines, for pipes and logs."""

    def __init__(self, console: Console) -> None:
        self.console = console
        self._shown: dict[int, tuple[int, int]] = {}  # compass -> (status, pct step) last printed

    def progress(self, compass: int, cal_status: int, pct: int, attempt: int) -> None:
        key = (cal_status, pct // PROGRESS_STEP)
        if self._shown.get(compass) == key:
            return
        self._shown[compass] = key
        self.line(f"compass {compass}: {pct:3d}% {status_name(cal_status)} (attempt {attempt})")

    def text(self, severity: int, text: str) -> None:
        self.line(f"{SEVERITY_NAMES.get(severity, str(severity))}: {text}")

    def line(self, text: str) -> None:
        # soft_wrap: no wrapping or markup surprises in a log; print flushes each line.
        self.console.print(text, markup=False, highlight=False, soft_wrap=True)

    def close(self) -> None:
        pass


class RichView:
    """A live progress bar per compass."""

    def __init__(self, console: Console) -> None:
        self.console = console
        self._bars = Progress(
            TextColumn("compass {task.fields[compass]}"),
            BarColumn(),
            TaskProgressColumn(),
            TextColumn("{task.fields[state]}"),
            console=console,
            transient=False,
        )
        self._tasks: dict[int, TaskID] = {}
        self._started = False

    def progress(self, compass: int, cal_status: int, pct: int, attempt: int) -> None:
        if not self._started:
            self._bars.start()
            self._started = True
        state = status_name(cal_status) + (f" (attempt {attempt})" if attempt > 1 else "")
        task = self._tasks.get(compass)
        if task is None:
            # The daemon sends each batch of MAG_CAL_PROGRESS in compass order, so the bars
            # appear in it too.
            task = self._tasks[compass] = self._bars.add_task(
                "", total=100, compass=compass, state=""
            )
        self._bars.update(task, completed=pct, state=state)

    def text(self, severity: int, text: str) -> None:
        label = SEVERITY_NAMES.get(severity, str(severity))
        self.console.print(f"{label}: {text}", markup=False, highlight=False)

    def line(self, text: str) -> None:
        self.console.print(text, markup=False, highlight=False)

    def close(self) -> None:
        if self._started:
            self._bars.stop()
            self._started = False


def make_view(console: Console | None = None) -> View:
    console = console or Console()
    return RichView(console) if console.is_terminal else PlainView(console)
