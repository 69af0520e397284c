"""The bounded queue between the serial path and the broker. Pure: no I/O, no asyncio.

``put`` never blocks and never fails: when the queue is full the oldest message goes, and is
counted. A slow or absent broker therefore costs the serial → MAVLink path nothing but a deque
append, and when the broker comes back it gets the newest ``maxlen`` messages.
"""

from __future__ import annotations

from collections import deque
from typing import Generic, TypeVar

T = TypeVar("T")


class Outbox(Generic[T]):
    def __init__(self, maxlen: int) -> None:
        if maxlen < 1:
            raise ValueError(f"an outbox holds at least 1 message, not {maxlen}")
        self._items: deque[T] = deque(maxlen=maxlen)
        self.maxlen = maxlen
        self.dropped = 0  # oldest messages pushed out by newer ones
        self.accepted = 0

    def __len__(self) -> int:
        return len(self._items)

    def put(self, item: T) -> None:
        """Append ``item``, dropping (and counting) the oldest when full."""
        if len(self._items) == self.maxlen:
            self.dropped += 1  # the deque's maxlen discards the leftmost on append
        self._items.append(item)
        self.accepted += 1

    def get(self) -> T | None:
        """The oldest item, or None when empty."""
        return self._items.popleft() if self._items else None

    def put_back(self, item: T) -> None:
        """Return an item that could not be sent to the head, unless newer ones filled its
        place meanwhile (then it is the oldest and is dropped)."""
        if len(self._items) == self.maxlen:
            self.dropped += 1
            return
        self._items.appendleft(item)
