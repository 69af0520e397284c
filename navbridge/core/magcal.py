"""Compass calibration: MAVLink's MAG_CAL commands on one side, the device's 0xCC/0xA1 on the other.

A sans-I/O state machine in the manner of h11: it is handed commands, 0xA1 frames and the time,
and returns the MAVLink messages to send to the ground stations and the 0xCC actions to send to
the device. It never reads a clock; the daemon calls :meth:`MagCalMachine.tick` at
:meth:`MagCalMachine.next_due` (and whenever it wakes for something else) for the delayed
start, the polls and the timeout. ::

    machine = MagCalMachine(settings.magcal)  # core/settings.py
    result, out = machine.command(MAV_CMD_DO_START_MAG_CAL, params, now)   # -> COMMAND_ACK
    out = machine.on_status(status, now)                                   # each 0xA1 frame
    out = machine.tick(now, unix_now, connected, stats)                    # periodically

The states and what moves between them are the table ``TRANSITIONS`` below; the answer to an
ACCEPT is the decision list in :meth:`MagCalMachine._accept`.

What the contract (docs/mavlink-mapping.md, "Compass calibration") leaves open, decided here:

Compasses and masks
    Compass *i* is the i-th struct of the 0xA1 frame and bit *i* of every mask, 0-based as
    MAVLink's compass_id is. The slot, not the struct's own compass_id byte, names the compass:
    a ground station keys its per-compass display on compass_id and must see each compass once,
    whatever an absent compass's zeroed struct says. START's p1 may name compasses 0-2; a mask
    that is not an integer 0..255, or names compasses 3-7 (no NAV unit has them), is DENIED
    with nothing sent. p1 = 0 means "every compass the device calibrates": the union of the
    cal_mask bytes the device reports after the start, or compass 0 alone until it reports one.
    The cal_mask sent in MAG_CAL_PROGRESS and MAG_CAL_REPORT is this mask, not the device's byte:
    QGroundControl divides its progress bar by the number of bits in it, so it must match the
    compasses that will be reported. Every other field is the device's value as received.

Start, delay, restart
    START answers ACCEPTED, never IN_PROGRESS: QGroundControl treats any other answer to START
    as a failed start, and IN_PROGRESS promises a final COMMAND_ACK that nobody would send. With
    p4 > 0 the 0x01 goes out at command time + p4 (a negative or non-finite delay is 0); nothing
    is polled meanwhile, since the device is not calibrating yet, and 0xA1 frames that arrive in
    that wait are ignored like any other outside a calibration. Polls are anchored at the 0x01
    (the first one period after it) and never burst: a late tick sends one poll and skips the
    missed ones. A START while one waits or runs restarts cleanly: 0x02 first if a 0x01 went out,
    then the new calibration with all its counters reset. A START after a finished calibration
    discards a result that was never accepted, as ArduPilot's does. p5 (autoreboot) is ignored.

Stale answers, lost starts
    After every 0x01 a compass's 4 (success) or 5 (failed) counts only once the device has shown
    that compass at 1, 2 or 3 (waiting or running) in this attempt. A device answering a poll
    with the result of the previous calibration therefore cannot end the new one at once. A
    compass that goes from a final status back to 1-3 is taken to be retrying on the device.
    The device does not acknowledge 0x01, so a lost one (written before the serial port was
    open, or garbled on the line) shows only as a device that answers polls without starting:
    when it has answered but shown no compass of the mask waiting or running for
    START_RESEND_AFTER seconds since the latest 0x01, the 0x01 goes out again (not a new attempt).

Progress and reports
    Every 0xA1 while running gives one MAG_CAL_PROGRESS per compass in the mask whose report has
    not gone out. The reports of one attempt go out together when every compass in the mask has
    reached 4 or 5: the device has a single accept for all compasses, so only then is it known
    whether autosave sends the 0x03, and autosaved in each report is the truth rather than a
    promise. Exactly one report per compass per calibration. fitness, ofs, diag, offdiag,
    orientation_confidence and scale_factor are NaN (the device does not provide them, and 0
    would read as a perfect fit); old/new_orientation are 0. 6-10 (MAVLink's other failure
    codes) count as failures too; any other byte as "not finished".

Autosave (p3 = 1)
    When every compass in the mask has succeeded, the bridge sends 0x03 once, then the reports
    with autosaved = 1. If any compass failed (and there is no retry) nothing is sent and the
    successful compasses' reports say autosaved = 0: a single accept cannot save only some.

Retry (p2 = 1)
    As ArduPilot: a failed attempt sends no FAILED report and starts again. Since the device's
    0x01 restarts all its compasses, the retry waits until every compass in the mask has
    finished (a STATUSTEXT names each one that failed), then sends 0x01 at once (without p4's
    delay: the user is already waving the vehicle). Like ArduPilot, there is no retry limit;
    CANCEL ends it.

ACCEPT (p1 = mask, 0 = the calibration's mask)
    In order: DENIED when no calibration is there to accept (idle, cancelled), when p1 is not a
    valid mask or names a compass outside the calibration, or when a named compass failed for
    good. ACCEPTED with nothing sent when every named compass is already saved (by autosave or an
    earlier ACCEPT): ArduPilot's AP_Compass answers ACCEPTED for an already saved compass, and
    MAVProxy, which sends ACCEPT after every report even with autosave on, then prints no error
    and never causes a second 0x03. TEMPORARILY_REJECTED while waiting or running, since a 0x03
    now would cut short the compasses still calibrating. Otherwise (finished, every named compass
    succeeded, not saved yet) 0x03 and ACCEPTED; the single device accept saves every successful
    compass, so they are all marked saved. After a mixed result (some failed) the successful
    compasses can still be accepted by naming them.

CANCEL
    Always ACCEPTED and always sends 0x02, even when idle: QGroundControl probes with a CANCEL
    before it starts and needs ACCEPTED, 0x02 is harmless to an idle device, and it stops a
    calibration the bridge does not know about (one left running before the bridge restarted).
    p1 is ignored, since the device cancels all its compasses at once. A STATUSTEXT and the
    "cancelled" state follow only when something was cancelled: a calibration waiting or running,
    or a successful result awaiting acceptance (which is discarded, so a later ACCEPT is DENIED).

Bridge stopping
    :meth:`MagCalMachine.stop` (SIGTERM, SIGINT): a calibration waiting or running gets 0x02
    and a NOTICE, as a CANCEL would, since nothing would poll it or report its result. A
    finished result awaiting ACCEPT is left alone: the device is no longer calibrating.

Silent device
    No 0xA1 for config.timeout seconds since the 0x01 or the last 0xA1 ends the calibration as
    failed: polls stop, 0x02 goes out (a device whose answers are lost may still be calibrating
    and must not keep a result nobody will see), a FAILED MAG_CAL_REPORT for every compass in the
    mask, and an ERROR STATUSTEXT. Retry does not apply to a silent device.

STATUSTEXT
    At most 50 characters, none starting with "calibration" (QGroundControl's text-driven
    calibration screens react to such prefixes). INFO for start and save, NOTICE for success and
    cancel, WARNING for a compass that failed, ERROR for a silent device.

Known limit: a compass named in START that the device never calibrates (it stays at 0 while
answering every poll) keeps the calibration running until CANCEL, since the device gives no
sign of which compasses it has beyond cal_mask.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

from navbridge.core.output import Output
from navbridge.core.settings import MagcalSettings
from navbridge.core.state import CalibrationChanged, CalibrationCommand, CalibrationState
from navbridge.mavlink.dialect import MAVLinkMessage, mavlink
from navbridge.mavlink.statustext import ERROR, INFO, NOTICE, WARNING, statustext
from navbridge.nav.frames import CompassCalState, MagCalAction, MagCalStatus

COMPASS_SLOTS = 3  # an 0xA1 frame always carries three structs
_SLOT_BITS = (1 << COMPASS_SLOTS) - 1

# The device's cal_status values, which are MAVLink's MAG_CAL_STATUS.
_SUCCESS = mavlink.MAG_CAL_SUCCESS
_FAILED = mavlink.MAG_CAL_FAILED
_IN_PROGRESS = frozenset(
    (
        mavlink.MAG_CAL_WAITING_TO_START,
        mavlink.MAG_CAL_RUNNING_STEP_ONE,
        mavlink.MAG_CAL_RUNNING_STEP_TWO,
    )
)
# MAG_CAL_FAILED and the reasons ArduPilot added after it (orientation, radius, ...).
_FAILURES = frozenset(range(mavlink.MAG_CAL_FAILED, mavlink.MAG_CAL_FAILED_RESIDUALS_HIGH + 1))

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
DENIED = mavlink.MAV_RESULT_DENIED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED

START = mavlink.MAV_CMD_DO_START_MAG_CAL
ACCEPT = mavlink.MAV_CMD_DO_ACCEPT_MAG_CAL
CANCEL = mavlink.MAV_CMD_DO_CANCEL_MAG_CAL


_NAN = math.nan

# A tick this close before a deadline counts as at it, so that float rounding of
# start + k * period (1.2000000000000002 for 6 * 0.2) cannot push a poll to the next tick.
_EPSILON = 1e-6

# Seconds of answers without any compass of the mask starting before the 0x01 is sent again.
START_RESEND_AFTER = 2.0


def _due(now: float, deadline: float) -> bool:
    return now >= deadline - _EPSILON


class State(Enum):
    IDLE = "idle"  # no calibration since the bridge started
    WAITING = "waiting"  # START accepted, 0x01 not sent until p4's delay is over
    RUNNING = "running"  # 0x01 sent, polling
    SUCCESS = "success"  # every compass in the mask succeeded (saved or awaiting ACCEPT)
    FAILED = "failed"  # a compass failed without retry, or the device went silent
    CANCELLED = "cancelled"  # CANCEL ended a calibration or discarded its unsaved result


class Event(Enum):
    START_DELAYED = "start with a delay"
    START_NOW = "start without a delay"
    DELAY_ELAPSED = "the delay is over: 0x01"
    RETRY = "an attempt failed, retry asked: 0x01 again"
    ALL_SUCCEEDED = "every compass in the mask succeeded"
    SOME_FAILED = "every compass finished, at least one failed, no retry"
    TIMEOUT = "no 0xA1 for config.timeout seconds"
    CANCEL = "CANCEL with something to cancel"


# Every legal move. A pair that is not here is a bug in this module (the methods only fire
# events their state allows), so _fire raises instead of guessing.
TRANSITIONS: dict[tuple[State, Event], State] = {
    # START is legal anywhere: it restarts a running calibration and replaces a finished one.
    **{(s, Event.START_DELAYED): State.WAITING for s in State},
    **{(s, Event.START_NOW): State.RUNNING for s in State},
    (State.WAITING, Event.DELAY_ELAPSED): State.RUNNING,
    (State.WAITING, Event.CANCEL): State.CANCELLED,
    (State.RUNNING, Event.RETRY): State.RUNNING,
    (State.RUNNING, Event.ALL_SUCCEEDED): State.SUCCESS,
    (State.RUNNING, Event.SOME_FAILED): State.FAILED,
    (State.RUNNING, Event.TIMEOUT): State.FAILED,
    (State.RUNNING, Event.CANCEL): State.CANCELLED,
    # A result awaiting ACCEPT can be thrown away (all succeeded, or a mixed result).
    (State.SUCCESS, Event.CANCEL): State.CANCELLED,
    (State.FAILED, Event.CANCEL): State.CANCELLED,
}


@dataclass
class _Compass:
    """One compass of the calibration under way."""

    index: int
    status: CompassCalState | None = None  # the device's latest struct for it
    armed: bool = False  # seen waiting or running since the last 0x01
    result: int | None = None  # the final cal_status of this attempt
    report: dict[str, Any] | None = None  # the MAG_CAL_REPORT sent, once sent
    saved: bool = False

    def restart(self) -> None:
        self.armed = False
        self.result = None

    @property
    def succeeded(self) -> bool:
        return self.result == _SUCCESS

    @property
    def failed(self) -> bool:
        return self.result is not None and self.result != _SUCCESS


@dataclass
class _Calibration:
    """One START's worth of state; a new START makes a new one, so every counter resets."""

    requested_mask: int  # START's p1 (bits 0-2); 0: follow the device's cal_mask
    retry: bool
    autosave: bool
    start_at: float  # when the first 0x01 is due
    attempt: int = 0  # attempts started (a resent 0x01 is not a new one)
    device_mask: int = 0  # the device's cal_mask bits seen since the start
    heard: bool = False  # an 0xA1 since the start: a mask of 0 is known from then on
    started_at: float | None = None  # the attempt's 0x01, the anchor of its polls
    start_sent_at: float = 0.0  # the latest 0x01, resent or not
    starts_resent: int = 0
    last_heard: float = 0.0  # the latest 0x01 or 0xA1, for the timeout
    poll_index: int = 1  # the next poll is due at started_at + poll_index * period
    polls: int = 0
    compasses: list[_Compass] = field(
        default_factory=lambda: [_Compass(i) for i in range(COMPASS_SLOTS)]
    )

    @property
    def mask(self) -> int:
        return self.requested_mask or self.device_mask or 0b001

    def in_mask(self) -> list[_Compass]:
        return self.select(self.mask)

    def select(self, mask: int) -> list[_Compass]:
        return [c for c in self.compasses if mask & (1 << c.index)]


