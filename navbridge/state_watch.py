"""The daemon's look at the device's state, about once a second at the scheduler's wake-ups: the
events of what changed since the last look (core/state.py) to every observer, systemd's STATUS=
when its text changed, and the periodic summary line for the journal (docs/service.md).
"""

from __future__ import annotations

import logging
from collections.abc import Callable

from navbridge.adapters.health import Health
from navbridge.adapters.notify import Notifier
from navbridge.core.output import Output
from navbridge.core.state import Snapshot, StateTracker

log = logging.getLogger("navbridge")

# How often the state is looked at: STATUS= when it changed, a log line per change of state.
HEALTH_INTERVAL = 1.0
# ... or up to this much sooner, so that it rides on a wake-up that comes for other work (the
# heartbeat's) instead of costing one of its own.
HEALTH_EARLY = 0.25


class StateWatch:
    """Every HEALTH_INTERVAL or so, when :meth:`run` is called: the state's changes as events,
    STATUS= when the state's text changed, the summary every ``summary_interval`` (0: never).

    ``snapshot`` is the state as of now, ``apply`` hands an Output to the daemon (which tells
    the observers its events): the watch sees nothing else of it.
    """

    def __init__(
        self,
        snapshot: Callable[[], Snapshot],
        apply: Callable[[Output], object],
        health: Health,
        notifier: Notifier,
        summary_interval: float,
        now: float,
    ) -> None:
        self.snapshot = snapshot
        self.apply = apply
        self.health = health
        self.notifier = notifier
        self.summary_interval = summary_interval
        first = snapshot()
        self.last_status = health.status_text(first)
        self.last_summary = now
        self.due = now + HEALTH_INTERVAL
        health.start(first)
        self.tracker = StateTracker()
        self.tracker.update(first)  # the state to compare with; startup is logged elsewhere

    def run(self, now: float) -> None:
        if now < self.due - HEALTH_EARLY:
            return
        # From now, not from the slot: it follows the wake-ups it rides on.
        self.due = now + HEALTH_INTERVAL
        snapshot = self.snapshot()
        self.apply(Output(events=self.tracker.update(snapshot)))
        status = self.health.status_text(snapshot)
        if status != self.last_status:
            self.notifier.status(status)
            self.last_status = status
        if self.summary_interval and now - self.last_summary >= self.summary_interval:
            log.info("%s", self.health.summary_line(snapshot))
            self.last_summary = now
