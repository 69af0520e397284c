"""The bridge without its I/O: frames and datagrams in, with ``now``; one Output out.

    NAV frames    -> Translator (NavFrame), MagCalMachine (0xA1)  -> Output
    MAVLink bytes -> parser, echoes dropped, requests limited -> CommandHandler -> Output
    the time      -> each part's periodic work                       -> Output

The Core owns the parts, their counters and the snapshot's assembly; it reads no clock, opens
nothing and logs nothing. The daemon (daemon.py) hands it bytes, frames and the time, applies
each Output (the device's commands, the events, the messages to every endpoint) and adds to the
snapshot what only it knows: the port, the endpoints, MQTT, the event loop.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING

from navbridge.core.baud import BaudHunter, WrongBaudDetector
from navbridge.core.commands import CommandHandler
from navbridge.core.magcal import MagCalMachine
from navbridge.core.output import Output, Part
from navbridge.core.params import ParamRefused, bridge_params
from navbridge.core.state import (
    DecoderCounts,
    EndpointState,
    LoopState,
    MavlinkCounts,
    MqttCounts,
    SerialState,
    Snapshot,
)
from navbridge.core.stream_control import StreamControl
from navbridge.core.translate import Translator
from navbridge.mavlink.authority import Authority
from navbridge.mavlink.dialect import MAVLinkMessage, Message, mavlink
from navbridge.mavlink.packer import Packer
from navbridge.mavlink.request_limit import RequestLimiter, is_request_for
from navbridge.mavlink.signing import reset_parser
from navbridge.nav.decoder import DecoderStats, FrameDecoder
from navbridge.nav.frames import MagCalStatus, NavFrame

if TYPE_CHECKING:
    from navbridge.core.settings import CoreSettings
    from navbridge.nav.frames import Frame


@dataclass(slots=True)
class InboundStats:
    datagrams: int = 0
    messages: int = 0
    bad: int = 0  # unparsable bytes, bad CRCs, MAVLink we could not decode
    own: int = 0  # our own messages echoed back by a router


@dataclass(frozen=True, slots=True)
class HandlerFailed:
    """An incoming message whose handling raised: a bug, for the journal; nothing is sent."""

    msg_type: str
    error: Exception


class Core:
    """The sans-I/O bridge: every part built from plain values, and the counters."""

    def __init__(self, settings: CoreSettings, boot_time: float) -> None:
        identity = settings.translator.identity
        self.system_id = identity.system_id
        self.component_id = identity.component_id
        self.decoder = FrameDecoder()
        # The frames a read completes, and what the frame begun still needs (the reader's
        # pace): the decoder's own methods, so that a read passes through no further call.
        self.feed: Callable[[bytes], list[Frame]] = self.decoder.feed
        self.needed: Callable[[], int] = self.decoder.needed
        self.translator = Translator(settings.translator, boot_time=boot_time)
        self.magcal = MagCalMachine(settings.magcal)
        self.params = bridge_params(self.translator, self.magcal, identity)
        self.streams = StreamControl(self.translator, lambda: self.decoder.stats)
        self.authority = Authority(settings.command_sources, signed_only=settings.signed_only)
        self.commands = CommandHandler(
            self.system_id,
            self.component_id,
            self.magcal,
            self.params,
            self.streams,
            self.authority,
            broadcast=identity.is_vehicle,
        )
        self.requests = RequestLimiter()
        self.encoder = mavlink.MAVLink(None, self.system_id, self.component_id)
        # pymavlink's bytes without its per-message objects (pymavlink itself when signing).
        self.packer = Packer(self.encoder)
        # Each message packed once, numbered as pymavlink's send() would (routers count gaps in
        # seq as lost packets), and counted: (the packets, the class of each). A message a value
        # of which fits no field is left out, counted and handed to ``failed``. The packer's own
        # method: a frame's messages pass through no further call.
        self.pack: Callable[
            [list[Message], Callable[[type[MAVLinkMessage], Exception], None]],
            tuple[list[bytes], list[type[MAVLinkMessage]]],
        ] = self.packer.pack_all
        # A fixed rate is watched for garbage; "auto" is searched for (core/baud.py).
        self.line: BaudHunter | WrongBaudDetector = (
            BaudHunter() if settings.baud is None else WrongBaudDetector(settings.baud)
        )
        # The parts with periodic work, in the order their Outputs are joined.
        self.parts: list[Part] = [self.translator, self.magcal, self.line]
        # Set when an observer wants the frames (MQTT, the web console): Output.frames, which
        # the daemon hands to every observer as it does the events.
        self.observe_frames = False
        self.inbound = InboundStats()

    # -- device -> ground stations ------------------------------------------------------------

    def on_frames(self, frames: list[Frame], now: float, unix_now: float) -> Output:
        """The Output of the frames of one read: their messages in order, the events of the
        changes each frame brings (core/device_watch.py: a fault, a fix lost, the first frame
        after a silence) before its messages go, the calibration's answers, and the frames for
        the observers that want them."""
        translator = self.translator
        translate = translator.on_frame
        watch = translator.watch
        observe = self.observe_frames
        out: Output | None = None
        for frame in frames:
            if isinstance(frame, NavFrame):
                messages = translate(frame, now, unix_now)
                if out is None:
                    out = Output(messages)  # the usual one frame: its list as it is
                else:
                    out.messages += messages
                if watch.events:
                    out.events += watch.take()
                if observe:
                    out.frames.append((frame, translator.position_valid))
            elif isinstance(frame, MagCalStatus):
                answer = self.magcal.on_status(frame, now)
                if out is None:
                    out = answer
                else:
                    out.extend(answer)
        if out is None:
            return Output()
        if out.frames:
            out.frames_at = (now, unix_now)
        return out

    @property
    def pack_errors(self) -> int:
        """Messages dropped because a value did not fit its field."""
        return self.packer.failed

    @property
    def messages_out(self) -> dict[str, int]:
        """Messages sent so far, by name (the packer counts them by class, as it packs)."""
        counts: dict[str, int] = {}
        for cls, n in self.packer.sent.items():
            counts[cls.msgname] = counts.get(cls.msgname, 0) + n
        return counts

    # -- ground stations -> device ------------------------------------------------------------

    def on_datagram(
        self,
        data: bytes,
        parser: mavlink.MAVLink | None,
        stream: bool,
        addr: tuple[str, int],
        now: float,
        unix_now: float,
    ) -> tuple[bool, Output | None]:
        """A datagram, or a read of a stream (TCP, serial: ``stream``), from ``addr``, parsed
        by that sender's ``parser`` (None: its connection closed meanwhile). (Whether a packet
        parsed: its sender is a peer; the answers, None when no message was handled.)"""
        inbound = self.inbound
        inbound.datagrams += 1
        if parser is None:
            return False, None
        try:
            messages = parser.parse_buffer(data) or []
        except Exception:  # pymavlink raises a variety of errors on hostile input
            inbound.bad += 1
            reset_parser(parser)
            return False, None
        if not stream:
            # A datagram holds whole packets; a partial tail must not poison the next datagram.
            reset_parser(parser)
        heard = False
        out: Output | None = None
        for msg in messages:
            if msg.get_type() == "BAD_DATA":
                inbound.bad += 1
                continue
            # A packet that parsed (CRC good, and past signing when it is on) makes its sender
            # a peer; garbage does not.
            heard = True
            inbound.messages += 1
            if (
                msg.get_srcSystem() == self.system_id
                and msg.get_srcComponent() == self.component_id
            ):
                inbound.own += 1
                continue
            if is_request_for(msg, self.system_id, self.component_id) and not (
                self.requests.allow(addr, now)
            ):
                continue  # over the limit: dropped (and counted) as if never received
            if out is None:
                out = Output()
            try:
                answer = self.commands.handle(msg, now, unix_now, addr[0])
            except Exception as exc:
                out.events.append(HandlerFailed(msg.get_type(), exc))
                continue
            if answer is not None:
                out.extend(answer)
        return heard, out

    def calibrate(
        self, command: int, params: list[float], now: float, source: str
    ) -> tuple[int, Output]:
        """A MAG_CAL command from elsewhere than MAVLink (MQTT, the web console): its
        MAV_RESULT and its Output."""
        return self.magcal.command(command, params, now, source)

    def set_param(self, name: str, value: float) -> tuple[Output, float, str | None] | None:
        """A PARAM_SET from elsewhere than MAVLink (the web console): its Output, the value in
        force afterwards and why the value was refused (None: set); None: no such parameter."""
        if not (out := self.params.set(name, value)):
            return None
        refused = [e.reason for e in out.events if isinstance(e, ParamRefused)]
        return out, self.params.get(name), (refused[0] if refused else None)

    def stop_calibration(self) -> Output:
        """The device's cancel for a calibration under way (none: an empty Output), at a stop."""
        return self.magcal.stop()

    @property
    def baud(self) -> int:
        """The rate the port is to be at: the configured one, or the one being tried."""
        return self.line.baud

    @property
    def decoder_stats(self) -> DecoderStats:
        return self.decoder.stats

    # -- the time -----------------------------------------------------------------------------

    def tick(self, now: float, unix_now: float, connected: bool) -> Output:
        """The periodic work due at ``now``, every part's in one Output (in the parts' order);
        any moment will do (each part sends nothing early)."""
        stats = self.decoder.stats
        out = Output()
        for part in self.parts:
            out.extend(part.tick(now, unix_now, connected, stats))
        return out

    def next_due(self, now: float) -> float | None:
        """When :meth:`tick` next has something to do: the earliest of its parts' deadlines,
        as of their latest tick; None when none has any (nothing until an event)."""
        due = math.inf
        for part in self.parts:
            when = part.next_due(now)
            if when is not None and when < due:
                due = when
        return None if due == math.inf else due

    # -- the state ----------------------------------------------------------------------------

    def snapshot(
        self,
        now: float,
        serial: SerialState,
        endpoints: tuple[EndpointState, ...],
        mqtt: MqttCounts | None,
        signing: bool,
        loop: LoopState | None,
    ) -> Snapshot:
        """The state as of ``now`` (core/state.py): the core's parts and counters, with what
        only the daemon knows (the port, the endpoints, MQTT, signing, the event loop)."""
        st = self.decoder.stats
        cs = self.commands.stats
        inbound = self.inbound
        return Snapshot(
            now=now,
            serial=serial,
            device=self.translator.state(),
            decoder=DecoderCounts(
                bytes_received=st.bytes_received,
                bytes_skipped=st.bytes_skipped,
                frames_decoded=st.frames_decoded,
                frames=MappingProxyType(dict(st.frames)),
                frames_dropped=st.frames_dropped,
                bad_checksum=st.bad_checksum,
                bad_length=st.bad_length,
                unknown_id=st.unknown_id,
                odd_length=st.odd_length,
            ),
            mavlink=MavlinkCounts(
                sent=MappingProxyType(self.messages_out),
                pack_errors=self.pack_errors,
                datagrams_in=inbound.datagrams,
                messages_in=inbound.messages,
                bad_in=inbound.bad,
                commands=cs.commands,
                unsupported=cs.unsupported,
                not_for_us=cs.not_for_us,
                denied=cs.denied,
                requests_dropped=self.requests.stats.dropped,
            ),
            endpoints=endpoints,
            calibration=self.magcal.snapshot(),
            mqtt=mqtt,
            signing=signing,
            rates=MappingProxyType(
                {s.param: self.params.get(s.param) for s in self.translator.streams}
            ),
            loop=loop,
        )