class MagCalMachine:
    """The bridge's side of MAVLink compass calibration. See the module docstring."""

    HANDLED: frozenset[int] = frozenset((START, ACCEPT, CANCEL))

    def __init__(self, config: MagcalSettings) -> None:
        self._period = 1.0 / config.poll_rate
        self._timeout = config.timeout
        self._state = State.IDLE
        self._cal: _Calibration | None = None
        self._device: MagCalStatus | None = None  # the latest 0xA1, calibrating or not
        self._device_at: float | None = None
        self._reports: dict[int, dict[str, Any]] = {}  # the latest report per compass, ever

    # Options a ground station may change (params.py); they apply from the next poll on.
    @property
    def poll_rate(self) -> float:
        return 1.0 / self._period

    @poll_rate.setter
    def poll_rate(self, hz: float) -> None:
        if not 0.0 < hz < math.inf:
            raise ValueError(f"poll rate {hz} is not > 0")
        self._period = 1.0 / hz

    @property
    def timeout(self) -> float:
        return self._timeout

    @timeout.setter
    def timeout(self, seconds: float) -> None:
        if not 0.0 < seconds < math.inf:
            raise ValueError(f"timeout {seconds} is not > 0")
        self._timeout = seconds

    @property
    def state(self) -> State:
        return self._state

    def _fire(self, event: Event) -> None:
        try:
            self._state = TRANSITIONS[self._state, event]
        except KeyError:
            raise RuntimeError(f"magcal: {event.name} is not legal in {self._state.name}") from None

    # -- inputs ------------------------------------------------------------------------------

    def command(
        self, command: int, params: Sequence[float], now: float, source: str = "mavlink"
    ) -> tuple[int, Output]:
        """Handle a MAG_CAL command (p1..p7) from ``source``; its MAV_RESULT and what it
        produced, a CalibrationChanged carrying the command and its result among it."""
        p = [float(x) for x in params[:7]]
        p += [0.0] * (7 - len(p))
        out = Output()
        if command == START:
            result = self._start(p, now, out)
        elif command == ACCEPT:
            result = self._accept(p, out)
        elif command == CANCEL:
            result = self._cancel(out)
        else:
            return UNSUPPORTED, out
        out.events.append(
            CalibrationChanged(self._state.value, CalibrationCommand(command, result, source))
        )
        return result, out

    def on_status(self, status: MagCalStatus, now: float) -> Output:
        """A 0xA1 frame from the device."""
        before = self._state
        out = self._on_status(status, now)
        return self._changed(before, out)

    def _changed(self, before: State, out: Output) -> Output:
        # What a ground station hears of the calibration is what its observers hear of.
        if out.messages or self._state is not before:
            out.events.append(CalibrationChanged(self._state.value))
        return out

    def _on_status(self, status: MagCalStatus, now: float) -> Output:
        self._device, self._device_at = status, now
        out = Output()
        cal = self._cal
        if self._state is not State.RUNNING or cal is None:
            return out
        cal.last_heard = now
        cal.heard = True
        if not cal.requested_mask:
            for struct in status.compasses:
                cal.device_mask |= struct.cal_mask & _SLOT_BITS
        mask = cal.mask
        for comp in cal.in_mask():
            struct = status.compasses[comp.index]
            comp.status = struct
            if struct.cal_status in _IN_PROGRESS:
                comp.armed = True
                comp.result = None
            elif comp.armed and (struct.cal_status == _SUCCESS or struct.cal_status in _FAILURES):
                comp.result = struct.cal_status
            out.messages.append(_progress(comp.index, mask, struct))
        if not any(c.armed for c in cal.in_mask()):
            if now - cal.start_sent_at >= START_RESEND_AFTER - _EPSILON:
                out.device.append(MagCalAction.START)
                cal.start_sent_at = now
                cal.starts_resent += 1
            return out  # nothing started, so nothing can have finished
        self._end_attempt(cal, now, out)
        return out

    def tick(self, now: float, unix_now: float, connected: bool, stats: object) -> Output:
        """The delayed 0x01, the polls and the timeout that are due at ``now`` (the other
        inputs are core/output.py's shape, of no use here)."""
        before = self._state
        return self._changed(before, self._tick(now))

    def _tick(self, now: float) -> Output:
        out = Output()
        cal = self._cal
        if cal is None:
            return out
        if self._state is State.WAITING and _due(now, cal.start_at):
            self._send_start(cal, now, out)
            self._fire(Event.DELAY_ELAPSED)
        elif self._state is State.RUNNING:
            if _due(now, cal.last_heard + self._timeout):
                self._time_out(cal, now, out)
            elif _due(now, self._next_poll(cal)):
                out.device.append(MagCalAction.QUERY)
                cal.polls += 1
                # One poll per tick; a late tick skips the polls it missed rather than bursting.
                cal.poll_index += 1
                while _due(now, self._next_poll(cal)):
                    cal.poll_index += 1
        return out

    def next_due(self, now: float) -> float | None:
        """When :meth:`tick` next has something to do; None when nothing is under way."""
        cal = self._cal
        if cal is None:
            return None
        if self._state is State.WAITING:
            return cal.start_at
        if self._state is State.RUNNING:
            return min(self._next_poll(cal), cal.last_heard + self._timeout)
        return None

    # -- commands ----------------------------------------------------------------------------

    def _start(self, p: list[float], now: float, out: Output) -> int:
        mask = _mask(p[0])
        if mask is None:
            return DENIED
        if self._state is State.RUNNING:
            # The device is calibrating: stop it before the new calibration's 0x01.
            out.device.append(MagCalAction.CANCEL)
        delay = p[3] if math.isfinite(p[3]) and p[3] > 0 else 0.0
        cal = _Calibration(mask, _flag(p[1]), _flag(p[2]), start_at=now + delay)
        self._cal = cal
        if delay > 0:
            out.messages.append(statustext(f"Compass calibration starts in {delay:g} s", INFO))
            self._fire(Event.START_DELAYED)
        else:
            self._send_start(cal, now, out)
            self._fire(Event.START_NOW)
        return ACCEPTED

    def _accept(self, p: list[float], out: Output) -> int:
        cal = self._cal
        requested = _mask(p[0])
        if cal is None or self._state in (State.IDLE, State.CANCELLED) or requested is None:
            return DENIED
        named = requested or cal.mask
        if named & ~cal.mask:
            return DENIED  # a compass this calibration does not cover
        compasses = cal.select(named)
        final = self._state in (State.SUCCESS, State.FAILED)
        if any(c.failed for c in compasses) and (final or not cal.retry):
            return DENIED  # a failure nothing will turn into a result
        if all(c.saved for c in compasses):
            return ACCEPTED  # already saved: as ArduPilot, and MAVProxy's ACCEPT after autosave
        if not final:
            return TEMPORARILY_REJECTED  # 0x03 now would cut short what is still calibrating
        if all(c.succeeded for c in compasses):
            self._save(cal, out)
            return ACCEPTED
        return DENIED

    def _cancel(self, out: Output) -> int:
        # Sent whatever the state: harmless when idle, and it stops a calibration the device
        # may be running without the bridge knowing (one from before a bridge restart).
        out.device.append(MagCalAction.CANCEL)
        if self._state in (State.WAITING, State.RUNNING) or self._awaiting_accept():
            self._fire(Event.CANCEL)
            out.messages.append(statustext("Compass calibration cancelled", NOTICE))
        return ACCEPTED

    def stop(self) -> Output:
        """The bridge is stopping: a calibration waiting or running is cancelled (0x02), since
        no one would be left to poll it, see its result or accept it. Nothing otherwise."""
        out = Output()
        if self._state in (State.WAITING, State.RUNNING):
            out.device.append(MagCalAction.CANCEL)
            self._fire(Event.CANCEL)
            out.messages.append(statustext("Compass calibration cancelled: bridge stops", NOTICE))
            out.events.append(CalibrationChanged(self._state.value))
        return out

    # -- steps -------------------------------------------------------------------------------

    def _send_start(self, cal: _Calibration, now: float, out: Output) -> None:
        cal.attempt += 1
        cal.started_at = now
        cal.start_sent_at = now
        cal.last_heard = now
        cal.poll_index = 1
        for comp in cal.compasses:
            comp.restart()
        out.device.append(MagCalAction.START)
        if cal.attempt == 1:
            out.messages.append(statustext("Compass calibration started", INFO))

    def _end_attempt(self, cal: _Calibration, now: float, out: Output) -> None:
        """Close the attempt once every compass in the mask has a final status."""
        compasses = cal.in_mask()
        if any(c.result is None for c in compasses):
            return
        failed = [c for c in compasses if c.failed]
        if failed and cal.retry:
            for comp in failed:
                out.messages.append(
                    statustext(f"Compass {comp.index} calibration failed, retrying", WARNING)
                )
            self._send_start(cal, now, out)
            self._fire(Event.RETRY)
            return
        if not failed and cal.autosave:
            self._save(cal, out, announce=False)
        for comp in compasses:
            self._report(cal, comp, comp.result or _FAILED, now, out)
        for comp in compasses:
            if comp.succeeded:
                out.messages.append(
                    statustext(f"Compass {comp.index} calibration succeeded", NOTICE)
                )
            else:
                out.messages.append(statustext(f"Compass {comp.index} calibration failed", WARNING))
        if failed:
            self._fire(Event.SOME_FAILED)
        elif cal.autosave:
            out.messages.append(statustext("Compass calibration saved", INFO))
            self._fire(Event.ALL_SUCCEEDED)
        else:
            out.messages.append(statustext("Compass calibrated: ACCEPT to save", INFO))
            self._fire(Event.ALL_SUCCEEDED)

    def _time_out(self, cal: _Calibration, now: float, out: Output) -> None:
        out.device.append(MagCalAction.CANCEL)
        for comp in cal.in_mask():
            if comp.report is None:
                # Even a compass that had succeeded: the 0x02 above discards its result.
                comp.result = _FAILED
                self._report(cal, comp, _FAILED, now, out)
        out.messages.append(statustext("Compass calibration failed: device silent", ERROR))
        self._fire(Event.TIMEOUT)

    def _save(self, cal: _Calibration, out: Output, announce: bool = True) -> None:
        # The device has one accept for all compasses: it saves every successful one.
        out.device.append(MagCalAction.ACCEPT)
        for comp in cal.in_mask():
            if comp.succeeded:
                comp.saved = True
        if announce:
            out.messages.append(statustext("Compass calibration saved", INFO))

    def _report(
        self, cal: _Calibration, comp: _Compass, cal_status: int, now: float, out: Output
    ) -> None:
        autosaved = int(comp.saved)
        out.messages.append(_report(comp.index, cal.mask, cal_status, autosaved))
        comp.report = {"cal_status": cal_status, "autosaved": autosaved, "at": now}
        self._reports[comp.index] = {"compass_id": comp.index, **comp.report}

    # -- queries -----------------------------------------------------------------------------

    def _awaiting_accept(self) -> bool:
        cal = self._cal
        if cal is None or self._state not in (State.SUCCESS, State.FAILED):
            return False
        return any(c.succeeded and not c.saved and c.report is not None for c in cal.in_mask())

    def _next_poll(self, cal: _Calibration) -> float:
        assert cal.started_at is not None
        # Multiplied from the anchor rather than summed, so the rate does not drift.
        return cal.started_at + cal.poll_index * self._period

    def snapshot(self) -> CalibrationState:
        return CalibrationState(self._state.value, self.summary)

    @property
    def summary(self) -> dict[str, Any]:
        """The calibration for status displays and MQTT; plain JSON values (None, not NaN)."""
        cal = self._cal
        summary: dict[str, Any] = {
            "state": self._state.value,
            "mask": None,
            "retry": None,
            "autosave": None,
            "saved": False,
            "attempt": 0,
            "polls": 0,
            "starts_resent": 0,
            "awaiting_accept": self._awaiting_accept(),
            "compasses": [],
            "reports": [self._reports[i] for i in sorted(self._reports)],
            "device": _device_summary(self._device),
            "device_at": self._device_at,
        }
        if cal is not None:
            # START's mask 0 is the device's to say: until its first 0xA1 neither the mask nor
            # the compasses are known, and a guess (compass 0) would read as the real thing.
            known = bool(cal.requested_mask) or cal.heard
            compasses = cal.in_mask() if known else []
            summary.update(
                mask=cal.mask if known else None,
                retry=cal.retry,
                autosave=cal.autosave,
                saved=bool(compasses) and all(c.saved for c in compasses),
                attempt=cal.attempt,
                polls=cal.polls,
                starts_resent=cal.starts_resent,
                compasses=[_compass_summary(c) for c in compasses],
            )
        return summary


