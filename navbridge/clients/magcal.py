"""The client behind ``navbridge magcal``: a ground station for one calibration command.

``start``
    Waits for the daemon's HEARTBEAT (its system and component ids, unless --system/--component
    pick one), sends MAV_CMD_DO_START_MAG_CAL (p1 --mask, p2 --retry, p3 autosave unless
    --no-autosave, p4 --delay), shows the MAG_CAL_PROGRESS of each compass until every compass in
    the calibration has its MAG_CAL_REPORT, and prints the result. When it gives up (Ctrl-C,
    --timeout) it sends CANCEL: a calibration nobody watches must not keep the device busy.
``cancel`` / ``accept``
    Send the command and print the COMMAND_ACK's result (``accept --mask M`` names compasses).
``status``
    Shows what the daemon sends about calibration for --timeout seconds, or until a calibration
    under way ends; a status, not a verdict: it exits 0 whenever the daemon answered.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field

from rich.console import Console

from navbridge.clients.link import DaemonLink, LinkError, Message, result_name
from navbridge.clients.magcal_options import (
    ACTIONS,
    DEFAULT_START_TIMEOUT,
    DEFAULT_STATUS_TIMEOUT,
    EXIT_CANCELLED,
    EXIT_CONFIG,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_REJECTED,
    EXIT_TIMEOUT,
    EXIT_UNREACHABLE,
    MagcalOptions,
)
from navbridge.clients.magcal_view import View, make_view, status_name
from navbridge.mavlink.dialect import mavlink

HEARTBEAT_TIMEOUT = 5.0  # s to find the daemon, which sends a HEARTBEAT every second
LOST_AFTER = 5.0  # s without a message from the daemon during a calibration: it is gone
LINGER = 0.3  # s to show what the daemon says right after the last report

START = mavlink.MAV_CMD_DO_START_MAG_CAL
ACCEPT = mavlink.MAV_CMD_DO_ACCEPT_MAG_CAL
CANCEL = mavlink.MAV_CMD_DO_CANCEL_MAG_CAL
_ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
_SUCCESS = mavlink.MAG_CAL_SUCCESS


@dataclass(slots=True)
class Report:
    compass: int
    cal_status: int
    autosaved: bool

    @property
    def succeeded(self) -> bool:
        return self.cal_status == _SUCCESS


@dataclass(slots=True)
class Watch:
    """A calibration as a ground station sees it, from the daemon's messages. No I/O."""

    mask: int = 0  # the calibration's cal_mask, as the daemon sends it
    reports: dict[int, Report] = field(default_factory=dict)
    progressed: bool = False
    cancelled: bool = False

    def on_message(self, msg: Message, view: View) -> None:
        kind = msg.get_type()
        if kind == "MAG_CAL_PROGRESS":
            self.progressed = True
            self.mask |= msg.cal_mask
            view.progress(msg.compass_id, msg.cal_status, msg.completion_pct, msg.attempt)
        elif kind == "MAG_CAL_REPORT":
            self.mask |= msg.cal_mask
            self.reports[msg.compass_id] = Report(
                msg.compass_id, msg.cal_status, bool(msg.autosaved)
            )
        elif kind == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
            view.text(msg.severity, text)
            # The daemon's only sign of a CANCEL from elsewhere ("Compass calibration cancelled").
            if "cancelled" in text.lower():
                self.cancelled = True

    @property
    def compasses(self) -> list[int]:
        return [i for i in range(8) if self.mask & (1 << i)]

    @property
    def done(self) -> bool:
        """Every compass of the calibration has its report."""
        return bool(self.mask) and all(i in self.reports for i in self.compasses)

    @property
    def succeeded(self) -> bool:
        return self.done and all(self.reports[i].succeeded for i in self.compasses)


def run(options: MagcalOptions, console: Console | None = None) -> int:
    """Run one ``navbridge magcal`` action; its exit status. Prints, never raises to the user."""
    console = console or Console(highlight=False)
    if options.action not in ACTIONS:
        _error(f"unknown action {options.action!r}")
        return EXIT_CONFIG
    try:
        link = DaemonLink(options.connect)
    except ValueError as exc:
        _error(f"--connect: {exc}")
        return EXIT_CONFIG
    except LinkError as exc:
        _error(str(exc))
        return EXIT_UNREACHABLE
    view = make_view(console)
    try:
        target = link.find_daemon(options.system, options.component, HEARTBEAT_TIMEOUT)
        if options.action == "start":
            return _start(link, options, view)
        if options.action == "status":
            return _status(link, options, view)
        command = CANCEL if options.action == "cancel" else ACCEPT
        params = [options.mask] if command == ACCEPT else [0]
        result = link.command(command, params)
        if result is None:
            raise LinkError(f"no COMMAND_ACK from {target} to {options.action}")
        view.line(f"{options.action}: {result_name(result)}{_explain(command, result)}")
        return EXIT_OK if result == _ACCEPTED else EXIT_REJECTED
    except LinkError as exc:
        view.close()
        _error(str(exc))
        return EXIT_UNREACHABLE
    except KeyboardInterrupt:
        view.close()
        return EXIT_INTERRUPTED
    finally:
        view.close()
        link.close()


