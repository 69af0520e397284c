"""The broker connection: the only module that talks to a broker (through aiomqtt).

``BrokerConnection`` keeps a connection for as long as ``run()`` runs. The bridge hands it
ready-made payloads with ``offer_nav`` / ``offer_magcal``, which never block and never raise:
nav messages wait in a bounded :class:`~navbridge.mqtt.outbox.Outbox` that drops the oldest, and the
calibration snapshot is latest-wins (each one is the whole state). While connected the link
publishes them, republishes the retained ``status`` every :data:`STATUS_INTERVAL` seconds, and
hands every message on ``cmd/magcal`` to a callback.

The broker may be absent at start, go away and come back: the link reconnects with exponential
backoff (1 s doubling to 30 s), logging one line when the state changes, not one per attempt.
The last will sets ``status`` offline (retained) if the daemon dies; a clean stop publishes the
same before disconnecting, bounded by :data:`STOP_GRACE` so a dead broker cannot hold up exit.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import os
import ssl
import urllib.parse
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import aiomqtt

from navbridge.config import ConfigError, MqttConfig
from navbridge.mqtt.outbox import Outbox

log = logging.getLogger("navbridge.mqtt")

PASSWORD_ENV = "NAVBRIDGE_MQTT_PASSWORD"
STATUS_INTERVAL = 5.0
BACKOFF_MIN = 1.0
BACKOFF_MAX = 30.0
STOP_GRACE = 3.0  # seconds a clean stop may spend telling the broker we are going
KEEPALIVE = 15  # seconds; the broker fires the will this long (x1.5) after a silent death
STATE_QOS = 1  # status and magcal are state a dashboard must not miss, whatever mqtt.qos says
_TOPIC_FORBIDDEN = ("+", "#", "\0")

Payload = Mapping[str, Any]


@dataclass(frozen=True, slots=True)
class Topics:
    base: str

    @property
    def nav(self) -> str:
        return f"{self.base}/nav"

    @property
    def status(self) -> str:
        return f"{self.base}/status"

    @property
    def magcal(self) -> str:
        return f"{self.base}/magcal"

    @property
    def command(self) -> str:
        return f"{self.base}/cmd/magcal"


@dataclass(frozen=True, slots=True)
class BrokerSettings:
    host: str
    port: int
    tls: bool
    username: str | None
    password: str | None
    ca_file: Path | None

    def __str__(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{'mqtts' if self.tls else 'mqtt'}://{host}:{self.port}"


def broker_settings(config: MqttConfig, environ: Mapping[str, str] = os.environ) -> BrokerSettings:
    """Where and how to connect, from ``mqtt.url`` and the credentials; ConfigError if wrong.

    The password never comes from the command line (where ``ps`` and shell histories show it):
    a password in the URL is rejected, and it is read from ``mqtt.password_file`` or the
    NAVBRIDGE_MQTT_PASSWORD environment variable instead.
    """
    if not config.url:
        raise ConfigError("mqtt.url: not set")
    try:
        url = urllib.parse.urlsplit(config.url)
        port = url.port
    except ValueError as exc:
        raise ConfigError(f"mqtt.url: {config.url!r}: {exc}") from None
    if url.password is not None:
        raise ConfigError(
            "mqtt.url: do not put the password in the URL (it would show in the process list); "
            f"use mqtt.password_file or the {PASSWORD_ENV} environment variable"
        )
    if not url.hostname:
        raise ConfigError(f"mqtt.url: {config.url!r} names no host")
    if url.path not in ("", "/") or url.query or url.fragment:
        raise ConfigError(f"mqtt.url: {config.url!r}: only mqtt[s]://[user@]host[:port]")
    tls = url.scheme == "mqtts"
    if config.ca_file is not None and not tls:
        raise ConfigError("mqtt.ca_file: only used with an mqtts:// URL")
    username = urllib.parse.unquote(url.username) if url.username else config.username
    password: str | None = None
    if config.password_file is not None:
        try:
            password = config.password_file.read_text(encoding="utf-8").rstrip("\r\n")
        except (OSError, UnicodeDecodeError) as exc:
            reason = getattr(exc, "strerror", None) or exc
            raise ConfigError(f"mqtt.password_file: {config.password_file}: {reason}") from None
    elif environ.get(PASSWORD_ENV):
        password = environ[PASSWORD_ENV]
    if password is not None and username is None:
        raise ConfigError("mqtt.username: a password is set but no user name")
    return BrokerSettings(
        host=url.hostname,
        port=port or (8883 if tls else 1883),
        tls=tls,
        username=username,
        password=password,
        ca_file=config.ca_file,
    )


def topic_base(config: MqttConfig) -> str:
    """``<prefix>/<device_id>``; ConfigError for a prefix or id no topic may contain."""
    prefix = config.topic_prefix.strip("/")
    device_id = config.effective_device_id
    for key, value in (("mqtt.topic_prefix", prefix), ("mqtt.device_id", device_id)):
        if not value or any(c in value for c in _TOPIC_FORBIDDEN):
            raise ConfigError(f"{key}: {value!r} cannot be part of an MQTT topic")
    if "/" in device_id:
        raise ConfigError(f"mqtt.device_id: {device_id!r} must not contain '/'")
    return f"{prefix}/{device_id}"


def _tls_context(settings: BrokerSettings) -> ssl.SSLContext | None:
    if not settings.tls:
        return None
    try:
        return ssl.create_default_context(
            cafile=str(settings.ca_file) if settings.ca_file else None
        )
    except (OSError, ssl.SSLError) as exc:
        reason = getattr(exc, "strerror", None) or exc
        raise ConfigError(f"mqtt.ca_file: {settings.ca_file}: {reason}") from None


@dataclass(slots=True)
class BrokerStats:
    published: int = 0
    connects: int = 0
    errors: int = 0  # payloads that could not be serialised (a bug, never expected)


class BrokerConnection:
    """The broker connection; see the module docstring."""

    def __init__(
        self,
        config: MqttConfig,
        *,
        status: Callable[[], Payload],
        offline: Payload,
        on_command: Callable[[bytes, bool], None],
        environ: Mapping[str, str] = os.environ,
    ) -> None:
        """``status()`` makes the online status; ``offline`` is the last will's payload;
        ``on_command(payload, retained)`` gets every message on ``cmd/magcal``."""
        self.settings = broker_settings(config, environ)
        self.topics = Topics(topic_base(config))
        self._tls = _tls_context(self.settings)
        self._qos = config.qos
        self._status = status
        self._offline = json.dumps(offline, separators=(",", ":")).encode()
        self._on_command = on_command
        self.outbox: Outbox[bytes] = Outbox(config.queue_size)
        self._magcal: bytes | None = None  # the latest calibration snapshot not yet published
        self._wake = asyncio.Event()
        self._stop = asyncio.Event()
        self.connected = False
        self.stats = BrokerStats()

    # -- the hot path: never blocks, never raises ---------------------------------------------

    def offer_nav(self, payload: Payload) -> None:
        data = self._encode(payload)
        if data is not None:
            self.outbox.put(data)
            self._wake.set()

    def offer_magcal(self, payload: Payload) -> None:
        data = self._encode(payload)
        if data is not None:
            self._magcal = data
            self._wake.set()

    def _encode(self, payload: Payload) -> bytes | None:
        try:
            # allow_nan=False: a NaN that slipped through is a bug, not invalid JSON on the wire.
            return json.dumps(payload, separators=(",", ":"), allow_nan=False).encode()
        except (TypeError, ValueError) as exc:
            self.stats.errors += 1
            if self.stats.errors == 1:
                log.error("mqtt: a payload could not be serialised (%s); dropped", exc)
            return None

    def stop(self) -> None:
        """Ask ``run()`` to say offline, disconnect and return."""
        self._stop.set()
        self._wake.set()

    # -- the connection -----------------------------------------------------------------------

    async def run(self) -> None:
        """Connect, publish and reconnect until :meth:`stop`; never raises (but cancellation)."""
        loop_task = asyncio.ensure_future(self._loop())
        stop_task = asyncio.ensure_future(self._stop.wait())
        try:
            await asyncio.wait({loop_task, stop_task}, return_when=asyncio.FIRST_COMPLETED)
            if not loop_task.done():
                # The loop says goodbye to the broker itself; give it a moment, not forever.
                await asyncio.wait({loop_task}, timeout=STOP_GRACE)
        finally:
            await _cancel_all([loop_task, stop_task])
            self.connected = False

    async def _loop(self) -> None:
        backoff = BACKOFF_MIN
        state = "starting"  # starting | up | down: one log line per change
        while not self._stop.is_set():
            try:
                async with self._client() as client:
                    self.connected = True
                    self.stats.connects += 1
                    backoff = BACKOFF_MIN
                    log.info(
                        "mqtt: connected to %s, publishing under %s/",
                        self.settings,
                        self.topics.base,
                    )
                    state = "up"
                    await self._session(client)
                    # A clean stop: the calibration's last state (a stop cancels one under
                    # way), then offline, retained, then a graceful disconnect (no will).
                    if (magcal := self._magcal) is not None:
                        self._magcal = None
                        await client.publish(self.topics.magcal, magcal, qos=STATE_QOS, retain=True)
                        self.stats.published += 1
                    await client.publish(
                        self.topics.status, self._offline, qos=STATE_QOS, retain=True
                    )
                    self.stats.published += 1
                    log.info("mqtt: status offline published; disconnecting")
                    return
            except aiomqtt.MqttError as exc:
                reason = str(exc) or type(exc).__name__
            except Exception as exc:  # MQTT must never take the daemon down with it
                reason = f"{type(exc).__name__}: {exc}"
                log.debug("mqtt: unexpected error", exc_info=True)
            self.connected = False
            if state == "up":
                log.warning("mqtt: lost %s: %s; reconnecting", self.settings, reason)
            elif state == "starting":
                log.warning(
                    "mqtt: cannot reach %s: %s; retrying every %.0f s at most",
                    self.settings,
                    reason,
                    BACKOFF_MAX,
                )
            else:
                log.debug("mqtt: still cannot reach %s: %s", self.settings, reason)
            state = "down"
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._stop.wait(), backoff)
            backoff = min(backoff * 2, BACKOFF_MAX)

    def _client(self) -> aiomqtt.Client:
        s = self.settings
        return aiomqtt.Client(
            s.host,
            s.port,
            username=s.username,
            password=s.password,
            will=aiomqtt.Will(self.topics.status, self._offline, qos=STATE_QOS, retain=True),
            tls_context=self._tls,
            keepalive=KEEPALIVE,
            timeout=10,
            # paho's own chatter only at debug; our lines say what matters.
            logger=logging.getLogger("navbridge.mqtt.client"),
        )

    async def _session(self, client: aiomqtt.Client) -> None:
        """One connection's work, until stop (returns) or the broker goes (MqttError)."""
        await self._publish_status(client)
        await client.subscribe(self.topics.command, qos=STATE_QOS)
        tasks = [
            asyncio.ensure_future(self._drain(client)),
            asyncio.ensure_future(self._status_loop(client)),
            asyncio.ensure_future(self._commands(client)),
            asyncio.ensure_future(self._stop.wait()),
        ]
        try:
            done, _ = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        finally:
            await _cancel_all(tasks)
        for task in done:
            if not task.cancelled() and (exc := task.exception()) is not None:
                raise exc

    async def _publish_status(self, client: aiomqtt.Client) -> None:
        data = self._encode({**self._status(), "online": True})
        if data is not None:
            await client.publish(self.topics.status, data, qos=STATE_QOS, retain=True)
            self.stats.published += 1

    async def _status_loop(self, client: aiomqtt.Client) -> None:
        while not self._stop.is_set():
            await asyncio.sleep(STATUS_INTERVAL)
            await self._publish_status(client)

    async def _drain(self, client: aiomqtt.Client) -> None:
        outbox = self.outbox
        # Checked each turn because Python 3.11's wait_for (inside aiomqtt's publish) can
        # swallow a cancellation that coincides with the broker's PUBACK.
        while not self._stop.is_set():
            magcal = self._magcal
            if magcal is not None:
                self._magcal = None
                try:
                    await client.publish(self.topics.magcal, magcal, qos=STATE_QOS, retain=True)
                except BaseException:
                    if self._magcal is None:
                        self._magcal = magcal  # not superseded meanwhile: publish it next time
                    raise
                self.stats.published += 1
                continue
            data = outbox.get()
            if data is None:
                self._wake.clear()
                await self._wake.wait()
                continue
            try:
                await client.publish(self.topics.nav, data, qos=self._qos)
            except BaseException:
                outbox.put_back(data)
                raise
            self.stats.published += 1

    async def _commands(self, client: aiomqtt.Client) -> None:
        async for message in client.messages:
            if not message.topic.matches(self.topics.command):
                continue
            payload = message.payload
            if isinstance(payload, str):
                payload = payload.encode()
            elif not isinstance(payload, bytes | bytearray):
                payload = b"" if payload is None else str(payload).encode()
            try:
                self._on_command(bytes(payload), bool(message.retain))
            except Exception as exc:  # a command must never end the session
                log.error("mqtt: command failed: %s: %s", type(exc).__name__, exc)


async def _cancel_all(tasks: Sequence[asyncio.Future[Any]]) -> None:
    """Cancel ``tasks`` and wait for them, cancelling again any that ignored it.

    A task can survive one cancel() when the cancellation is swallowed by asyncio.wait_for on
    Python 3.11 (the awaited operation finished at the same moment); it then runs on until it
    next awaits, where the repeated cancel() reaches it.
    """
    pending = {t for t in tasks if not t.done()}
    while pending:
        for task in pending:
            task.cancel()
        _, pending = await asyncio.wait(pending, timeout=0.1)
    for task in tasks:
        if not task.cancelled():
            task.exception()  # retrieved, so asyncio does not log it as never retrieved
