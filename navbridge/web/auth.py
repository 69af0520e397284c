"""Who may command the web console: the password, the sessions, the slowdown of wrong passwords,
the Origin check (docs/web.md, "Safety"). No I/O and no clock: the time is passed in.
"""

from __future__ import annotations

import hmac
import ipaddress
import secrets
from collections import OrderedDict
from dataclasses import dataclass
from urllib.parse import urlsplit

SESSION_COOKIE = "navbridge_session"
SESSION_LIFETIME = 12 * 3600.0  # s: a working day in the field
MAX_SESSIONS = 64  # the oldest is forgotten beyond this (its page logs in again)
# Wrong passwords: this many are free, then each waits twice as long as the one before.
FREE_TRIES = 3
FIRST_DELAY = 1.0  # s
MAX_DELAY = 60.0  # s
MAX_ADDRESSES = 1024  # clients whose failures are remembered; the oldest forgotten beyond


def is_loopback(host: str) -> bool:
    """Whether listening on ``host`` keeps the console to this machine."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:  # a host name: it may resolve to anything
        return False


def origin_matches(origin: str | None, host: str | None) -> bool:
    """Whether a request's Origin header names the host it was sent to (the Host header): a
    page of this console, not of another site. No Origin at all is refused too."""
    if not origin or not host:
        return False
    try:
        url = urlsplit(origin)
    except ValueError:
        return False
    return url.scheme in ("http", "https") and url.netloc.lower() == host.lower()


@dataclass(frozen=True, slots=True)
class LoginResult:
    ok: bool
    retry_after: float = 0.0  # > 0: refused unheard, try again in this many seconds
    token: str | None = None  # the new session's, when ok


@dataclass(slots=True)
class _Failures:
    count: int = 0
    blocked_until: float = 0.0


class Auth:
    """The password (None: none set), the sessions given for it and the failures per client."""

    def __init__(self, password: str | None) -> None:
        self._password = None if password is None else password.encode()
        self._sessions: OrderedDict[str, float] = OrderedDict()  # token -> expiry
        self._failures: OrderedDict[str, _Failures] = OrderedDict()

    @property
    def required(self) -> bool:
        return self._password is not None

    def login(self, client: str, given: str, now: float) -> LoginResult:
        """A password from ``client`` (its address): a session, a refusal, or "wait"."""
        if self._password is None:
            return LoginResult(False)
        failures = self._failures.get(client)
        if failures is not None and now < failures.blocked_until:
            return LoginResult(False, failures.blocked_until - now)
        if hmac.compare_digest(given.encode(), self._password):
            self._failures.pop(client, None)
            return LoginResult(True, token=self._new_session(now))
        if failures is None:
            failures = self._failures[client] = _Failures()
            while len(self._failures) > MAX_ADDRESSES:
                self._failures.popitem(last=False)
        failures.count += 1
        if failures.count >= FREE_TRIES:
            delay = min(FIRST_DELAY * 2 ** (failures.count - FREE_TRIES), MAX_DELAY)
            failures.blocked_until = now + delay
        return LoginResult(False)

    def _new_session(self, now: float) -> str:
        token = secrets.token_urlsafe(32)
        self._sessions[token] = now + SESSION_LIFETIME
        while len(self._sessions) > MAX_SESSIONS:
            self._sessions.popitem(last=False)
        return token

    def valid(self, token: str | None, now: float) -> bool:
        if token is None:
            return False
        expiry = self._sessions.get(token)
        if expiry is None:
            return False
        if now >= expiry:
            del self._sessions[token]
            return False
        return True

    def logout(self, token: str | None) -> None:
        if token is not None:
            self._sessions.pop(token, None)
