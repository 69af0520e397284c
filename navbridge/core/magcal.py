"""Compass calibration: MAVLink's MAG_CAL commands on one side, the device's 0xCC/0xA1 on the
other. A sans-I/O state machine: it is handed commands, 0xA1 frames and the time, and returns
the MAVLink messages and the 0xCC actions to send; the daemon ticks it at ``next_due``. The
states and their moves are the one table ``TRANSITIONS``; what it answers and sends is
docs/mavlink-mapping.md, "Compass calibration"."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

from navbridge.core.magcal_messages import device_summary, progress, report, status_name
from navbridge.core.output import Output
from navbridge.core.settings import MagcalSettings
from navbridge.core.state import CalibrationChanged, CalibrationCommand, CalibrationState
from navbridge.mavlink.dialect import mavlink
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
            out.messages.append(progress(comp.index, mask, struct))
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
        out.messages.append(report(comp.index, cal.mask, cal_status, autosaved))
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
            "device": device_summary(self._device),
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


def _compass_summary(comp: _Compass) -> dict[str, Any]:
    s = comp.status
    return {
        "id": comp.index,
        "status": None if s is None else s.cal_status,
        "status_name": None if s is None else status_name(s.cal_status),
        "pct": None if s is None else s.completion_pct,
        "attempt": None if s is None else s.attempt,
        "result": None if comp.result is None else ("success" if comp.succeeded else "failed"),
        "saved": comp.saved,
        "report": comp.report,
        # The sphere's coverage for display (the web console draws it): the 80 sections'
        # completion bits as hex, and the body-frame direction the unit is pointed in.
        "completion_mask": None if s is None else s.completion_mask.hex(),
        "direction": None if s is None else _direction(s),
    }


def _direction(s: CompassCalState) -> list[float] | None:
    values = [s.direction_x, s.direction_y, s.direction_z]
    return values if all(math.isfinite(v) for v in values) else None
