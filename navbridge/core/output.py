"""The one shape of every sans-I/O part: inputs and ``now`` in, an :class:`Output` out.

Every part has ``tick(now, unix_now, connected, stats) -> Output`` for what the passage of time
brings (a part ignores the inputs it has no use for) and ``next_due(now) -> float | None`` for
when it next has something to do (None: nothing until an event). The daemon applies an Output
in one place: the device's commands first, then the events to observers, then the messages,
then the frames to the observers.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from navbridge.core.state import TranslatedFrame
    from navbridge.mavlink.dialect import Message
    from navbridge.nav.decoder import DecoderStats
    from navbridge.nav.frames import MagCalAction


@dataclass(slots=True, init=False)
class Output:
    """What one call produced, each list in order."""

    messages: list[Message]
    """MAVLink for every endpoint: pymavlink messages, or Fields (mavlink/dialect.py)."""
    device: list[MagCalAction]
    """0xCC actions for the device."""
    events: list[Any]
    """For the observers: the events of core/state.py, the line watch's notes."""
    frames: list[TranslatedFrame]
    """The frames translated, each with whether its position is one, for every observer (MQTT
    and the web console want them): after the messages, which they never delay."""
    frames_at: tuple[float, float]
    """When ``frames`` were read: (now, unix_now)."""

    # Written out: one is made for every frame, and dataclass's default factories cost a call
    # each where a list display costs none.
    def __init__(
        self,
        messages: list[Message] | None = None,
        device: list[MagCalAction] | None = None,
        events: list[Any] | None = None,
        frames: list[TranslatedFrame] | None = None,
    ) -> None:
        self.messages = [] if messages is None else messages
        self.device = [] if device is None else device
        self.events = [] if events is None else events
        self.frames = [] if frames is None else frames
        self.frames_at = (0.0, 0.0)

    def __bool__(self) -> bool:
        return bool(self.messages or self.device or self.events or self.frames)

    def extend(self, other: Output) -> None:
        self.messages.extend(other.messages)
        self.device.extend(other.device)
        self.events.extend(other.events)
        if other.frames:
            self.frames.extend(other.frames)
            self.frames_at = other.frames_at


class Part(Protocol):
    """A sans-I/O part as the daemon's scheduler sees it."""

    def tick(self, now: float, unix_now: float, connected: bool, stats: DecoderStats) -> Output: ...

    def next_due(self, now: float) -> float | None: ...
