"""The compass-calibration state machine alone: a fake clock (plain floats), real bytes, no I/O.

Every 0xA1 the machine sees is encoded with the device's encoder and decoded by the bridge's
FrameDecoder, and every message it produces is packed as MAVLink 2 and parsed back with pymavlink,
so the assertions read what the device sends and what a ground station receives.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from typing import Any

import pytest
from helpers import core
from hypothesis import given, settings
from hypothesis import strategies as st

from navbridge.config import MagcalConfig
from navbridge.core.magcal import TRANSITIONS, MagCalMachine, State
from navbridge.core.output import Output
from navbridge.mavlink.dialect import MAVLinkMessage, mavlink
from navbridge.nav.decoder import FrameDecoder
from navbridge.nav.encoder import encode_magcal_status
from navbridge.nav.frames import CompassCalState, MagCalAction, MagCalStatus

START = mavlink.MAV_CMD_DO_START_MAG_CAL
ACCEPT = mavlink.MAV_CMD_DO_ACCEPT_MAG_CAL
CANCEL = mavlink.MAV_CMD_DO_CANCEL_MAG_CAL
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED

NOT_STARTED, WAITING, STEP_ONE, STEP_TWO, SUCCESS, FAILED = range(6)

Q = MagCalAction.QUERY
S = MagCalAction.START
C = MagCalAction.CANCEL
A = MagCalAction.ACCEPT

DT = 0.05  # the daemon ticks at 20 Hz


# -- the device's bytes ----------------------------------------------------------------------


def compass(
    slot: int,
    status: int,
    pct: int = 0,
    *,
    attempt: int = 1,
    cal_mask: int = 0b001,
    direction: tuple[float, float, float] = (0.0, 0.0, 1.0),
) -> CompassCalState:
    sections = bytes((0xFF if 8 * (i + 1) <= pct * 0.8 else 0) for i in range(10))
    return CompassCalState(*direction, slot, cal_mask, status, attempt, pct, sections)


def absent(slot: int) -> CompassCalState:
    return CompassCalState(0.0, 0.0, 0.0, slot, 0, 0, 0, 0, bytes(10))


def wire(*states: CompassCalState) -> MagCalStatus:
    """The 0xA1 frame a device with these compasses sends, as the bridge decodes it."""
    by_slot = {s.compass_id: s for s in states}
    structs = tuple(by_slot.get(i, absent(i)) for i in range(3))
    frames = FrameDecoder().feed(encode_magcal_status(MagCalStatus(structs)))  # type: ignore[arg-type]
    assert len(frames) == 1 and isinstance(frames[0], MagCalStatus)
    return frames[0]


def single(status: int, pct: int = 0, attempt: int = 1) -> MagCalStatus:
    return wire(compass(0, status, pct, attempt=attempt))


def all_three(statuses: Sequence[int], pct: int = 50, attempt: int = 1) -> MagCalStatus:
    return wire(
        *(compass(i, s, pct, attempt=attempt, cal_mask=0b111) for i, s in enumerate(statuses))
    )


# -- what a ground station reads -------------------------------------------------------------

_SENDER = mavlink.MAVLink(None, 1, 1)
_RECEIVER = mavlink.MAVLink(None)


def received(messages: Sequence[MAVLinkMessage]) -> list[Any]:
    """Pack each message as the daemon does and parse it back as a ground station does."""
    parsed = []
    for msg in messages:
        got = _RECEIVER.parse_buffer(msg.pack(_SENDER))
        assert got is not None and len(got) == 1
        parsed.append(got[0])
    return parsed


def of_type(messages: Sequence[Any], name: str) -> list[Any]:
    return [m for m in messages if m.get_type() == name]


class Bench:
    """One machine, a fake clock, and everything it has produced, parsed."""

    def __init__(self, **config: float) -> None:
        self.m = MagCalMachine(core(magcal=MagcalConfig(**config)).magcal)
        self.now = 0.0
        self.messages: list[Any] = []
        self.device: list[MagCalAction] = []

    def _take(self, out: Output) -> Output:
        self.messages += received(out.messages)
        self.device += out.device
        return out

    def cmd(self, command: int, *params: float, at: float | None = None) -> tuple[int, Any]:
        if at is not None:
            self.now = at
        result, out = self.m.command(command, params + (0.0,) * (7 - len(params)), self.now)
        self._take(out)
        return result, out

    def status(self, status: MagCalStatus, at: float | None = None) -> Output:
        if at is not None:
            self.now = at
        return self._take(self.m.on_status(status, self.now))

    def tick(self, at: float) -> Output:
        self.now = at
        return self._take(self.m.tick(at, 0.0, True, None))

    def run(
        self, seconds: float, device: Callable[[float], MagCalStatus | None] | None = None
    ) -> int:
        """Tick at 20 Hz for ``seconds``; ``device(t)`` answers each poll (None: silence).

        Returns the number of polls sent."""
        polls = 0
        start = self.now
        steps = round(seconds / DT)
        for i in range(1, steps + 1):
            t = start + i * DT
            out = self.tick(t)
            for action in out.device:
                if action is Q:
                    polls += 1
                    answer = device(t) if device else None
                    if answer is not None:
                        self.status(answer, at=t + 0.01)
            self.now = t
        return polls

    def clear(self) -> None:
        self.messages.clear()
        self.device.clear()

    @property
    def state(self) -> str:
        return self.m.summary["state"]

    def reports(self) -> list[Any]:
        return of_type(self.messages, "MAG_CAL_REPORT")

    def progress(self) -> list[Any]:
        return of_type(self.messages, "MAG_CAL_PROGRESS")

    def texts(self) -> list[tuple[int, str]]:
        return [(m.severity, m.text) for m in of_type(self.messages, "STATUSTEXT")]


def succeed_after(t0: float, seconds: float, statuses: Callable[[int], MagCalStatus] = single):
    """A device whose compass runs for ``seconds`` after ``t0`` and then succeeds."""

    def device(t: float) -> MagCalStatus:
        elapsed = t - t0
        if elapsed < 0.5:
            return statuses(WAITING)
        if elapsed < seconds:
            return statuses(STEP_ONE if elapsed < seconds / 2 else STEP_TWO)
        return statuses(SUCCESS)

    return device


# -- start, delay, polls ---------------------------------------------------------------------


def test_start_with_delay_sends_start_exactly_at_the_delay() -> None:
    b = Bench()
    result, out = b.cmd(START, 0, 0, 0, 3, at=10.0)
    assert result == ACCEPTED
    assert out.device == []
    assert b.state == "waiting"
    assert b.m.next_due(b.now) == pytest.approx(13.0)
    assert b.texts() == [(mavlink.MAV_SEVERITY_INFO, "Compass calibration starts in 3 s")]
    b.clear()

    for t in (10.05, 11.0, 12.0, 12.95, 12.999):
        assert b.tick(t).device == []
    # A 0xA1 in the wait is not this calibration's: ignored.
    assert b.status(single(SUCCESS), at=12.999).messages == []

    assert b.tick(13.0).device == [S]
    assert b.state == "running"
    assert b.texts() == [(mavlink.MAV_SEVERITY_INFO, "Compass calibration started")]
    # The first poll is one period after the 0x01.
    assert b.m.next_due(b.now) == pytest.approx(13.2)
    assert b.tick(13.1).device == []
    assert b.tick(13.2).device == [Q]


def test_start_without_delay_sends_start_at_once() -> None:
    b = Bench()
    result, out = b.cmd(START, 1, 0, 1, 0)
    assert result == ACCEPTED
    assert out.device == [S]
    assert b.state == "running"


@pytest.mark.parametrize("delay", [-1.0, math.nan, math.inf])
def test_unusable_delay_means_none(delay: float) -> None:
    b = Bench()
    assert b.cmd(START, 0, 0, 0, delay)[1].device == [S]


@pytest.mark.parametrize(("rate", "expected"), [(5.0, 50), (2.0, 20), (10.0, 100)])
def test_polls_at_the_configured_rate(rate: float, expected: int) -> None:
    b = Bench(poll_rate=rate)
    b.cmd(START, 0, 0, 0, 0)
    # A device that answers every poll but never finishes, over 10.01 s of 20 Hz ticks.
    polls = b.run(10.0, lambda t: single(STEP_ONE, 10))
    polls += sum(a is Q for a in b.tick(b.now + 0.01).device)
    assert polls == expected
    assert b.m.summary["polls"] == expected


def test_a_late_tick_sends_one_poll_not_a_burst() -> None:
    b = Bench()
    b.cmd(START, 0, 0, 0, 0, at=0.0)
    assert b.tick(1.0).device == [Q]  # five were due; one goes out
    assert b.m.next_due(b.now) == pytest.approx(1.2)
    assert b.tick(1.1).device == []
    assert b.tick(1.2).device == [Q]


def test_next_due() -> None:
    b = Bench()
    assert b.m.next_due(b.now) is None
    b.cmd(START, 0, 0, 0, 2, at=5.0)
    assert b.m.next_due(b.now) == pytest.approx(7.0)
    b.tick(7.0)
    assert b.m.next_due(b.now) == pytest.approx(7.2)
    b.cmd(CANCEL)
    assert b.m.next_due(b.now) is None


# -- progress and reports --------------------------------------------------------------------


def test_progress_carries_the_device_values_for_each_compass_in_the_mask() -> None:
    b = Bench()
    b.cmd(START, 0b011, 0, 0, 0)
    status = wire(
        compass(0, STEP_ONE, 20, attempt=2, cal_mask=0b111, direction=(0.5, -0.25, 0.75)),
        compass(1, STEP_TWO, 45, attempt=1, cal_mask=0b111, direction=(1.0, 0.0, 0.0)),
        compass(2, STEP_ONE, 10, attempt=1, cal_mask=0b111),
    )
    b.status(status, at=0.3)
    progress = b.progress()
    assert [p.compass_id for p in progress] == [0, 1]
    p0, p1 = progress
    assert p0.cal_mask == p1.cal_mask == 0b011  # the calibration's mask, as QGC divides by it
    assert (p0.cal_status, p0.attempt, p0.completion_pct) == (STEP_ONE, 2, 20)
    assert (p1.cal_status, p1.attempt, p1.completion_pct) == (STEP_TWO, 1, 45)
    assert list(p0.completion_mask) == list(status.compasses[0].completion_mask)
    assert len(p0.completion_mask) == 10
    assert (p0.direction_x, p0.direction_y, p0.direction_z) == (0.5, -0.25, 0.75)
    assert (p1.direction_x, p1.direction_y, p1.direction_z) == (1.0, 0.0, 0.0)


def test_one_progress_per_status_frame() -> None:
    b = Bench()
    b.cmd(START, 0, 0, 0, 0)
    polls = b.run(3.0, lambda t: single(STEP_ONE, int(t * 10)))
    assert len(b.progress()) == polls == 15
    assert [p.completion_pct for p in b.progress()] == sorted(
        p.completion_pct for p in b.progress()
    )


def test_report_exactly_once_and_polls_stop() -> None:
    b = Bench()
    b.cmd(START, 0, 0, 0, 0)
    b.run(6.0, succeed_after(0.0, 4.0))
    reports = b.reports()
    assert len(reports) == 1
    r = reports[0]
    assert (r.compass_id, r.cal_mask, r.cal_status, r.autosaved) == (0, 1, SUCCESS, 0)
    # The device gives no fit or offsets: not invented.
    assert math.isnan(r.fitness) and math.isnan(r.ofs_x) and math.isnan(r.diag_z)
    assert b.state == "success"
    assert b.m.next_due(b.now) is None
    assert (mavlink.MAV_SEVERITY_NOTICE, "Compass 0 calibration succeeded") in b.texts()
    b.clear()
    # Further frames (the device repeating its result) change nothing; no more polls.
    assert b.status(single(SUCCESS, 100)).messages == []
    assert b.run(10.0, lambda t: single(SUCCESS, 100)) == 0
    assert b.device == [] and b.messages == []


def test_a_stale_result_from_before_the_start_does_not_end_it() -> None:
    b = Bench()
    b.cmd(START, 0, 0, 0, 0)
    # The device still shows the previous calibration's success, then starts.
    b.status(single(SUCCESS, 100), at=0.2)
    b.status(single(FAILED, 30), at=0.4)
    assert b.reports() == [] and b.state == "running"
    b.status(single(WAITING), at=0.6)
    b.status(single(SUCCESS, 100), at=0.8)
    assert [r.cal_status for r in b.reports()] == [SUCCESS]


def test_a_lost_start_is_sent_again() -> None:
    b = Bench()
    b.cmd(START, 0, 0, 1, 0, at=0.0)
    # The device answers, but never started: the 0x01 was lost (the port was not open yet).
    b.run(1.9, lambda t: single(NOT_STARTED))
    assert b.device.count(S) == 1
    b.run(0.2, lambda t: single(NOT_STARTED))
    assert b.device.count(S) == 2  # at the first answer 2 s after the 0x01
    b.run(1.8, lambda t: single(NOT_STARTED))
    assert b.device.count(S) == 2
    b.run(0.4, lambda t: single(SUCCESS, 100))  # an old result is no start either
    assert b.device.count(S) == 3
    summary = b.m.summary
    assert summary["attempt"] == 1 and summary["starts_resent"] == 2
    # Once it starts, no more.
    b.run(10.0, succeed_after(b.now, 4.0))
    assert b.device.count(S) == 3
    assert [(r.cal_status, r.autosaved) for r in b.reports()] == [(SUCCESS, 1)]


def test_failure_without_retry_reports_failed() -> None:
    b = Bench()
    b.cmd(START, 0, 0, 1, 0)
    b.status(single(STEP_ONE, 10), at=0.2)
    b.status(single(FAILED, 40), at=0.4)
    (r,) = b.reports()
    assert (r.cal_status, r.autosaved) == (FAILED, 0)
    assert A not in b.device
    assert (mavlink.MAV_SEVERITY_WARNING, "Compass 0 calibration failed") in b.texts()
    assert b.state == "failed"
    assert b.m.next_due(b.now) is None


@pytest.mark.parametrize("status", [6, 7, 10])
def test_ardupilot_failure_codes_are_failures(status: int) -> None:
    b = Bench()
    b.cmd(START, 0, 0, 0, 0)
    b.status(single(STEP_ONE), at=0.2)
    b.status(single(status), at=0.4)
    assert [r.cal_status for r in b.reports()] == [status]
    assert b.state == "failed"


# -- autosave, accept ------------------------------------------------------------------------


def test_autosave_sends_accept_once_and_reports_autosaved() -> None:
    b = Bench()
    b.cmd(START, 0, 0, 1, 0)
    b.run(8.0, succeed_after(0.0, 4.0))
    assert b.device.count(A) == 1
    assert b.device.index(A) > b.device.index(S)
    (r,) = b.reports()
    assert (r.cal_status, r.autosaved) == (SUCCESS, 1)
    assert b.m.summary["saved"] is True
    assert (mavlink.MAV_SEVERITY_INFO, "Compass calibration saved") in b.texts()


def test_accept_without_autosave() -> None:
    b = Bench()
    b.cmd(START, 0, 0, 0, 0)
    b.run(6.0, succeed_after(0.0, 4.0))
    assert b.reports()[0].autosaved == 0
    assert b.m.summary["awaiting_accept"] is True
    assert A not in b.device
    result, out = b.cmd(ACCEPT, 0)
    assert (result, out.device) == (ACCEPTED, [A])
    # Already accepted: ACCEPTED again, nothing sent a second time.
    result, out = b.cmd(ACCEPT, 1)
    assert (result, out.device) == (ACCEPTED, [])
    assert b.device.count(A) == 1
    assert b.m.summary["saved"] is True
    assert b.m.summary["awaiting_accept"] is False


def test_accept_rules() -> None:
    b = Bench()
    # Nothing ever ran.
    assert b.cmd(ACCEPT, 0)[0] == DENIED
    # Waiting for the delayed start, then running: not yet.
    b.cmd(START, 0, 0, 0, 5)
    assert b.cmd(ACCEPT, 0)[0] == TEMPORARILY_REJECTED
    b.tick(5.0)
    b.status(single(STEP_ONE, 50), at=5.2)
    assert b.cmd(ACCEPT, 0)[0] == TEMPORARILY_REJECTED
    assert b.cmd(ACCEPT, 1)[0] == TEMPORARILY_REJECTED
    # Not a mask, or a compass outside the calibration.
    for bad in (-1, 0.5, 256, math.nan, 0b010, 8):
        assert b.cmd(ACCEPT, bad)[0] == DENIED
    # Failed: nothing to accept.
    b.status(single(FAILED, 60), at=5.4)
    assert b.cmd(ACCEPT, 0)[0] == DENIED
    assert b.cmd(ACCEPT, 1)[0] == DENIED
    # Cancelled: nothing either.
    b.cmd(START, 0, 0, 0, 0)
    b.cmd(CANCEL)
    assert b.cmd(ACCEPT, 0)[0] == DENIED
    assert A not in b.device


def test_cancel_discards_a_result_awaiting_accept() -> None:
    b = Bench()
    b.cmd(START, 0, 0, 0, 0)
    b.run(6.0, succeed_after(0.0, 4.0))
    assert b.cmd(CANCEL)[0] == ACCEPTED
    assert b.state == "cancelled"
    assert b.cmd(ACCEPT, 0)[0] == DENIED
    assert A not in b.device


# -- retry -----------------------------------------------------------------------------------


def test_retry_restarts_without_a_failed_report() -> None:
    b = Bench()
    b.cmd(START, 0, 1, 1, 0)
    b.status(single(STEP_ONE, 10), at=0.2)
    b.clear()
    out = b.status(single(FAILED, 40), at=0.4)
    assert out.device == [S]
    assert b.reports() == []
    assert b.texts() == [(mavlink.MAV_SEVERITY_WARNING, "Compass 0 calibration failed, retrying")]
    assert b.state == "running"
    assert b.m.summary["attempt"] == 2
    # The next answer may still be the old failure: it must not trigger another retry.
    assert b.status(single(FAILED, 40), at=0.6).device == []
    # Polls go on, anchored at the new 0x01.
    assert b.m.next_due(b.now) == pytest.approx(0.6)
    b.status(single(STEP_ONE, 5, attempt=2), at=0.8)
    b.status(single(SUCCESS, 100, attempt=2), at=1.0)
    (r,) = b.reports()
    assert (r.cal_status, r.autosaved) == (SUCCESS, 1)
    assert b.device == [S, A]  # since the clear: the retry's 0x01, then autosave's 0x03


# -- cancel ----------------------------------------------------------------------------------


def test_cancel_mid_way() -> None:
    b = Bench()
    b.cmd(START, 0, 0, 1, 0)
    b.run(1.0, lambda t: single(STEP_ONE, 20))
    b.clear()
    result, out = b.cmd(CANCEL, 0)
    assert (result, out.device) == (ACCEPTED, [C])
    assert b.state == "cancelled"
    assert b.texts() == [(mavlink.MAV_SEVERITY_NOTICE, "Compass calibration cancelled")]
    assert b.m.next_due(b.now) is None
    b.clear()
    # No more polls, and late answers are ignored.
    assert b.run(10.0, lambda t: single(SUCCESS, 100)) == 0
    assert b.status(single(SUCCESS, 100)).messages == []
    assert b.reports() == [] and b.device == []


def test_cancel_while_waiting_for_the_delay() -> None:
    b = Bench()
    b.cmd(START, 0, 0, 0, 5)
    assert b.cmd(CANCEL)[0] == ACCEPTED
    assert b.state == "cancelled"
    assert b.run(10.0) == 0
    assert S not in b.device


def test_cancel_when_idle_is_accepted_and_harmless() -> None:
    b = Bench()
    result, out = b.cmd(CANCEL, 0)
    assert result == ACCEPTED
    assert out.device == [C]  # harmless to an idle device
    assert out.messages == []  # nothing was cancelled: no text
    assert b.state == "idle"


# -- the silent device -----------------------------------------------------------------------


def test_silent_device_fails_after_the_timeout() -> None:
    b = Bench()
    b.cmd(START, 0b011, 0, 1, 0, at=100.0)
    b.run(
        2.0,
        lambda t: wire(compass(0, STEP_ONE, 10, cal_mask=3), compass(1, STEP_ONE, 5, cal_mask=3)),
    )
    last_heard = b.m.summary["device_at"]
    assert last_heard == pytest.approx(102.01)
    b.clear()
    b.run(4.99)  # polls go on unanswered; 5 s since the last 0xA1 at 102.01 is 107.01
    assert b.reports() == [] and b.state == "running"
    b.clear()
    out = b.tick(107.05)
    assert C in out.device and Q not in out.device
    reports = b.reports()
    assert [(r.compass_id, r.cal_status, r.autosaved) for r in reports] == [
        (0, FAILED, 0),
        (1, FAILED, 0),
    ]
    assert b.texts() == [(mavlink.MAV_SEVERITY_ERROR, "Compass calibration failed: device silent")]
    assert b.state == "failed"
    assert b.m.next_due(b.now) is None
    b.clear()
    assert b.run(10.0) == 0
    assert b.cmd(ACCEPT, 0)[0] == DENIED


def test_device_silent_from_the_start() -> None:
    b = Bench(timeout=2.0)
    b.cmd(START, 0, 0, 0, 1, at=0.0)
    assert b.m.next_due(b.now) == pytest.approx(1.0)
    b.run(2.95)  # the 0x01 at 1.0; nothing heard by 2.95
    assert b.state == "running"
    b.run(0.05)
    assert b.state == "failed"
    assert [r.cal_status for r in b.reports()] == [FAILED]


def test_retry_does_not_apply_to_a_silent_device() -> None:
    b = Bench()
    b.cmd(START, 0, 1, 0, 0)
    b.run(6.0)
    assert b.state == "failed"
    assert b.device.count(S) == 1


# -- restart ---------------------------------------------------------------------------------


def test_start_while_running_restarts_cleanly() -> None:
    b = Bench()
    b.cmd(START, 0, 1, 1, 0)
    b.status(single(STEP_ONE, 10), at=0.2)
    b.status(single(FAILED, 40), at=0.4)  # a retry: attempt 2
    b.status(single(STEP_TWO, 70, attempt=2), at=0.6)
    assert b.m.summary["attempt"] == 2
    b.clear()
    result, out = b.cmd(START, 0, 0, 0, 0, at=1.0)
    assert result == ACCEPTED
    assert out.device == [C, S]  # stop the device's run, then start anew
    summary = b.m.summary
    assert summary["attempt"] == 1 and summary["polls"] == 0
    assert summary["retry"] is False and summary["autosave"] is False
    # The old run's statuses do not count for the new one until the device restarts.
    b.status(single(SUCCESS, 100, attempt=2), at=1.2)
    assert b.reports() == []
    b.status(single(WAITING), at=1.4)
    b.status(single(SUCCESS, 100), at=1.6)
    (r,) = b.reports()
    assert (r.cal_status, r.autosaved) == (SUCCESS, 0)
    assert A not in b.device


def test_start_while_waiting_does_not_cancel_what_never_started() -> None:
    b = Bench()
    b.cmd(START, 0, 0, 0, 5)
    result, out = b.cmd(START, 0, 0, 0, 0, at=1.0)
    assert (result, out.device) == (ACCEPTED, [S])


@pytest.mark.parametrize("mask", [-1, 0.5, 256, math.nan, math.inf, 8, 0xFF])
def test_start_with_an_invalid_mask_is_denied(mask: float) -> None:
    b = Bench()
    b.cmd(START, 0, 0, 0, 0)
    b.clear()
    result, out = b.cmd(START, mask)
    assert result == DENIED
    assert out.device == [] and out.messages == []
    assert b.state == "running"


def test_unknown_command_is_unsupported() -> None:
    b = Bench()
    result, out = b.cmd(mavlink.MAV_CMD_PREFLIGHT_CALIBRATION)
    assert result == mavlink.MAV_RESULT_UNSUPPORTED
    assert out.device == [] and out.messages == []
    assert frozenset({42424, 42425, 42426}) == MagCalMachine.HANDLED


# -- several compasses -----------------------------------------------------------------------


def nav50(t0: float, durations: Sequence[float], fail: Sequence[bool] = (False,) * 3):
    """A NAV50: three compasses, each finishing after its own duration."""

    def device(t: float) -> MagCalStatus:
        states = []
        for i, d in enumerate(durations):
            elapsed = t - t0
            if elapsed < 0.5:
                s, pct = WAITING, 0
            elif elapsed < d:
                s, pct = STEP_ONE, int(100 * elapsed / d)
            else:
                s, pct = (FAILED, 60) if fail[i] else (SUCCESS, 100)
            states.append(compass(i, s, pct, cal_mask=0b111))
        return wire(*states)

    return device


def test_nav50_mask_zero_follows_the_device() -> None:
    b = Bench()
    b.cmd(START, 0, 0, 1, 0)
    # Not known until the device says: no guess (compass 0) that reads as the real thing.
    assert (b.m.summary["mask"], b.m.summary["compasses"]) == (None, [])
    b.run(3.0, nav50(0.0, (4.0, 5.0, 6.0)))
    assert b.m.summary["mask"] == 0b111
    # Three progress messages per frame, each compass once.
    ids = [p.compass_id for p in b.progress()]
    assert ids[:6] == [0, 1, 2, 0, 1, 2]
    assert {p.cal_mask for p in b.progress()} == {0b111}
    # Compass 0 finishes at 4 s, but the reports wait for the last one at 6 s.
    b.run(2.5, nav50(0.0, (4.0, 5.0, 6.0)))
    assert b.reports() == [] and A not in b.device
    b.run(2.0, nav50(0.0, (4.0, 5.0, 6.0)))
    reports = b.reports()
    assert [(r.compass_id, r.cal_mask, r.cal_status, r.autosaved) for r in reports] == [
        (0, 7, SUCCESS, 1),
        (1, 7, SUCCESS, 1),
        (2, 7, SUCCESS, 1),
    ]
    assert b.device.count(A) == 1
    assert [t for _, t in b.texts() if "succeeded" in t] == [
        "Compass 0 calibration succeeded",
        "Compass 1 calibration succeeded",
        "Compass 2 calibration succeeded",
    ]
    assert b.state == "success"
    assert [c["result"] for c in b.m.summary["compasses"]] == ["success"] * 3


def test_nav50_explicit_mask_reports_only_those() -> None:
    b = Bench()
    b.cmd(START, 0b101, 0, 1, 0)
    b.run(8.0, nav50(0.0, (4.0, 9.0, 6.0)))  # compass 1 is not asked for and never finishes
    assert {p.compass_id for p in b.progress()} == {0, 2}
    assert [r.compass_id for r in b.reports()] == [0, 2]
    assert b.device.count(A) == 1


def test_mask_zero_with_an_unknown_device_mask_is_compass_zero() -> None:
    b = Bench()
    b.cmd(START, 0, 0, 0, 0)
    b.status(wire(compass(0, STEP_ONE, cal_mask=0)), at=0.2)
    b.status(wire(compass(0, SUCCESS, 100, cal_mask=0)), at=0.4)
    assert [(r.compass_id, r.cal_mask) for r in b.reports()] == [(0, 1)]


def test_nav40_mixed_result_saves_nothing_by_itself() -> None:
    b = Bench()
    b.cmd(START, 0b011, 0, 1, 0)
    b.status(wire(compass(0, STEP_ONE, cal_mask=3), compass(1, STEP_ONE, cal_mask=3)), at=0.2)
    b.status(wire(compass(0, SUCCESS, 100, cal_mask=3), compass(1, FAILED, 50, cal_mask=3)), 0.4)
    assert [(r.compass_id, r.cal_status, r.autosaved) for r in b.reports()] == [
        (0, SUCCESS, 0),
        (1, FAILED, 0),
    ]
    assert A not in b.device
    assert b.state == "failed"
    assert b.m.summary["awaiting_accept"] is True
    # The failed one cannot be accepted, nor "all"; the successful one can, once.
    assert b.cmd(ACCEPT, 0b010)[0] == DENIED
    assert b.cmd(ACCEPT, 0)[0] == DENIED
    result, out = b.cmd(ACCEPT, 0b001)
    assert (result, out.device) == (ACCEPTED, [A])
    result, out = b.cmd(ACCEPT, 0b001)
    assert (result, out.device) == (ACCEPTED, [])
    assert b.device.count(A) == 1
    assert b.m.summary["awaiting_accept"] is False


def test_nav50_retry_waits_for_every_compass_then_restarts_all() -> None:
    b = Bench()
    b.cmd(START, 0, 1, 1, 0)
    b.status(all_three((STEP_ONE, STEP_ONE, STEP_ONE)), at=0.2)
    # Compass 1 fails while 0 and 2 still run: no restart yet, it would cut them short.
    assert b.status(all_three((STEP_TWO, FAILED, STEP_TWO)), at=0.4).device == []
    assert b.cmd(ACCEPT, 0)[0] == TEMPORARILY_REJECTED
    out = b.status(all_three((SUCCESS, FAILED, SUCCESS)), at=0.6)
    assert out.device == [S]
    assert b.reports() == []
    b.status(all_three((STEP_ONE, STEP_ONE, STEP_ONE), attempt=2), at=0.8)
    b.status(all_three((SUCCESS, SUCCESS, SUCCESS), attempt=2), at=1.0)
    assert [(r.compass_id, r.cal_status, r.autosaved) for r in b.reports()] == [
        (0, SUCCESS, 1),
        (1, SUCCESS, 1),
        (2, SUCCESS, 1),
    ]
    assert b.device.count(A) == 1


# -- ground stations' sequences --------------------------------------------------------------


def mavproxy_session(b: Bench, device: Callable[[float], MagCalStatus], seconds: float) -> list:
    """MAVProxy's `magcal start`: autosave=1, then ACCEPT(1 << id) after every report."""
    assert b.cmd(START, 0, 0, 1, 0, 0, 0, 0)[0] == ACCEPTED
    answers = []
    seen = 0
    for _ in range(round(seconds / DT)):
        b.run(DT, device)
        for r in b.reports()[seen:]:
            answers.append(b.cmd(ACCEPT, 1 << r.compass_id, 0, 0, 0, 0, 0, 0))
        seen = len(b.reports())
    return answers