def _error(text: str) -> None:
    # Plain print: one line, never wrapped to the terminal's width like a rich Console's.
    print(f"navbridge magcal: {text}", file=sys.stderr, flush=True)


def _explain(command: int, result: int) -> str:
    if command == ACCEPT and result == mavlink.MAV_RESULT_DENIED:
        return " (no successful calibration to accept)"
    if command == ACCEPT and result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED:
        return " (still calibrating)"
    return ""


def _start(link: DaemonLink, options: MagcalOptions, view: View) -> int:
    watch = Watch()
    delay = options.delay if math.isfinite(options.delay) and options.delay > 0 else 0.0
    params = [options.mask, int(options.retry), int(options.autosave), delay]
    try:
        result = link.command(START, params)
        if result is None:
            raise LinkError(f"no COMMAND_ACK from {link.target} to start")
        if result != _ACCEPTED:
            view.line(f"start: {result_name(result)}")
            return EXIT_REJECTED
        view.line(
            f"start: ACCEPTED by {link.target}" + (f", starts in {delay:g} s" if delay else "")
        )
        timeout = options.timeout if options.timeout is not None else DEFAULT_START_TIMEOUT
        outcome = _follow(link, watch, view, timeout + delay)
        if outcome == EXIT_TIMEOUT:
            view.close()
            view.line(f"no result within {timeout:g} s: cancelling")
            _cancel_quietly(link, view)
            return EXIT_TIMEOUT
        if outcome is not None:
            return outcome
        return _result(watch, view, options.autosave)
    except KeyboardInterrupt:
        # Even before the ACK: the START may have reached the daemon.
        view.close()
        view.line("interrupted: cancelling")
        _cancel_quietly(link, view)
        return EXIT_INTERRUPTED


def _follow(link: DaemonLink, watch: Watch, view: View, timeout: float) -> int | None:
    """Show the calibration until it is done (None), cancelled, timed out, or the link is lost."""
    deadline = link.clock() + timeout
    while not watch.done:
        remaining = deadline - link.clock()
        if remaining <= 0:
            return EXIT_TIMEOUT
        msg = link.recv(min(remaining, 0.5))
        if msg is not None:
            watch.on_message(msg, view)
            if watch.cancelled and not watch.done:
                view.close()
                view.line("the calibration was cancelled")
                return EXIT_CANCELLED
        elif link.last_heard is not None and link.clock() - link.last_heard > LOST_AFTER:
            raise LinkError(f"lost {link.target}: nothing heard for {LOST_AFTER:g} s")
    # The daemon's STATUSTEXTs (succeeded, saved) follow the reports in the same burst.
    linger = link.clock() + LINGER
    while (remaining := linger - link.clock()) > 0:
        msg = link.recv(remaining)
        if msg is not None and msg.get_type() == "STATUSTEXT":
            watch.on_message(msg, view)
    return None


def _result(watch: Watch, view: View, autosave: bool) -> int:
    view.close()
    for i in watch.compasses:
        r = watch.reports[i]
        saved = "saved" if r.autosaved else "not saved"
        view.line(
            f"compass {i}: {status_name(r.cal_status)}" + (f", {saved}" if r.succeeded else "")
        )
    if not watch.succeeded:
        view.line("calibration FAILED")
        return EXIT_FAILED
    if all(watch.reports[i].autosaved for i in watch.compasses):
        view.line("calibration SUCCESS, saved")
    elif autosave:
        view.line("calibration SUCCESS, but not saved: run `navbridge magcal accept`")
    else:
        view.line("calibration SUCCESS: run `navbridge magcal accept` to save it")
    return EXIT_OK


def _cancel_quietly(link: DaemonLink, view: View) -> None:
    # A second Ctrl-C while cancelling gives up at once, rather than leaving a traceback.
    try:
        result = link.command(CANCEL, [0], attempts=2)
    except KeyboardInterrupt:
        return
    view.line(f"cancel: {result_name(result)}")


def _status(link: DaemonLink, options: MagcalOptions, view: View) -> int:
    watch = Watch()
    timeout = options.timeout if options.timeout is not None else DEFAULT_STATUS_TIMEOUT
    deadline = link.clock() + timeout
    while not watch.done and (remaining := deadline - link.clock()) > 0:
        msg = link.recv(min(remaining, 0.5))
        if msg is not None:
            watch.on_message(msg, view)
    if watch.done:
        _result(watch, view, autosave=True)
    elif not watch.progressed:
        view.close()
        view.line(f"no calibration under way (no MAG_CAL_PROGRESS in {timeout:g} s)")
    else:
        view.close()
        view.line("calibration under way")
    return EXIT_OK
