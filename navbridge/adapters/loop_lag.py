"""How long the event loop was held: the longest pass of its callbacks between two polls.

The daemon's event loop is asyncio's selector loop with one change: its selector notes the time
when ``select()`` returns and when it is next called. In between the loop runs every callback
that was ready (a serial read, a datagram, a timer, a web request's step) and looks at no file
descriptor: a serial byte or a datagram that arrives meanwhile waits that long at most. So the
longest such pass bounds from above the longest any one callback held the loop, and is exactly
the longest the real-time path could have been kept waiting by the rest.

It also counts the polls that returned: the daemon's wake-ups (for a frame, a datagram, a timer),
which the kernel's context switches overstate (a tty wakes its reader's poll at every chunk, and
the poll goes back to sleep until VMIN bytes are in: docs/performance.md).

It costs two clock reads a pass and no wake-up of its own (a timer measuring its own lateness
would wake an idle daemon, and miss what falls between its ticks). The figures: the longest
pass in the last ``WINDOW`` to ``2 * WINDOW`` seconds (two buckets, the older dropped as the
window moves on), and the longest since :meth:`LoopLag.started` (the daemon up: start-up's
imports and file reads are not the bridge's running).
"""

from __future__ import annotations

import asyncio
import selectors
import time
from collections.abc import Callable
from typing import Any

from navbridge.core.state import LoopState

WINDOW = 10.0  # s


class LoopLag:
    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self._clock = clock
        self._woke: float | None = None  # when select() last returned; None while in it
        self._bucket_start = clock()
        self._current = 0.0  # the longest pass in the bucket since _bucket_start
        self._previous = 0.0  # in the bucket before it
        self.worst = 0.0  # the longest since started()
        self.wakeups = 0  # the polls that returned (the daemon's wake-ups): a counter

    def new_loop(self) -> asyncio.AbstractEventLoop:
        """An event loop measured by this (asyncio.Runner's ``loop_factory``)."""
        return asyncio.SelectorEventLoop(_TimedSelector(self))

    def started(self) -> None:
        """Only the passes from now on count."""
        self.worst = self._current = self._previous = 0.0
        self._bucket_start = self._clock()

    def recent(self) -> float:
        """The longest pass in the last WINDOW to 2 * WINDOW seconds (s)."""
        age = self._clock() - self._bucket_start
        if age >= 2 * WINDOW:
            return 0.0
        if age >= WINDOW:
            return self._current
        return max(self._current, self._previous)

    def state(self) -> LoopState:
        """Both figures, for the daemon's snapshot."""
        return LoopState(self.recent(), self.worst, self.wakeups)

    def polling(self) -> None:
        """The loop is about to poll: a pass of callbacks has ended."""
        woke = self._woke
        if woke is None:
            return
        now = self._clock()
        self._passed(now, now - woke)

    def _passed(self, now: float, held: float) -> None:
        """A pass that held the loop ``held`` s ended ``now``."""
        if now - self._bucket_start >= WINDOW:
            # One bucket on, or more after a long sleep (then the previous one is empty).
            stale = now - self._bucket_start >= 2 * WINDOW
            self._previous = 0.0 if stale else self._current
            self._current = 0.0
            self._bucket_start = now
        if held > self._current:
            self._current = held
        if held > self.worst:
            self.worst = held

    def woken(self) -> None:
        """The poll has returned: a pass begins."""
        self._woke = self._clock()


class _TimedSelector(selectors.DefaultSelector):
    """polling() and woken() around each select, inlined: a pass that sets no record and
    starts no bucket (nearly every one) costs the two clock reads and no call more."""

    def __init__(self, lag: LoopLag) -> None:
        super().__init__()
        self._lag = lag

    def select(self, timeout: float | None = None) -> list[tuple[Any, int]]:
        lag = self._lag
        clock = lag._clock
        woke = lag._woke
        if woke is not None:
            now = clock()
            held = now - woke
            if held > lag._current or now - lag._bucket_start >= WINDOW:
                lag._passed(now, held)
        try:
            return super().select(timeout)
        finally:
            lag._woke = clock()
            lag.wakeups += 1