def test_mavproxy_sequence_success() -> None:
    b = Bench()
    answers = mavproxy_session(b, succeed_after(0.0, 4.0), 8.0)
    assert [(result, out.device) for result, out in answers] == [(ACCEPTED, [])]
    assert b.device.count(A) == 1
    assert b.reports()[0].autosaved == 1


def test_mavproxy_sequence_failure() -> None:
    b = Bench()

    def failing(t: float) -> MagCalStatus:
        return single(STEP_ONE, 30) if t < 2.0 else single(FAILED, 30)

    answers = mavproxy_session(b, failing, 5.0)
    assert [(result, out.device) for result, out in answers] == [(DENIED, [])]
    assert A not in b.device
    assert b.state == "failed"


def test_mavproxy_sequence_nav50() -> None:
    b = Bench()
    answers = mavproxy_session(b, nav50(0.0, (3.0, 4.0, 5.0)), 8.0)
    assert [(result, out.device) for result, out in answers] == [(ACCEPTED, [])] * 3
    assert b.device.count(A) == 1


def test_qgroundcontrol_sequence() -> None:
    b = Bench()
    # QGC probes for onboard calibration with a CANCEL, and needs it ACCEPTED.
    result, _ = b.cmd(CANCEL, 0, 0, 0, 0, 0, 0, 0)
    assert result == ACCEPTED
    assert b.state == "idle"
    # Then START with the mask of its compasses, no retry, autosave, no delay; never ACCEPT.
    assert b.cmd(START, 0b001, 0, 1, 0, 0, 0, 0)[0] == ACCEPTED
    b.run(10.0, succeed_after(0.0, 6.0))
    progress = b.progress()
    assert progress and all(p.cal_mask == 1 and p.compass_id == 0 for p in progress)
    (r,) = b.reports()
    assert (r.compass_id, r.cal_status, r.autosaved) == (0, SUCCESS, 1)
    assert b.device == [C, S, *[Q] * b.m.summary["polls"], A]
    assert b.state == "success" and b.m.summary["saved"] is True
    # No text starts with "calibration": QGC's text-driven screens react to that prefix.
    assert not any(t.lower().startswith("calibration") for _, t in b.texts())


