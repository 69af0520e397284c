"""Prometheus metrics at ``http://HOST:PORT/metrics``, opt-in (``[metrics] listen``, ``--metrics``).

Nothing is counted for this on the hot path: :class:`BridgeCollector` reads, at scrape time, one
snapshot of the state (core/state.py: the counters the daemon keeps anyway, the device's state
as the translator decided it, the calibration's, the UDP endpoints', MQTT's), the same snapshot
MAVLink, MQTT and STATUS= read.

The HTTP server is aiohttp's, on the bridge's own event loop, not prometheus_client's threaded
server: a scrape then takes its snapshot between two callbacks, never half-way through one (a
thread would race the loop), and a wedged loop shows as a failed scrape as well as a watchdog
restart.

Anyone who can reach the port can connect, so the connections are bounded as the web console's
are (web/connections.py), with limits for a scraper's few small requests: at most
``MAX_CONNECTIONS`` open at once (one more is closed as soon as it is accepted, and the log says
so once per interval); a request head must be complete within ``HEAD_TIMEOUT`` s of the accept,
and the next one within ``IDLE_TIMEOUT`` s of an answer; a request line or header over
``MAX_LINE`` bytes, or more than ``MAX_HEADERS`` headers, is answered 400 with nothing logged
(web/connections.py's ServerLog). The console's Gate does the gating, with this endpoint's cap
and head deadline (its own cap is sized for pages: hundreds of connections) and log lines that
speak of the metrics.
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Iterator

from aiohttp import web
from prometheus_client.core import (
    CollectorRegistry,
    CounterMetricFamily,
    GaugeMetricFamily,
    InfoMetricFamily,
    Metric,
    StateSetMetricFamily,
)
from prometheus_client.exposition import choose_encoder
from prometheus_client.process_collector import ProcessCollector
from prometheus_client.registry import Collector

from navbridge import __version__
from navbridge.addresses import parse_listen
from navbridge.core.magcal import State as MagCalState
from navbridge.core.state import Snapshot, StateView
from navbridge.nav.frames import MAGCAL_COMMAND_ID, MAGCAL_STATUS_ID, NAV_FRAME_ID
from navbridge.web.connections import SHUTDOWN_TIMEOUT, Gate, ServerLog

log = logging.getLogger("navbridge.metrics")

_FRAME_NAMES = {
    NAV_FRAME_ID: "nav",
    MAGCAL_STATUS_ID: "magcal_status",
    MAGCAL_COMMAND_ID: "magcal_command",
}
# A scraper asks for one small page every few seconds at most: anything slower, longer, or more
# at once is not one.
HEAD_TIMEOUT = 5.0  # s from accept to the end of the first request head
IDLE_TIMEOUT = 5.0  # s from an answer to the end of the next head (keep-alive)
MAX_LINE = 4096  # bytes of the request line, and of each header (a bearer token fits)
MAX_HEADERS = 32
# Prometheus servers (one connection each, two for a redundant pair) and someone with curl.
MAX_CONNECTIONS = 16
BACKLOG = 16  # connections accepted in one wake-up of the loop
_INDEX = b'<html><body><a href="/metrics">/metrics</a></body></html>\n'


class BridgeCollector(Collector):
    """Every navbridge_* metric, from one state snapshot per scrape."""

    def __init__(self, state: StateView) -> None:
        self.state = state

    def collect(self) -> Iterator[Metric]:
        snapshot = self.state.snapshot()
        yield InfoMetricFamily("navbridge_build", "navbridge version", {"version": __version__})
        yield from self._serial(snapshot)
        yield from self._device(snapshot)
        yield from self._mavlink(snapshot)
        if snapshot.loop is not None:
            yield _gauge(
                "navbridge_loop_lag_seconds",
                "The longest the event loop ran callbacks without looking at its sockets and "
                "the serial port, over the last 10 to 20 s",
                snapshot.loop.lag,
            )
            yield _gauge(
                "navbridge_loop_lag_max_seconds",
                "The same, the longest since the daemon was up",
                snapshot.loop.lag_max,
            )
            yield CounterMetricFamily(
                "navbridge_loop_wakeups",
                "The event loop's polls that returned (for a frame, a datagram or a timer)",
                value=snapshot.loop.wakeups,
            )
        if snapshot.mqtt is not None:
            yield from self._mqtt(snapshot)
        state = StateSetMetricFamily(
            "navbridge_magcal_state", "Compass calibration state (1 for the current one)"
        )
        current = snapshot.calibration.state
        state.add_metric([], {s.value: s.value == current for s in MagCalState})
        yield state

    def _serial(self, snapshot: Snapshot) -> Iterator[Metric]:
        st = snapshot.decoder
        yield _gauge(
            "navbridge_serial_connected",
            "1 while the serial port is open",
            float(snapshot.serial.connected),
        )
        yield CounterMetricFamily(
            "navbridge_serial_bytes_received", "Bytes read from the device", value=st.bytes_received
        )
        yield CounterMetricFamily(
            "navbridge_serial_bytes_skipped",
            "Bytes that were not part of a decoded frame (noise, false headers, rejected frames)",
            value=st.bytes_skipped,
        )
        decoded = CounterMetricFamily(
            "navbridge_frames_decoded", "Device frames decoded, by frame", labels=["frame"]
        )
        for frame_id in sorted(set(_FRAME_NAMES) | set(st.frames)):
            name = _FRAME_NAMES.get(frame_id, f"0x{frame_id:02X}")
            decoded.add_metric([name], st.frames.get(frame_id, 0))
        yield decoded
        dropped = CounterMetricFamily(
            "navbridge_frames_dropped", "Device frames rejected, by reason", labels=["reason"]
        )
        dropped.add_metric(["checksum"], st.bad_checksum)
        dropped.add_metric(["length"], st.bad_length)
        dropped.add_metric(["unknown_id"], st.unknown_id)
        yield dropped
        yield CounterMetricFamily(
            "navbridge_frames_odd_length",
            "Frames of an undocumented length, decoded by their known prefix",
            value=st.odd_length,
        )

    def _device(self, snapshot: Snapshot) -> Iterator[Metric]:
        s = snapshot.device
        age = snapshot.last_frame_age
        yield _gauge(
            "navbridge_device_silent",
            "1 while no frame came for the silent timeout in force (or none ever)",
            float(s.silent),
        )
        yield _gauge(
            "navbridge_device_last_frame_age_seconds",
            "Seconds since the last NAV frame (NaN before the first)",
            math.nan if age is None else age,
        )
        yield _gauge("navbridge_device_frame_rate_hz", "NAV frames per second", s.frame_rate_hz)
        fix, sats = s.fix_type, s.satellites
        yield _gauge(
            "navbridge_gps_fix_type",
            "MAVLink GPS_FIX_TYPE (3 = 3D fix; NaN before the first frame)",
            math.nan if fix is None else fix,
        )
        yield _gauge(
            "navbridge_gps_satellites",
            "Satellites used (NaN before the first frame)",
            math.nan if sats is None else sats,
        )

    def _mavlink(self, snapshot: Snapshot) -> Iterator[Metric]:
        m = snapshot.mavlink
        out = CounterMetricFamily(
            "navbridge_mavlink_messages_sent",
            "MAVLink messages sent (once to every endpoint), by type",
            labels=["type"],
        )
        for name, count in sorted(m.sent.items()):
            out.add_metric([name], count)
        yield out
        yield CounterMetricFamily(
            "navbridge_mavlink_datagrams_received",
            "UDP datagrams received",
            value=m.datagrams_in,
        )
        yield CounterMetricFamily(
            "navbridge_mavlink_messages_received",
            "MAVLink messages received and parsed",
            value=m.messages_in,
        )
        yield CounterMetricFamily(
            "navbridge_mavlink_bad",
            "Unparsable MAVLink input (bad bytes, CRCs, undecodable messages)",
            value=m.bad_in,
        )
        commands = CounterMetricFamily(
            "navbridge_mavlink_commands",
            "COMMAND_LONG/INT received: handled, unsupported (both ACKed), or for another",
            labels=["result"],
        )
        commands.add_metric(["handled"], m.commands - m.unsupported)
        commands.add_metric(["unsupported"], m.unsupported)
        commands.add_metric(["not_for_us"], m.not_for_us)
        commands.add_metric(["denied"], m.denied)
        yield commands
        yield CounterMetricFamily(
            "navbridge_mavlink_requests_dropped",
            "Requests over the per-source or overall rate limit: not answered, never sent on",
            value=m.requests_dropped,
        )
        sent = CounterMetricFamily(
            "navbridge_udp_datagrams_sent",
            "Datagrams sent (on tcp and serial: writes of whole packets), by endpoint",
            labels=["endpoint"],
        )
        errors = CounterMetricFamily(
            "navbridge_udp_send_errors",
            "Send errors: ICMP port unreachable (udp), writes a serial line did not take, by "
            "endpoint",
            labels=["endpoint"],
        )
        peers = GaugeMetricFamily(
            "navbridge_udp_peers", "Where each endpoint sends now", labels=["endpoint"]
        )
        peers_dropped = CounterMetricFamily(
            "navbridge_udp_peers_dropped",
            "udpin peers and tcpin clients dropped for a new one, mavlink.max_peers being "
            "reached, by endpoint",
            labels=["endpoint"],
        )
        too_slow = CounterMetricFamily(
            "navbridge_endpoint_too_slow",
            "TCP connections closed for not reading what was sent (tcp, tcpin), by endpoint",
            labels=["endpoint"],
        )
        for ep in snapshot.endpoints:
            label = [ep.name]
            sent.add_metric(label, ep.datagrams_out)
            errors.add_metric(label, ep.send_errors)
            peers.add_metric(label, ep.peers)
            peers_dropped.add_metric(label, ep.peers_dropped)
            too_slow.add_metric(label, ep.too_slow)
        yield from (sent, errors, peers, peers_dropped, too_slow)

    def _mqtt(self, snapshot: Snapshot) -> Iterator[Metric]:
        mq = snapshot.mqtt
        assert mq is not None
        yield _gauge("navbridge_mqtt_connected", "1 while the broker is connected", mq.connected)
        yield CounterMetricFamily(
            "navbridge_mqtt_published", "MQTT messages published", value=mq.published
        )
        yield CounterMetricFamily(
            "navbridge_mqtt_dropped",
            "MQTT messages dropped, oldest first, while the broker was slow or away",
            value=mq.dropped,
        )
        yield _gauge("navbridge_mqtt_queued", "MQTT messages waiting", mq.queued)
        yield CounterMetricFamily(
            "navbridge_mqtt_connects", "Connections made to the broker", value=mq.connects
        )
        yield CounterMetricFamily(
            "navbridge_mqtt_commands_refused",
            "Messages on cmd/magcal over the commands' rate limit: dropped unread",
            value=mq.commands_refused,
        )


def _gauge(name: str, doc: str, value: float) -> GaugeMetricFamily:
    return GaugeMetricFamily(name, doc, value=float(value))


def registry_for(state: StateView) -> CollectorRegistry:
    """The daemon's metrics and the process's (CPU, memory, open files, start time)."""
    registry = CollectorRegistry(auto_describe=False)
    registry.register(BridgeCollector(state))
    ProcessCollector(registry=registry)
    return registry


class MetricsServer:
    """``GET /metrics`` (and ``/``, a link to it) over aiohttp, within the limits above."""

    def __init__(self, listen: str, registry: CollectorRegistry) -> None:
        self.host, self.port = parse_listen(listen)
        self.registry = registry
        self._runner: web.AppRunner | None = None
        self._listener: asyncio.Server | None = None
        self._gate: Gate | None = None

    async def open(self) -> None:
        """Bind; raises OSError (address in use, bad host) for the caller to report."""
        app = web.Application()
        app.add_routes([web.get("/metrics", self._metrics), web.get("/", self._index)])
        runner = web.AppRunner(
            app,
            access_log=None,
            handle_signals=False,
            keepalive_timeout=IDLE_TIMEOUT,
            max_line_size=MAX_LINE,
            max_field_size=MAX_LINE,
            max_headers=MAX_HEADERS,
            logger=ServerLog(logging.getLogger("aiohttp.server")),
            shutdown_timeout=SHUTDOWN_TIMEOUT,
        )
        await runner.setup()
        assert runner.server is not None
        gate = Gate(
            runner.server,
            header_timeout=HEAD_TIMEOUT,
            cap=MAX_CONNECTIONS,
            name="metrics",
            logger=log,
        )
        try:
            self._listener = await asyncio.get_running_loop().create_server(
                gate, self.host, self.port, reuse_address=True, backlog=BACKLOG
            )
        except OSError:
            await runner.cleanup()
            raise
        self._runner, self._gate = runner, gate

    @property
    def address(self) -> tuple[str, int] | None:
        if self._listener is None or not self._listener.sockets:
            return None
        return self._listener.sockets[0].getsockname()[:2]

    async def close(self) -> None:
        if self._listener is not None:
            self._listener.close()
            self._listener = None
        if self._gate is not None:
            self._gate.close()
            self._gate = None
        if self._runner is not None:
            await self._runner.cleanup()
            self._runner = None

    async def _index(self, request: web.Request) -> web.Response:
        return web.Response(body=_INDEX, content_type="text/html")

    async def _metrics(self, request: web.Request) -> web.Response:
        try:
            encoder, content_type = choose_encoder(request.headers.get("Accept", ""))
            body = encoder(self.registry)
        except Exception as exc:  # a bug in a collector must not take the daemon down with it
            log.error("metrics: could not collect: %s: %s", type(exc).__name__, exc)
            log.debug("traceback", exc_info=exc)
            return web.Response(status=500, text="could not collect; see the log\n")
        return web.Response(body=body, headers={"Content-Type": content_type})
