"""The device's compass calibration, as a pure function of the commands and the time.

After ``0x01`` start, every compass of the model goes through the statuses of MAVLink's
MAG_CAL_STATUS (which the 0xA1 struct mirrors): 1 waiting to start, 2 running step 1, 3 running
step 2, then 4 success once ``duration`` seconds have passed (each further compass takes a little
longer, as real ones do not finish together). ``fail_at_pct`` makes every compass fail (status 5)
when it reaches that percentage instead. ``0x02`` cancel returns to 0 not started; ``0x03`` accept
takes a successful result (and is ignored otherwise); ``0x04`` query is the only command that is
answered, with the three structs of a 0xA1 frame.

Nothing here reads a clock: every method takes the time ``t`` in seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

from navbridge.nav.frames import CompassCalState, MagCalAction, MagCalStatus

SLOTS = 3  # the 0xA1 frame always carries three structs
SECTIONS = 80  # completion_mask is 10 bytes: one bit per sphere section
_NO_SECTIONS = bytes(SECTIONS // 8)
# The order in which sections fill: 37 is coprime with 80, so this visits each once, scattered
# over the sphere as a hand-waved vehicle would cover it.
_SECTION_ORDER = tuple((i * 37) % SECTIONS for i in range(SECTIONS))

COMPASS_COUNT = {"NAV30": 1, "NAV40": 2, "NAV50": 3}


class CalStatus(IntEnum):
    """MAVLink's MAG_CAL_STATUS, which the device uses."""

    NOT_STARTED = 0
    WAITING_TO_START = 1
    RUNNING_STEP_ONE = 2
    RUNNING_STEP_TWO = 3
    SUCCESS = 4
    FAILED = 5


@dataclass(frozen=True, slots=True)
class CalibrationTiming:
    """How long a simulated calibration takes (the real one takes as long as the user waves)."""

    duration: float = 20.0  # s from the start command to compass 1's success
    waiting: float = 1.0  # s in "waiting to start" before step 1
    step_one_pct: int = 33  # completion at which step 1 gives way to step 2 (as ArduPilot's)
    spread: float = 0.1  # compass i takes (1 + spread * i) times as long
    turn_period: float = 4.0  # s per turn of the displayed direction vector

    def __post_init__(self) -> None:
        if not 0 <= self.waiting < self.duration:
            raise ValueError("calibration needs 0 <= waiting < duration")


def completion_mask(pct: int) -> bytes:
    """The 10-byte sphere-section mask of a calibration ``pct`` percent complete."""
    covered = round(SECTIONS * max(0, min(pct, 100)) / 100)
    if covered == 0:
        return _NO_SECTIONS
    mask = bytearray(SECTIONS // 8)
    for section in _SECTION_ORDER[:covered]:
        mask[section // 8] |= 1 << (section % 8)
    return bytes(mask)


class CompassCalibration:
    """The calibration state of a device with ``compass_count`` compasses (1 to 3)."""

    def __init__(
        self,
        compass_count: int,
        timing: CalibrationTiming | None = None,
        fail_at_pct: int | None = None,
    ) -> None:
        if not 1 <= compass_count <= SLOTS:
            raise ValueError(f"compass_count must be 1..{SLOTS}, not {compass_count}")
        if fail_at_pct is not None and not 0 <= fail_at_pct < 100:
            raise ValueError(f"fail_at_pct must be 0..99, not {fail_at_pct}")
        self.compass_count = compass_count
        self.timing = timing or CalibrationTiming()
        self.fail_at_pct = fail_at_pct
        self.started_at: float | None = None
        self.attempt = 0
        self.accepted = False  # a successful result has been accepted (and is in use)
        self.accepted_at: float | None = None

    def handle(self, action: int, t: float) -> MagCalStatus | None:
        """Act on one 0xCC command; the reply to send, if any (only a query has one)."""
        if action == MagCalAction.START:
            self.start(t)
        elif action == MagCalAction.CANCEL:
            self.cancel()
        elif action == MagCalAction.ACCEPT:
            self.accept(t)
        elif action == MagCalAction.QUERY:
            return self.status(t)
        # An unknown action is ignored, as a device that does not understand it would.
        return None

    def start(self, t: float) -> None:
        """Start (or restart) calibrating every compass."""
        self.started_at = t
        self.attempt = 1

    def cancel(self) -> None:
        self.started_at = None
        self.attempt = 0

    def accept(self, t: float) -> bool:
        """Take the result if every compass succeeded; whether it was taken."""
        states = self.compass_states(t)
        if self.started_at is None or any(s != CalStatus.SUCCESS for s, _ in states):
            return False
        self.accepted = True
        self.accepted_at = t
        return True

    @property
    def cal_mask(self) -> int:
        """The bits of the compasses being calibrated (0 when no calibration is under way)."""
        return 0 if self.started_at is None else (1 << self.compass_count) - 1

    def compass_states(self, t: float) -> list[tuple[CalStatus, int]]:
        """(status, completion percent) of each compass of the model at time ``t``."""
        states = []
        for i in range(self.compass_count):
            status, pct, _ = self._progress(i, t)
            states.append((status, pct))
        return states

    def status(self, t: float) -> MagCalStatus:
        """The three structs of the 0xA1 reply at time ``t``."""
        structs = []
        for i in range(SLOTS):
            if i >= self.compass_count or self.started_at is None:
                # Absent compasses, and all of them before a start: zero but for their id.
                structs.append(CompassCalState(0.0, 0.0, 0.0, i, 0, 0, 0, 0, _NO_SECTIONS))
                continue
            status, pct, direction = self._progress(i, t)
            structs.append(
                CompassCalState(
                    *direction,
                    compass_id=i,
                    cal_mask=self.cal_mask,
                    cal_status=int(status),
                    attempt=self.attempt,
                    completion_pct=pct,
                    completion_mask=completion_mask(pct),
                )
            )
        return MagCalStatus((structs[0], structs[1], structs[2]))

    def _progress(self, i: int, t: float) -> tuple[CalStatus, int, tuple[float, float, float]]:
        if self.started_at is None:
            return CalStatus.NOT_STARTED, 0, (0.0, 0.0, 0.0)
        tm = self.timing
        elapsed = t - self.started_at - tm.waiting
        if elapsed < 0:
            return CalStatus.WAITING_TO_START, 0, (0.0, 0.0, 1.0)
        running = (tm.duration - tm.waiting) * (1.0 + tm.spread * i)
        frac = min(elapsed / running, 1.0)
        pct = min(math.floor(100 * frac), 100)
        if self.fail_at_pct is not None and pct >= self.fail_at_pct:
            # The device gives up at that point: progress freezes where it failed.
            pct = self.fail_at_pct
            frac = pct / 100
            status = CalStatus.FAILED
        elif frac >= 1.0:
            status = CalStatus.SUCCESS
        elif pct < tm.step_one_pct:
            status = CalStatus.RUNNING_STEP_ONE
        else:
            status = CalStatus.RUNNING_STEP_TWO
        # The display vector spirals from the zenith to the nadir while turning about z.
        azimuth = math.tau * frac * running / tm.turn_period
        elevation = math.pi * frac
        direction = (
            math.sin(elevation) * math.cos(azimuth),
            math.sin(elevation) * math.sin(azimuth),
            math.cos(elevation),
        )
        return status, pct, direction