# -- summary ---------------------------------------------------------------------------------


def test_status_when_idle_is_ignored_but_remembered() -> None:
    b = Bench()
    out = b.status(all_three((SUCCESS, SUCCESS, FAILED), pct=100), at=3.0)
    assert out.messages == [] and out.device == []
    summary = b.m.summary
    assert summary["state"] == "idle"
    assert summary["device_at"] == 3.0
    assert [d["cal_status"] for d in summary["device"]] == [SUCCESS, SUCCESS, FAILED]


def test_summary_is_plain_json() -> None:
    b = Bench()
    assert json.loads(json.dumps(b.m.summary, allow_nan=False))["state"] == "idle"
    b.cmd(START, 0b011, 0, 1, 0)
    b.status(wire(compass(0, STEP_ONE, 30, cal_mask=3), compass(1, STEP_TWO, 60, cal_mask=3)))
    summary = json.loads(json.dumps(b.m.summary, allow_nan=False))
    assert summary["state"] == "running"
    assert summary["mask"] == 3 and summary["autosave"] is True and summary["attempt"] == 1
    assert [(c["id"], c["status_name"], c["pct"]) for c in summary["compasses"]] == [
        (0, "running_step_one", 30),
        (1, "running_step_two", 60),
    ]
    b.status(wire(compass(0, SUCCESS, 100, cal_mask=3), compass(1, SUCCESS, 100, cal_mask=3)))
    summary = json.loads(json.dumps(b.m.summary, allow_nan=False))
    assert summary["state"] == "success"
    assert [(r["compass_id"], r["cal_status"], r["autosaved"]) for r in summary["reports"]] == [
        (0, SUCCESS, 1),
        (1, SUCCESS, 1),
    ]


