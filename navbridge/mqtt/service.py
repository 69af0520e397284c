"""MQTT, an observer of the core: frames in (decimated), status and calibration out, commands in.

The daemon hands the observers each read's frames after the MAVLink work is done
(:meth:`MqttService.on_frames`), each with the translator's verdict on its position; a frame not due
(decimation to ``mqtt.rate``) costs one comparison. The status is made from the device's state
snapshot (core/state.py), the same one MAVLink, the metrics and STATUS= read. A calibration snapshot
is made on each CalibrationChanged event of the MagCalMachine, whichever side started the
calibration, coalesced to one per event-loop turn, and only published when something other than the
time changed.

Commands on cmd/magcal pass the same kind of token bucket as MAVLink's requests
(mavlink/request_limit.py), one of their own (:class:`CommandLimit`, as the web console's
commands have): each costs a 0xCC frame on the serial line and a retained ``magcal`` publish, so
a flood of them (a looping script, anyone who may publish on the broker) must not become a flood
of either. A command over the limit is dropped and counted
(``status.mqtt.commands_refused``, the metrics); the log says so in one line, then in one
summary line per interval while it lasts (log_summary.py).
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from navbridge.core.state import CalibrationChanged, MqttCounts, StateView, TranslatedFrame
from navbridge.log_summary import LogSummary
from navbridge.mavlink.gpstime import nav_gps_time
from navbridge.mavlink.rates import RateLimiter
from navbridge.mavlink.request_limit import COMMAND_BURST, COMMAND_RATE, RequestLimiter
from navbridge.mqtt.commands import CommandError, parse_magcal_command
from navbridge.mqtt.payloads import (
    last_command,
    magcal_payload,
    mav_result_name,
    nav_payload,
    offline_payload,
    snapshot_status,
    versions,
)
from navbridge.nav.frames import NavFrame

if TYPE_CHECKING:
    from navbridge.config import MqttConfig

log = logging.getLogger("navbridge.mqtt")

# A MAG_CAL command from outside MAVLink (command, params, source) -> MAV_RESULT, its output
# applied by the daemon.
Calibrate = Callable[[int, list[float], str], int]
_SHOWN_PAYLOAD = 60  # characters of a rejected command shown in the log
_TOPIC = "cmd/magcal"


class CommandLimit:
    """One face's commands from outside MAVLink (MQTT's cmd/magcal, the web console's): one
    token bucket for all who send them, ``COMMAND_BURST`` in a row then ``COMMAND_RATE`` per
    second. A refusal is counted; the log says so in one line, then in one summary line per
    interval while they last. ``name`` and ``where`` (`` on cmd/magcal``) begin its lines."""

    def __init__(
        self,
        logger: logging.Logger,
        name: str,
        where: str = "",
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._limiter = RequestLimiter(
            COMMAND_RATE, COMMAND_BURST, COMMAND_RATE, COMMAND_BURST, max_sources=1
        )
        self._refused = f"{name}: refused a command{where}"
        self._refusals = LogSummary(
            logger,
            logging.WARNING,
            lambda count, seconds: (
                f"{name}: refused {count} more commands{where} in the last {seconds:.0f} s"
            ),
            first=1,
            clock=clock,
        )

    def allow(self, now: float) -> bool:
        """Whether a command at ``now`` may be acted on (and spends its token)."""
        if self._limiter.allow(None, now):
            return True
        self._refusals.event(
            "%s: more than %g in a row or %g per second; the refusals are counted, one line "
            "every %.0f s while they last",
            self._refused,
            COMMAND_BURST,
            COMMAND_RATE,
            self._refusals.interval,
        )
        return False

    @property
    def refused(self) -> int:
        return self._limiter.stats.dropped

    def close(self) -> None:
        """Say what was refused since the last summary."""
        self._refusals.close()


class MqttService:
    def __init__(
        self,
        config: MqttConfig,
        state: StateView,
        calibrate: Calibrate,
        clock: Callable[[], float] = time.monotonic,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        from navbridge.mqtt.broker import BrokerConnection

        self.state = state
        self._calibrate = calibrate
        self.clock = clock
        self.wall_clock = wall_clock
        self.device_id = config.effective_device_id
        self.versions = versions()
        # mqtt.rate 0 means every frame; RateLimiter spells that inf.
        self._limiter = RateLimiter(config.rate or math.inf)
        self._started = clock()
        # The latest frame, for what the status shows of it (its length, fix and AHRS names).
        self._last_frame: NavFrame | None = None
        self._last_command: dict[str, Any] | None = None
        self._magcal_scheduled = False
        self._magcal_published: dict[str, Any] | None = None
        self.command_limit = CommandLimit(log, "mqtt", f" on {_TOPIC}")
        self.broker = BrokerConnection(
            config,
            status=self.status,
            offline=offline_payload(self.device_id, self.versions),
            on_command=self.on_command,
        )

    # -- device -> broker ---------------------------------------------------------------------

    def on_frames(self, frames: list[TranslatedFrame], now: float, unix_now: float) -> None:
        """The frames of a read, from the core, each with the translator's verdict."""
        for frame, valid in frames:
            self.on_frame(frame, now, unix_now, valid)

    def on_frame(self, frame: NavFrame, now: float, unix_now: float, valid: bool) -> None:
        """A frame; ``valid``: whether its lat/lon are a position, as the translator ruled (so
        MQTT and MAVLink agree; the GPS clock fields are trusted from the same moment)."""
        self._last_frame = frame
        if not self._limiter.ready(now):
            return
        try:
            gps_time = None
            if valid:
                gps_time = nav_gps_time(frame, unix_now)
            payload = nav_payload(frame, unix_now, gps_time, valid)
        except Exception as exc:  # never let MQTT disturb the serial path
            log.debug("mqtt: nav payload failed: %s", exc, exc_info=True)
            return
        self.broker.offer_nav(payload)

    def status(self) -> dict[str, Any]:
        snapshot = self.state.snapshot()
        # This side's counters as of now: the snapshot's may be from before this side was made.
        snapshot = dataclasses.replace(snapshot, mqtt=self.counts())
        return snapshot_status(
            snapshot,
            self._last_frame,
            device_id=self.device_id,
            versions=self.versions,
            unix_now=self.wall_clock(),
            uptime=snapshot.now - self._started,
        )

    def counts(self) -> MqttCounts:
        """This side's counters, for the state snapshot (the metrics read them there)."""
        broker = self.broker
        return MqttCounts(
            connected=broker.connected,
            published=broker.stats.published,
            dropped=broker.outbox.dropped,
            queued=len(broker.outbox),
            connects=broker.stats.connects,
            commands_refused=self.command_limit.refused,
        )

    # -- calibration --------------------------------------------------------------------------

    def on_command(self, payload: bytes, retained: bool) -> None:
        """A message on cmd/magcal: drive the same MagCalMachine as MAVLink does."""
        if not self.command_limit.allow(self.clock()):
            return
        shown = payload[:_SHOWN_PAYLOAD].decode("utf-8", "replace")
        if retained:
            # A retained command would replay at every (re)connect: a calibration started by
            # a reboot is a surprise nobody wants.
            log.warning("mqtt: ignored a retained command on cmd/magcal: %r", shown)
            return
        try:
            request = parse_magcal_command(payload)
        except CommandError as exc:
            log.warning("mqtt: ignored cmd/magcal %r: %s", shown, exc)
            return
        # The command's CalibrationChanged (on_event) records it for the magcal payload.
        result = self._calibrate(request.command, list(request.params), "mqtt")
        log.info("mqtt: magcal %s: %s", request.action, mav_result_name(result))

    def on_event(self, event: object) -> None:
        """The core's events: the calibration's are published (coalesced); the rest are in
        the next status."""
        if not isinstance(event, CalibrationChanged):
            return
        if event.command is not None and (
            answered := last_command(event.command, self.wall_clock())
        ):
            self._last_command = answered
        self._schedule_magcal()

    def _schedule_magcal(self) -> None:
        # One snapshot per event-loop turn, however many messages one 0xA1 caused.
        if self._magcal_scheduled:
            return
        self._magcal_scheduled = True
        try:
            asyncio.get_running_loop().call_soon(self._publish_magcal)
        except RuntimeError:  # no loop (a synchronous caller): publish now
            self._publish_magcal()

    def _publish_magcal(self) -> None:
        self._magcal_scheduled = False
        try:
            payload = magcal_payload(
                self.state.snapshot().calibration.detail, self.wall_clock(), self._last_command
            )
        except Exception as exc:
            log.debug("mqtt: magcal payload failed: %s", exc, exc_info=True)
            return
        unchanged = dict(payload, time=None)
        if unchanged == self._magcal_published:
            return
        self._magcal_published = unchanged
        self.broker.offer_magcal(payload)

    # -- running ------------------------------------------------------------------------------

    async def run(self) -> None:
        await self.broker.run()

    def stop(self) -> None:
        self.command_limit.close()
        self.broker.stop()
