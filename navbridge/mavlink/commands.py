"""MAVLink in: which messages concern us, and the answers they get. No I/O.

A COMMAND_LONG or COMMAND_INT is ours when its target system is our system id or 0 (broadcast)
and its target component is our component id or 0. Every command that is ours gets exactly one
COMMAND_ACK: compass-calibration commands from the calibration state machine, everything else
MAV_RESULT_UNSUPPORTED. Commands for anybody else are ignored without an answer, as a component
on a shared link must. MISSION_REQUEST_LIST is answered with MISSION_COUNT 0 (the bridge has no
mission), which ground stations ask for while connecting.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from navbridge.mavlink.dialect import MAVLinkMessage, mavlink
from navbridge.mavlink.magcal import MagCalMachine
from navbridge.nav.frames import MagCalAction

_COMMAND_LONG = mavlink.MAVLINK_MSG_ID_COMMAND_LONG
_COMMAND_INT = mavlink.MAVLINK_MSG_ID_COMMAND_INT
_MISSION_REQUEST_LIST = mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_LIST


@dataclass(slots=True)
class Answer:
    """What one incoming message produced."""

    messages: list[MAVLinkMessage] = field(default_factory=list)
    device: list[MagCalAction] = field(default_factory=list)


@dataclass(slots=True)
class CommandStats:
    commands: int = 0  # addressed to us and answered
    unsupported: int = 0
    not_for_us: int = 0


class CommandHandler:
    """Routes incoming MAVLink messages to the parts of the bridge that answer them."""

    def __init__(self, system_id: int, component_id: int, magcal: MagCalMachine) -> None:
        self.system_id = system_id
        self.component_id = component_id
        self.magcal = magcal
        self.stats = CommandStats()

    def _is_ours(self, target_system: int, target_component: int) -> bool:
        return target_system in (0, self.system_id) and target_component in (0, self.component_id)

    def handle(self, msg: MAVLinkMessage, now: float) -> Answer | None:
        """The answer to ``msg``, or None when it asks nothing of us."""
        msg_id = msg.get_msgId()
        if msg_id in (_COMMAND_LONG, _COMMAND_INT):
            return self._command(msg, now)
        if msg_id == _MISSION_REQUEST_LIST and self._is_ours(
            msg.target_system, msg.target_component
        ):
            return Answer(
                [
                    mavlink.MAVLink_mission_count_message(
                        msg.get_srcSystem(),
                        msg.get_srcComponent(),
                        0,
                        getattr(msg, "mission_type", 0),
                    )
                ]
            )
        return None

    def _command(self, msg: MAVLinkMessage, now: float) -> Answer | None:
        if not self._is_ours(msg.target_system, msg.target_component):
            self.stats.not_for_us += 1
            return None
        self.stats.commands += 1
        command = msg.command
        if msg.get_msgId() == _COMMAND_LONG:
            params = (
                msg.param1,
                msg.param2,
                msg.param3,
                msg.param4,
                msg.param5,
                msg.param6,
                msg.param7,
            )
        else:
            # COMMAND_INT carries p5/p6 as scaled integers (x, y) and p7 as z.
            params = (
                msg.param1,
                msg.param2,
                msg.param3,
                msg.param4,
                float(msg.x),
                float(msg.y),
                msg.z,
            )
        answer = Answer()
        if command in MagCalMachine.HANDLED:
            result, out = self.magcal.command(command, params, now)
            answer.messages.extend(out.messages)
            answer.device.extend(out.device)
        else:
            self.stats.unsupported += 1
            result = mavlink.MAV_RESULT_UNSUPPORTED
        ack = mavlink.MAVLink_command_ack_message(
            command,
            result,
            progress=0,
            result_param2=0,
            target_system=msg.get_srcSystem(),
            target_component=msg.get_srcComponent(),
        )
        # The ACK first: a ground station waits for it before it looks at anything else.
        answer.messages.insert(0, ack)
        return answer
