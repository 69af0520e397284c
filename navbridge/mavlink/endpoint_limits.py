"""Per-endpoint caps on message rates ([[mavlink.endpoint_limits]]), and where GPS_INPUT goes.

The bridge packs each message once and sends the same bytes to every endpoint; an endpoint with
caps gets a message only when its own limiter for that message id lets it through. Endpoints
without caps pay nothing for the feature (the send path keeps them in a list of their own).
The caps sit on top of the bridge's rates: a message at 50 Hz capped to 5 Hz on a radio link
arrives there at 5 Hz, and a ground station asking for more (SET_MESSAGE_INTERVAL, PARAM_SET)
changes the other endpoints, never the cap. Answers (COMMAND_ACK, PARAM_VALUE, STATUSTEXT...)
are never capped.

GPS_INPUT has no target field, so ``gps_input.endpoints`` (when set) is where it goes: every
other endpoint gets a cap of 0 for it.
"""

from __future__ import annotations

from navbridge.config import Endpoint, MavlinkConfig, parse_endpoint
from navbridge.mavlink.rates import RateLimiter
from navbridge.mavlink.streams import RATE_MESSAGE_IDS

_GPS_INPUT = RATE_MESSAGE_IDS["gps_input"]


class EndpointCaps:
    """One endpoint's caps: message id -> its limiter."""

    __slots__ = ("_limiters",)

    def __init__(self, caps: dict[int, float]) -> None:
        self._limiters = {msg_id: RateLimiter(hz) for msg_id, hz in caps.items()}

    def passes(self, msg_id: int, now: float) -> bool:
        limiter = self._limiters.get(msg_id)
        return limiter is None or limiter.ready(now)

    @property
    def caps(self) -> dict[int, float]:
        return {msg_id: lim.rate_hz for msg_id, lim in self._limiters.items()}


def endpoint_caps(cfg: MavlinkConfig) -> dict[Endpoint, EndpointCaps]:
    """The caps of every endpoint that has any (by its parsed Endpoint)."""
    caps: dict[Endpoint, dict[int, float]] = {}
    for limit in cfg.endpoint_limits:
        table = caps.setdefault(parse_endpoint(limit.endpoint), {})
        for name, hz in limit.caps().items():
            table[RATE_MESSAGE_IDS[name]] = hz
    if cfg.gps_input.enabled and cfg.gps_input.endpoints:
        toward = {parse_endpoint(text) for text in cfg.gps_input.endpoints}
        for ep in cfg.parsed_endpoints():
            if ep not in toward:
                caps.setdefault(ep, {})[_GPS_INPUT] = 0.0
    return {ep: EndpointCaps(table) for ep, table in caps.items() if table}