def test_every_state_has_a_name_in_the_summary() -> None:
    assert {s.value for s in State} == {
        "idle",
        "waiting",
        "running",
        "success",
        "failed",
        "cancelled",
    }
    # START leaves every state; every target is a state.
    assert {s for s, _ in TRANSITIONS} == set(State)
    assert set(TRANSITIONS.values()) <= set(State)


# -- anything goes ---------------------------------------------------------------------------

_statuses = st.builds(
    lambda s, pct, mask: wire(*(compass(i, s[i], pct, cal_mask=mask) for i in range(3))),
    st.tuples(*[st.integers(0, 12)] * 3),
    st.integers(0, 100),
    st.integers(0, 255),
)
_params = st.lists(
    st.one_of(st.sampled_from([0.0, 1.0, 2.0, 3.0, 7.0, -1.0, 0.5, math.nan]), st.floats()),
    min_size=7,
    max_size=7,
)
_steps = st.lists(
    st.one_of(
        st.tuples(st.just("cmd"), st.sampled_from([START, ACCEPT, CANCEL]), _params),
        st.tuples(st.just("status"), _statuses),
        st.tuples(st.just("tick"), st.floats(0.0, 3.0)),
    ),
    max_size=40,
)


@settings(max_examples=150, deadline=None)
@given(_steps)
def test_no_sequence_breaks_it(steps: list[tuple[Any, ...]]) -> None:
    """Whatever the ground station and the device do: no exception, every message packs, at
    most one report per compass and one 0x03 per calibration."""
    m = MagCalMachine(core().magcal)
    now = 0.0
    reports: dict[int, int] = {}
    accepts = 0
    for step in steps:
        if step[0] == "cmd":
            result, out = m.command(step[1], step[2], now)
            assert result in (ACCEPTED, DENIED, TEMPORARILY_REJECTED)
            if step[1] == START and result == ACCEPTED:
                reports, accepts = {}, 0
        elif step[0] == "status":
            out = m.on_status(step[1], now)
        else:
            now += step[1]
            out = m.tick(now, 0.0, True, None)
        for msg in received(out.messages):
            if msg.get_type() == "MAG_CAL_REPORT":
                reports[msg.compass_id] = reports.get(msg.compass_id, 0) + 1
            if msg.get_type() == "STATUSTEXT":
                assert len(msg.text) <= 50
        accepts += out.device.count(A)
        assert all(n == 1 for n in reports.values())
        assert accepts <= 1
        json.dumps(m.summary, allow_nan=False)
        deadline = m.next_due(now)
        assert deadline is None or math.isfinite(deadline)
