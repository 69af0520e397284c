"""The Bridge: the sans-I/O Core (core/core.py) wired to the adapters, on one event loop.

Everything with a clock, a socket or a file descriptor lives here or in ``adapters/``; the Core
is handed bytes, frames and the time, and returns one Output (core/output.py). The process
around it (signals, start-up, the simulator) is lifecycle.py's.

    serial bytes -> Core's decoder -> Core.on_frames    -> Output -> every endpoint, observers
    endpoint datagrams             -> Core.on_datagram  -> Output -> every endpoint, 0xCC -> serial

The periodic work (1 Hz messages, silence, calibration polls, the line watch, STATUS= and the
summary of state_watch.py) has no fixed tick: each sans-I/O part says when it next has something to
do, and the scheduler sleeps until the earliest of those deadlines. What can bring a deadline
forward wakes it: the serial port opening or closing, a command or parameter from a ground station,
an MQTT command. An idle daemon wakes about once a second (the heartbeat), the rest riding on that.

Every Output is applied in one place (``Bridge._apply``), and its messages fanned out to every
endpoint, within its caps, in one (``Bridge.send``). The observers (adapters/health.py: the
journal and STATUS=; MQTT; the web console) read the Bridge's snapshot (core/state.py), are
told the core's events and handed its frames (both from each Output), and reach into nothing
else; the metrics read the snapshot.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import Awaitable, Callable
from typing import TYPE_CHECKING, TypeVar

from navbridge.adapters.endpoints import Link, endpoint_state, make_link
from navbridge.adapters.health import Health
from navbridge.adapters.notify import Notifier
from navbridge.adapters.serial import SerialPort
from navbridge.adapters.signing_files import SigningService
from navbridge.adapters.udp import Address
from navbridge.config import Config, core_settings
from navbridge.core.baud import LineNote
from navbridge.core.core import Core, HandlerFailed
from navbridge.core.endpoint_limits import EndpointCaps, endpoint_caps
from navbridge.core.output import Output
from navbridge.core.state import Observer, SerialState, Snapshot
from navbridge.mavlink.dialect import MAVLinkMessage, Message
from navbridge.mavlink.packer import DATAGRAM_LIMIT, datagrams
from navbridge.mavlink.signing import SignedParser, robust_parser
from navbridge.nav.encoder import encode_magcal_command
from navbridge.state_watch import StateWatch

if TYPE_CHECKING:
    from navbridge.adapters.loop_lag import LoopLag
    from navbridge.capture.replay import Replay
    from navbridge.mqtt.service import MqttService
    from navbridge.web.server import WebConsole

log = logging.getLogger("navbridge")

T = TypeVar("T")

# A stop waits this long at most for the calibration's cancel to reach the device.
STOP_DRAIN = 2.0
# Sleeps end this much after the deadline: an event loop's timers may fire a little early
# (uvloop's count whole milliseconds), and a wake-up just short of a deadline is one wasted.
WAKE_LATE = 0.001


class StartupError(Exception):
    """The bridge cannot start as configured (an endpoint cannot be opened)."""


class Bridge:
    """The Core (core/core.py) wired to the adapters: the descriptors, the scheduler, the
    fan-out to every endpoint and the stop."""

    def __init__(
        self,
        config: Config,
        clock: Callable[[], float] = time.monotonic,
        wall_clock: Callable[[], float] = time.time,
        source: Replay | None = None,
    ) -> None:
        """``source``: a replayed capture as the bytes from the device, in the serial port's
        place (capture/replay.py); the Bridge then runs on the capture's clocks."""
        if source is not None:
            clock, wall_clock = source.clock, source.wall_clock
        self.config = config
        self.clock = clock
        self.wall_clock = wall_clock
        self.loop_lag: LoopLag | None = None  # its loop's measure, given by lifecycle.py
        mav = config.mavlink
        # The core is built from plain values; the configuration's models stop here.
        settings = core_settings(config)
        self.core = core = Core(settings, boot_time=clock())
        self._batch = mav.batch_datagrams
        # MAVLink 2 signing (mavlink/signing.py): one state for the packer and every parser.
        self.signing: SigningService | None = None
        if mav.signing:
            self.signing = SigningService(
                mav, core.system_id, core.component_id, clock(), wall_clock()
            )
            self.signing.state.attach(core.encoder)
        self.serial: SerialPort | Replay
        if source is None:
            self.serial = SerialPort(
                config.serial.port,
                core.baud,
                on_data=self.on_serial_data,
                on_connected=self._on_connected,
                reconnect_interval=config.serial.reconnect_interval,
            )
            self.serial.pace(core.needed, config.serial)
        else:
            source.on_data = self.on_serial_data
            source.on_tick = self.tick  # on the capture's time line, which the scheduler's
            self.serial = source  # real-time sleeps do not follow
        # UDP, TCP and serial endpoints (adapters/endpoints.py), their parsers signing's.
        reconnect = config.serial.reconnect_interval
        self.endpoints: list[Link] = [
            make_link(ep, self.on_datagram, self._new_parser, clock, mav, reconnect)
            for ep in mav.parsed_endpoints()
        ]
        # Endpoints with caps ([[mavlink.endpoint_limits]]) apart, so the others pay nothing.
        caps = endpoint_caps(settings.caps)
        self._uncapped = [ep for ep in self.endpoints if ep.endpoint not in caps]
        self._capped: list[tuple[Link, EndpointCaps]] = [
            (ep, caps[ep.endpoint]) for ep in self.endpoints if ep.endpoint in caps
        ]
        # Told (packet, message name) of every packet sent: the telemetry log, tests.
        self.sinks: list[Callable[[bytes, str], None]] = []
        self.serial_taps: list[Callable[[bytes], None]] = []  # the serial bytes: the recorder
        # Those told of the core's events (core/state.py), each of which reads the snapshot.
        self.health = Health(self)
        self.observers: list[Observer] = [self.health]
        # MQTT when configured (navbridge/mqtt/): given the frames, run in run().
        self.mqtt: MqttService | None = None
        if config.mqtt.url:
            from navbridge.mqtt.service import MqttService

            self.mqtt = MqttService(
                config.mqtt, self, self.calibrate, clock=clock, wall_clock=wall_clock
            )
            self.observers.append(self.mqtt)
        # The web console when configured (navbridge/web/): given the frames, run in run().
        self.web: WebConsole | None = None
        if config.web.listen:
            from navbridge.web.server import WebConsole

            self.web = WebConsole.of(self)
            self.observers.append(self.web)
        core.observe_frames = self.mqtt is not None or self.web is not None
        # The scheduler's sleep (run()): the future it awaits, its timer and that timer's deadline.
        self._waiter: asyncio.Future[None] | None = None
        self._timer: asyncio.TimerHandle | None = None
        self._armed_for = math.inf

    def _new_parser(self) -> SignedParser:
        """A parser of what an endpoint receives: one state of signing for all (signing.py)."""
        parser = robust_parser()
        if self.signing is not None:
            self.signing.state.attach(parser)
        return parser

    # -- device -> ground stations ------------------------------------------------------------

    def on_serial_data(self, data: bytes) -> None:
        for tap in self.serial_taps:
            tap(data)
        frames = self.core.feed(data)
        if not frames:
            return
        self._apply(self.core.on_frames(frames, self.clock(), self.wall_clock()))

    def send(self, messages: list[Message]) -> None:
        """Pack each message once and send the same bytes to every endpoint: together, in as
        few datagrams as DATAGRAM_LIMIT allows (one packet each without batch_datagrams)."""
        if not messages:
            return
        packets, sent = self.core.pack(messages, _pack_failed)
        sinks = self.sinks
        if sinks:
            for buf, cls in zip(packets, sent, strict=True):
                for sink in sinks:
                    sink(buf, cls.msgname)
        batch = self._batch
        uncapped = self._uncapped
        if uncapped:
            if not batch or len(packets) <= 1:
                out = packets
            elif sum(map(len, packets)) <= DATAGRAM_LIMIT:
                out = [b"".join(packets)]  # a frame's messages: datagrams()'s usual answer
            else:
                out = datagrams(packets)
            for datagram in out:
                for ep in uncapped:
                    ep.send(datagram)
        capped = self._capped
        if capped:
            now = self.clock()
            for ep, limits in capped:
                mine = [
                    buf
                    for buf, cls in zip(packets, sent, strict=True)
                    if limits.passes(cls.id, now)
                ]
                for datagram in datagrams(mine) if batch else mine:
                    ep.send(datagram)

    def calibrate(self, command: int, params: list[float], source: str) -> int:
        """A MAG_CAL command from elsewhere than MAVLink (MQTT, the web console): its
        MAV_RESULT, its output applied."""
        result, out = self.core.calibrate(command, params, self.clock(), source)
        self._apply(out)
        self._reschedule()  # a calibration started or ended: its polls are due, or no longer
        return result

    def set_param(self, name: str, value: float) -> tuple[float, str | None] | None:
        """A PARAM_SET from elsewhere than MAVLink (the web console), the same way: the value
        in force afterwards, and why the value was refused (None: set); None: no such one."""
        if (answer := self.core.set_param(name, value)) is None:
            return None
        out, now_value, refused = answer
        self._apply(out)
        self._reschedule()  # a rate changed: its deadline with it
        return now_value, refused

    def _apply(self, out: Output) -> bool:
        """Every part's output, one way: the device first (a report that says "autosaved"
        follows the 0x03 that saved it), then the events to the observers (the journal is
        never behind the ground stations), then the messages, then the frames to the
        observers (MQTT and the web console never delay MAVLink). Whether every 0xCC was
        written."""
        written = True
        for action in out.device:
            written = self.serial.write(encode_magcal_command(action)) and written
        for event in out.events:
            if isinstance(event, LineNote):
                level = logging.WARNING if event.warning else logging.INFO
                log.log(level, "%s: %s", self.serial.port, event.message)
                continue
            if isinstance(event, HandlerFailed):
                # One line for the journal; the traceback only for those who asked for it.
                exc = event.error
                log.error("could not handle %s: %s: %s", event.msg_type, type(exc).__name__, exc)
                log.debug("traceback", exc_info=exc)
                continue
            for observer in self.observers:
                observer.on_event(event)
        self.send(out.messages)
        if out.frames:
            now, unix_now = out.frames_at
            for observer in self.observers:
                observer.on_frames(out.frames, now, unix_now)
        return written

    def tick(self) -> None:
        """The periodic work due now; any moment will do (each part sends nothing early)."""
        now = self.clock()
        unix_now = self.wall_clock()
        connected = self.serial.connected
        self._apply(self.core.tick(now, unix_now, connected))
        if self.signing is not None:  # saves its timestamp: not sans-I/O, but the same shape
            self._apply(self.signing.tick(now, unix_now, connected, self.core.decoder_stats))
        self._set_baud()

    def next_due(self, now: float) -> float | None:
        """When :meth:`tick` next has something to do (the core's parts and signing's), as of
        their latest tick; None when none has any (nothing until an event)."""
        due = self.core.next_due(now)
        if self.signing is not None and (when := self.signing.next_due(now)) is not None:
            due = when if due is None else min(due, when)
        return due

    def snapshot(self) -> Snapshot:
        """The state as of now (core/state.py): what every observer reads."""
        return self.core.snapshot(
            self.clock(),
            SerialState(self.serial.port, self.serial.baud, self.serial.connected),
            tuple(endpoint_state(ep) for ep in self.endpoints),
            None if self.mqtt is None else self.mqtt.counts(),
            self.signing is not None,
            None if self.loop_lag is None else self.loop_lag.state(),
        )

    def _set_baud(self) -> None:
        # A replayed capture (capture/replay.py) stands in for the port and has no rate to set.
        set_baud = getattr(self.serial, "set_baud", None)
        baud = self.core.baud
        if baud != self.serial.baud and set_baud is not None:
            set_baud(baud)

    # -- ground stations -> device ------------------------------------------------------------

    def on_datagram(self, data: bytes, endpoint: Link, addr: Address) -> None:
        """A datagram, or a read of a stream (TCP, serial), from ``addr`` at ``endpoint``."""
        heard, out = self.core.on_datagram(
            data, endpoint.parser_for(addr), endpoint.stream, addr, self.clock(), self.wall_clock()
        )
        if heard:
            endpoint.heard(addr)  # a udpin peer now: before the answers, which go to it too
        if out is not None:
            # Deadlines may have moved (a rate, a timeout, a calibration; REQUEST_DATA_STREAM too).
            self._reschedule()
            self._apply(out)

    # -- running ------------------------------------------------------------------------------

    async def open_endpoints(self) -> None:
        for index, ep in enumerate(self.endpoints):
            try:
                await ep.open()
            except OSError as exc:
                for opened in self.endpoints[:index]:
                    opened.close()
                raise StartupError(
                    f"mavlink.endpoints: {ep.endpoint}: cannot open: {exc.strerror or exc}"
                ) from None
            log.info("endpoint %s", ep.endpoint.describe())

    def close(self) -> None:
        for ep in self.endpoints:
            ep.close()
        if self.signing is not None:
            self.signing.save()

    async def _scheduler(self, notifier: Notifier) -> None:
        """The periodic work and the state watch, each when it is due: asleep until the
        earliest deadline, or until :meth:`_wake`."""
        loop = asyncio.get_running_loop()
        watch = StateWatch(
            self.snapshot,
            self.health,
            notifier,
            self.config.summary_interval,
            self.clock(),
        )
        while True:
            self.tick()
            now = self.clock()
            watch.run(now)
            waiter = loop.create_future()
            self._waiter = waiter
            due = self.next_due(now)
            self._arm(watch.due if due is None else min(due, watch.due), now)
            try:
                await waiter
            finally:
                self._waiter = None
                if self._timer is not None:
                    self._timer.cancel()
                    self._timer = None

    def _arm(self, due: float, now: float) -> None:
        """(Re)set the scheduler's timer for ``due`` (on the bridge's clock; ``now`` is it)."""
        if self._timer is not None:
            self._timer.cancel()
        self._armed_for = due
        loop = asyncio.get_running_loop()
        self._timer = loop.call_later(max(0.0, due - now) + WAKE_LATE, self._wake)

    def _wake(self) -> None:
        """End the scheduler's sleep: the periodic work runs now."""
        waiter = self._waiter
        if waiter is not None and not waiter.done():
            waiter.set_result(None)

    def _reschedule(self) -> None:
        """Something may have brought a deadline forward: re-arm the timer if it did."""
        if self._waiter is None:
            return  # not asleep: the scheduler asks for the deadlines when it next sleeps
        now = self.clock()
        due = self.next_due(now)
        if due is not None and due < self._armed_for:
            self._arm(due, now)

    def _on_connected(self, connected: bool) -> None:
        # "serial port open/lost", the line watch's reset, a baud rate to apply: at once.
        self._wake()

    def status_text(self) -> str:
        """The live state in a few words, for systemd's STATUS= with READY=1."""
        return self.health.status_text(self.snapshot())

    async def run(
        self,
        stop: asyncio.Event,
        notifier: Notifier | None = None,
        hurry: asyncio.Event | None = None,
    ) -> None:
        """Run until ``stop`` is set; endpoints must be open. The stop's bounded waits (the
        calibration's cancel, MQTT's goodbye) are cut short when ``hurry`` is set."""
        notifier = notifier or Notifier({})
        hurry = hurry or asyncio.Event()
        async with asyncio.TaskGroup() as tg:
            tasks = [
                tg.create_task(self.serial.run()),
                tg.create_task(self._scheduler(notifier)),
                *(tg.create_task(ep.run()) for ep in self.endpoints),
            ]
            if (interval := notifier.watchdog_interval) is not None:
                tasks.append(tg.create_task(notifier.run_watchdog(interval, self.clock)))
            if self.web is not None:
                tasks.append(tg.create_task(self.web.run()))
            mqtt_task = None
            if self.mqtt is not None:
                # Not cancelled with the others: stop() lets it publish status offline first.
                mqtt_task = tg.create_task(self.mqtt.run())
            await stop.wait()
            # First: systemd then knows a slow goodbye below is a stop, not a hang.
            notifier.stopping()
            cancelling = self._stop_calibration()
            if self.mqtt is not None:
                await asyncio.sleep(0)  # the calibration's new state goes to MQTT before offline
                self.mqtt.stop()
            if cancelling:
                drained = await _unless(hurry, self.serial.drain(STOP_DRAIN))
                if drained:
                    log.info("compass calibration cancelled on the device")
                elif drained is not None:  # None: not waited for, in a hurry
                    log.warning(
                        "%s: the calibration's cancel did not reach the device", self.serial.port
                    )
            for task in tasks:
                task.cancel()
            if mqtt_task is not None:
                await _unless(hurry, asyncio.shield(mqtt_task))
                mqtt_task.cancel()

    def _stop_calibration(self) -> bool:
        """The device's cancel for a calibration under way; whether one was written."""
        out = self.core.stop_calibration()
        if not out.device:
            return False
        written = self._apply(out)
        if not written:
            log.warning(
                "%s: not open: the compass calibration under way cannot be cancelled",
                self.serial.port,
            )
        return written


def _pack_failed(cls: type[MAVLinkMessage], exc: Exception) -> None:
    # A value no field can hold: a bug to fix, but never a reason to stop sending.
    log.error("cannot pack %s: %s", cls.msgname, exc)


async def _unless(hurry: asyncio.Event, aw: Awaitable[T]) -> T | None:
    """``aw``'s result, or None (``aw`` cancelled) as soon as ``hurry`` is set."""
    task = asyncio.ensure_future(aw)
    hurried = asyncio.ensure_future(hurry.wait())
    try:
        await asyncio.wait({task, hurried}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        hurried.cancel()
        if not task.done():
            task.cancel()
    if task.done() and not task.cancelled():
        return task.result()
    return None
