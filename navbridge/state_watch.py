"""The daemon's look at the state, about once a second at the scheduler's wake-ups: systemd's
STATUS= when its text changed, and the periodic summary line for the journal (docs/service.md).
The changes of the device's state are not found here: the core tells them as they come
(core/device_watch.py), and the daemon hands them to the observers.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

from navbridge.adapters.health import Health
from navbridge.adapters.notify import Notifier
from navbridge.core.state import Snapshot

log = logging.getLogger("navbridge")

# How often the state is looked at: STATUS= when its text changed ("silent for 12 s" moves on
# with the time, so a look, not an event).
HEALTH_INTERVAL = 1.0
# ... or up to this much sooner, so that it rides on a wake-up that comes for other work (the
# heartbeat's) instead of costing one of its own.
HEALTH_EARLY = 0.25


class StateWatch:
    """Every HEALTH_INTERVAL or so, when :meth:`run` is called: STATUS= when the state's text
    changed, the summary every ``summary_interval`` (0: never). ``snapshot`` is the state as of
    now."""

    def __init__(
        self,
        snapshot: Callable[[], Snapshot],
        health: Health,
        notifier: Notifier,
        summary_interval: float,
        now: float,
    ) -> None:
        self.snapshot = snapshot
        self.health = health
        self.notifier = notifier
        self.summary_interval = summary_interval
        first = snapshot()
        self.last_status = health.status_text(first)
        self.last_summary = now
        self.due = now + HEALTH_INTERVAL
        health.start(first)

    def run(self, now: float) -> None:
        if now < self.due - HEALTH_EARLY:
            return
        # From now, not from the slot: it follows the wake-ups it rides on.
        self.due = now + HEALTH_INTERVAL
        snapshot = self.snapshot()
        status = self.health.status_text(snapshot)
        if status != self.last_status:
            self.notifier.status(status)
            self.last_status = status
        if self.summary_interval and now - self.last_summary >= self.summary_interval:
            log.info("%s", self.health.summary_line(snapshot))
            self.last_summary = now
