"""Decimation of message streams to configured rates, without drift.

A :class:`RateLimiter` answers "send this message now?" for a stream of calls (one per device
frame, or one per ``tick``). The rate is in Hz; 0 means never and ``math.inf`` means every call.

It keeps an absolute schedule: each send books the next slot one period after the previous
*slot*, not after the previous call, so the error of one call's timing does not accumulate. A
200 Hz frame stream decimated to 10 Hz gives exactly 10 messages a second, not 9.x (which is
what "send when a period has elapsed since the last send" gives: each send lands up to one input
period late and the lateness adds up).

Jitter is tolerated by sending at the call nearest to each slot rather than at the first call
after it: a call up to half the interval since the previous call early (at most half a period)
takes the slot. So a 10 Hz stream decimated to 10 Hz sends every frame even when one arrives a
millisecond before its slot, while a 200 Hz stream stays within 2.5 ms of its slots. The
average rate is unaffected, since the schedule still advances by one period per send.

When calls stop for longer than a period (the device went silent), the schedule restarts at the
next call instead of bursting to catch up, and a clock that runs backwards by more than a
period restarts it as well.

A caller that is not called at a steady pace but wakes for the slots themselves asks
:meth:`next_due` when the next one is.
"""

from __future__ import annotations

import math

# How early a call may be and still take its slot: this fraction of the interval since the
# previous call, and never more than this fraction of the period.
EARLY_FRACTION = 0.5


class RateLimiter:
    """Decides, call by call, whether a message at ``rate_hz`` is due; see the module docstring."""

    __slots__ = ("_due", "_last", "_max_early", "_period", "always", "never", "rate_hz")

    def __init__(self, rate_hz: float) -> None:
        if not rate_hz >= 0:  # also rejects NaN
            raise ValueError(f"a rate must be >= 0 Hz, not {rate_hz}")
        self.rate_hz = rate_hz
        self.never = rate_hz == 0
        self.always = math.isinf(rate_hz)
        self._period = 0.0 if self.never or self.always else 1.0 / rate_hz
        self._max_early = self._period * EARLY_FRACTION
        self._due: float | None = None  # the next slot; None: the next call sends
        self._last = 0.0  # the previous call

    @property
    def period(self) -> float:
        """Seconds between sends; 0 for "every call" and "never"."""
        return self._period

    def ready(self, now: float) -> bool:
        """True if the message should be sent at ``now``; a True books the slot."""
        if self.always:
            return True
        if self.never:
            return False
        due = self._due
        period = self._period
        step = now - self._last
        self._last = now
        if due is not None:
            lag = now - due
            early = step * EARLY_FRACTION if 0.0 <= step < period else self._max_early
            if lag < -early:
                if lag >= -2.0 * period:
                    return False  # waiting for the slot
                # The clock went backwards: start over below.
            elif lag < period:
                self._due = due + period
                return True
        # First call, a gap longer than a period, or time running backwards.
        self._due = now + period
        return True

    def next_due(self, now: float) -> float | None:
        """The next slot, for a caller that chooses when to call (the daemon's periodic messages,
        which it wakes for): None for "never", ``now`` when the next call sends whenever it comes
        ("every call", or no schedule yet). Reads the schedule only; nothing is booked."""
        if self.never:
            return None
        due = self._due
        if self.always or due is None:
            return now
        return due

    def restart(self, now: float) -> None:
        """Book the next slot one period after ``now`` (a send made outside this schedule)."""
        if not (self.always or self.never):
            self._due = now + self._period

    def reset(self) -> None:
        """Forget the schedule: the next call to :meth:`ready` sends."""
        self._due = None