# -- helpers ---------------------------------------------------------------------------------


def _mask(value: float) -> int | None:
    """A compass mask parameter as bits 0-2, or None when it is not one."""
    if not math.isfinite(value) or value != int(value) or not 0 <= value <= 255:
        return None
    mask = int(value)
    return None if mask & ~_SLOT_BITS else mask


def _flag(value: float) -> bool:
    return math.isfinite(value) and value != 0


def _progress(compass_id: int, mask: int, s: CompassCalState) -> MAVLinkMessage:
    return mavlink.MAVLink_mag_cal_progress_message(
        compass_id=compass_id,
        cal_mask=mask,
        cal_status=s.cal_status,
        attempt=s.attempt,
        completion_pct=s.completion_pct,
        completion_mask=list(s.completion_mask),
        direction_x=s.direction_x,
        direction_y=s.direction_y,
        direction_z=s.direction_z,
    )


def _report(compass_id: int, mask: int, cal_status: int, autosaved: int) -> MAVLinkMessage:
    # The device computes offsets and a fit but does not tell: NaN is "not known", where 0
    # would read as a perfect fit and zero offsets.
    return mavlink.MAVLink_mag_cal_report_message(
        compass_id=compass_id,
        cal_mask=mask,
        cal_status=cal_status,
        autosaved=autosaved,
        fitness=_NAN,
        ofs_x=_NAN,
        ofs_y=_NAN,
        ofs_z=_NAN,
        diag_x=_NAN,
        diag_y=_NAN,
        diag_z=_NAN,
        offdiag_x=_NAN,
        offdiag_y=_NAN,
        offdiag_z=_NAN,
        orientation_confidence=_NAN,
        old_orientation=0,
        new_orientation=0,
        scale_factor=_NAN,
    )


def _status_name(status: int) -> str | None:
    entry = mavlink.enums["MAG_CAL_STATUS"].get(status)
    return entry.name.removeprefix("MAG_CAL_").lower() if entry else None


def _compass_summary(comp: _Compass) -> dict[str, Any]:
    s = comp.status
    return {
        "id": comp.index,
        "status": None if s is None else s.cal_status,
        "status_name": None if s is None else _status_name(s.cal_status),
        "pct": None if s is None else s.completion_pct,
        "attempt": None if s is None else s.attempt,
        "result": None if comp.result is None else ("success" if comp.succeeded else "failed"),
        "saved": comp.saved,
        "report": comp.report,
    }


def _device_summary(status: MagCalStatus | None) -> list[dict[str, int]] | None:
    if status is None:
        return None
    return [
        {
            "compass_id": s.compass_id,
            "cal_mask": s.cal_mask,
            "cal_status": s.cal_status,
            "attempt": s.attempt,
            "pct": s.completion_pct,
        }
        for s in status.compasses
    ]
