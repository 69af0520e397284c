"""A ground station's MAVLink link to a running navbridge daemon, for the command-line tools.

pymavlink does the sockets and the parsing; this adds what a tool needs on top of it: finding the
daemon by its HEARTBEAT, our own GCS HEARTBEAT (without which a daemon's ``udpin`` endpoint never
learns where to send), and the MAVLink command protocol (COMMAND_LONG, wait for the COMMAND_ACK,
resend with ``confirmation`` + 1 when it does not come).

Errors a user can cause (a bad endpoint, a busy port, no daemon) raise :class:`LinkError` with a
one-line message; nothing here prints.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

# pymavlink picks its dialect module when the connection is made: MAVLink 2, as the daemon sends.
os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil

from navbridge.mavlink.dialect import mavlink

# Networks only: the serial port belongs to the daemon, and a tool must never open it.
SCHEMES = ("udpin:", "udpout:", "udp:", "udpbcast:", "tcp:", "tcpin:")

SOURCE_SYSTEM = 255  # the ground station's customary system id
SOURCE_COMPONENT = mavlink.MAV_COMP_ID_MISSIONPLANNER  # 190, a GCS's component id
HEARTBEAT_PERIOD = 1.0
ACK_TIMEOUT = 1.5  # s per attempt; the daemon answers at once, so this is the network's margin
ACK_ATTEMPTS = 3

Message = Any  # a pymavlink message; pymavlink has no type hints


class LinkError(Exception):
    """The daemon cannot be reached as asked; the message is one line for the user."""


@dataclass(frozen=True, slots=True)
class Target:
    system: int
    component: int

    def __str__(self) -> str:
        return f"system {self.system} component {self.component}"


def check_endpoint(endpoint: str) -> None:
    """ValueError unless ``endpoint`` is a network connection string pymavlink understands."""
    scheme, _, rest = endpoint.partition(":")
    _host, sep, port = rest.rpartition(":")
    if f"{scheme}:" not in SCHEMES or not sep or not port.isdigit():
        raise ValueError(
            f"{endpoint!r} is not a network endpoint (udpin:HOST:PORT, udpout:HOST:PORT, "
            "tcp:HOST:PORT)"
        )


class DaemonLink:
    """One connection to the daemon; ``clock`` is injectable for tests of the tools."""

    def __init__(self, endpoint: str, clock: Callable[[], float] = time.monotonic) -> None:
        check_endpoint(endpoint)
        self.endpoint = endpoint
        self.clock = clock
        try:
            self.conn = mavutil.mavlink_connection(
                endpoint,
                source_system=SOURCE_SYSTEM,
                source_component=SOURCE_COMPONENT,
                dialect="ardupilotmega",
                autoreconnect=False,
                retries=0,  # a refused tcp: fails at once, without pymavlink's own prints
            )
        except OSError as exc:
            hint = ""
            if endpoint.startswith("udpin:") and "in use" in str(exc).lower():
                hint = " (is a ground station listening there? see --connect)"
            raise LinkError(f"cannot open {endpoint}: {exc.strerror or exc}{hint}") from None
        self.target: Target | None = None
        self.last_heard: float | None = None  # the latest message from the target
        self._next_heartbeat = 0.0

    def close(self) -> None:
        self.conn.close()

    # -- receiving ---------------------------------------------------------------------------

    def _heartbeat(self) -> None:
        now = self.clock()
        if now < self._next_heartbeat:
            return
        self._next_heartbeat = now + HEARTBEAT_PERIOD
        # A udpout host that is down refuses it: no answer will come, and the wait says so.
        with contextlib.suppress(OSError):
            self.conn.mav.heartbeat_send(
                mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE
            )

    def recv(self, timeout: float) -> Message | None:
        """The next message from the target (any sender before it is known), or None."""
        deadline = self.clock() + timeout
        while True:
            self._heartbeat()
            remaining = deadline - self.clock()
            if remaining <= 0:
                return None
            try:
                msg = self.conn.recv_match(blocking=True, timeout=min(remaining, 0.2))
            except OSError:
                # ECONNREFUSED on a udpout socket when nothing listens there: as silence.
                time.sleep(min(max(remaining, 0.0), 0.2))
                continue
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            if self.target is None:
                return msg
            if (msg.get_srcSystem(), msg.get_srcComponent()) == (
                self.target.system,
                self.target.component,
            ):
                self.last_heard = self.clock()
                return msg

    def find_daemon(self, system: int | None, component: int | None, timeout: float) -> Target:
        """Wait for the daemon's HEARTBEAT: the first that is not a ground station's and matches
        ``system``/``component`` when given. LinkError when none comes within ``timeout``."""
        deadline = self.clock() + timeout
        while (remaining := deadline - self.clock()) > 0:
            msg = self.recv(remaining)
            if msg is None or msg.get_type() != "HEARTBEAT":
                continue
            if msg.type == mavlink.MAV_TYPE_GCS:
                continue  # another ground station on the same network
            if system is not None and msg.get_srcSystem() != system:
                continue
            if component is not None and msg.get_srcComponent() != component:
                continue
            self.target = Target(msg.get_srcSystem(), msg.get_srcComponent())
            self.last_heard = self.clock()
            return self.target
        who = "a navbridge daemon"
        if system is not None or component is not None:
            who += f" (system {system or 'any'}, component {component or 'any'})"
        raise LinkError(f"no HEARTBEAT from {who} on {self.endpoint} within {timeout:g} s")

    # -- commands ----------------------------------------------------------------------------

    def send_command(self, command: int, params: Sequence[float], confirmation: int = 0) -> None:
        assert self.target is not None, "find_daemon first"
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(
            self.target.system, self.target.component, command, confirmation, *p[:7]
        )

    def command(
        self,
        command: int,
        params: Sequence[float],
        on_message: Callable[[Message], None] | None = None,
        attempts: int = ACK_ATTEMPTS,
    ) -> int | None:
        """Send a COMMAND_LONG and return the MAV_RESULT of its COMMAND_ACK (None: no ACK).

        Messages that arrive while waiting go to ``on_message``.
        """
        for confirmation in range(attempts):
            self.send_command(command, params, confirmation)
            deadline = self.clock() + ACK_TIMEOUT
            while (remaining := deadline - self.clock()) > 0:
                msg = self.recv(remaining)
                if msg is None:
                    continue
                if msg.get_type() == "COMMAND_ACK" and msg.command == command and _for_us(msg):
                    return int(msg.result)
                if on_message is not None:
                    on_message(msg)
        return None


def _for_us(ack: Message) -> bool:
    # A COMMAND_ACK names the commander; 0 (an old sender that leaves it out) is anyone's.
    return getattr(ack, "target_system", 0) in (0, SOURCE_SYSTEM) and getattr(
        ack, "target_component", 0
    ) in (0, SOURCE_COMPONENT)


def result_name(result: int | None) -> str:
    """MAV_RESULT_ACCEPTED -> "ACCEPTED"; None -> "no answer"."""
    if result is None:
        return "no answer"
    entry = mavlink.enums["MAV_RESULT"].get(result)
    return entry.name.removeprefix("MAV_RESULT_") if entry else str(result)
