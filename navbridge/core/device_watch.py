"""The one place the device's changes are found: each the moment it comes, by one rule, told once.

What a frame brings (its state byte, redundancy byte, fix, the attitude base it is reported in)
and what a tick finds (the port opened or lost, the device silent, core/arrivals.py) is compared
here with what came before. Each change makes, together, its STATUSTEXT for the ground stations
(core/device_status.py, core/arrivals.py) and its event for the observers (core/state.py: the
journal, MQTT, the web console), so the two never disagree. HEARTBEAT's system_status and
SYS_STATUS's sensor health are read from the same state. No I/O and no clock: ``now`` is given.

The translator (core/translate.py) calls :meth:`DeviceWatch.see` only for a frame that differs
from the one before in something watched (a few comparisons per frame, there), and
:meth:`DeviceWatch.tick` at each tick.
"""

from __future__ import annotations

from collections.abc import Callable

from navbridge.core.arrivals import Silence
from navbridge.core.device_status import (
    attitude_news,
    fix_news,
    redundancy_news,
    sensor_health,
    state_news,
    system_status,
)
from navbridge.core.position import FIX_FOR_HOME
from navbridge.core.state import (
    OPEN,
    SILENT,
    STREAMING,
    WAITING,
    ActivityChanged,
    AttitudeBaseChanged,
    DeviceState,
    FixChanged,
)
from navbridge.mavlink.dialect import MAVLinkMessage
from navbridge.mavlink.dialect import mavlink as _ml
from navbridge.nav.frames import NavFrame


class DeviceWatch:
    """The device's state as the frames and ticks so far tell it, and the events of its changes
    (taken with :meth:`take`)."""

    __slots__ = (
        "_device_state",
        "activity",
        "base",
        "events",
        "fix",
        "frames",
        "redundancy",
        "silence",
        "silent",
        "state",
        "wanted",
    )

    def __init__(
        self, silent_timeout: float, boot_time: float, device_state: Callable[[], DeviceState]
    ) -> None:
        """``device_state``: the whole state as of now, which an ActivityChanged carries."""
        self._device_state = device_state
        self.silence = Silence(silent_timeout, boot_time)
        self.frames = 0  # NAV frames seen (the translator counts them)
        self.silent = False  # taken as silent (by a tick) and no frame since
        # WAITING, OPEN, STREAMING or SILENT as last told; None before the first look, which is
        # the baseline (no event).
        self.activity: str | None = None
        # The latest frame's: None before the first.
        self.state: int | None = None
        self.redundancy: int | None = None
        self.fix: int | None = None  # gps_status, undocumented values as 0
        self.base: str | None = None  # the attitude base ATTITUDE reported it in
        self.wanted: str | None = None  # the base asked for then (None: a new choice since)
        self.events: list[object] = []

    def take(self) -> list[object]:
        """The events since the last call, each told once."""
        events, self.events = self.events, []
        return events

    def current_activity(self) -> str:
        """WAITING, OPEN, STREAMING or SILENT, as of the latest frame or tick."""
        if not self.silence.connected:
            return WAITING
        if self.frames == 0:
            return OPEN
        return SILENT if self.silent else STREAMING

    def _look(self, at: int) -> None:
        """An ActivityChanged, when the activity changed, before the events from index ``at``
        (those of the frame or tick that changed it)."""
        activity = self.current_activity()
        before = self.activity
        if activity != before:
            self.activity = activity
            if before is not None:
                self.events.insert(at, ActivityChanged(before, activity, self._device_state()))

    def see(
        self,
        frame: NavFrame,
        fix: int,
        base: str,
        wanted: str,
        out: list[MAVLinkMessage],
    ) -> bool:
        """A frame that differs from the one before in something watched (or ends a silence):
        the STATUSTEXTs of its changes to ``out``, their events kept. True when the AHRS is
        re-initialising (its position is not one until the next fix)."""
        at = len(self.events)
        events = self.events
        if self.silent:
            self.silent = False
            self.silence.resume(out)
        reinitialising = False
        state = frame.state
        if state != self.state:
            previous, self.state = self.state, state
            reinitialising = state_news(previous, state, out, events)
        redundancy = frame.redundancy
        if redundancy != self.redundancy:
            previous, self.redundancy = self.redundancy, redundancy
            redundancy_news(previous, redundancy, out, events)
        if fix != self.fix:
            before_fix, self.fix = self.fix, fix
            if before_fix is not None:  # the first frame's is the baseline
                fix_news(before_fix, fix, out)
                events.append(FixChanged(before_fix, fix, frame.satellite_num))
        if base != self.base or wanted != self.wanted:
            before_base, before_wanted = self.base, self.wanted
            self.base, self.wanted = base, wanted
            attitude_news(before_base, before_wanted, base, wanted, out)
            events.append(AttitudeBaseChanged(before_base, base, wanted))
        self._look(at)
        return reinitialising

    def tick(
        self, now: float, connected: bool, last_frame_at: float | None, out: list[MAVLinkMessage]
    ) -> bool:
        """What a tick at ``now`` finds of the port and of silence (core/arrivals.py): its
        STATUSTEXTs to ``out``, the activity's change kept. True when the device is to be
        taken as silent from now on."""
        at = len(self.events)
        silent = self.silence.tick(now, connected, last_frame_at, self.frames > 0, out)
        if silent:
            self.silent = True
        self._look(at)
        return silent

    def system_status(self) -> int:
        """HEARTBEAT.system_status: CRITICAL also before the first frame, while the device is
        silent and while the port is lost."""
        state = self.state
        if state is None or self.current_activity() != STREAMING:
            return _ml.MAV_STATE_CRITICAL
        return system_status(state)

    def sensor_health(self) -> int:
        """SYS_STATUS's healthy sensors: none before the first frame, while the device is
        silent and while the port is lost."""
        state = self.state
        if state is None or self.current_activity() != STREAMING:
            return 0
        return sensor_health(state, (self.fix or 0) >= FIX_FOR_HOME)
