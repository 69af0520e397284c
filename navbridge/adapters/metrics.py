"""Prometheus metrics at ``http://HOST:PORT/metrics``, opt-in (``[metrics] listen``, ``--metrics``).

Nothing is counted for this on the hot path: :class:`BridgeCollector` reads, at scrape time, the
counters the bridge keeps anyway (DecoderStats, messages out by type, InboundStats, the UDP
endpoints, the MQTT outbox, the translator's and the calibration's summaries).

The HTTP server is a small asyncio one on the bridge's own event loop, not prometheus_client's
threaded server: a scrape then reads those counters between two callbacks, never half-way through
one (a thread would race the loop, and the translator's summary is not read-only), and a wedged
loop shows as a failed scrape as well as a watchdog restart.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
from collections.abc import Iterator
from typing import TYPE_CHECKING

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
from navbridge.config import parse_listen
from navbridge.mavlink.magcal import State as MagCalState
from navbridge.nav.frames import MAGCAL_COMMAND_ID, MAGCAL_STATUS_ID, NAV_FRAME_ID

if TYPE_CHECKING:
    from navbridge.app import Bridge

log = logging.getLogger("navbridge.metrics")

_FRAME_NAMES = {
    NAV_FRAME_ID: "nav",
    MAGCAL_STATUS_ID: "magcal_status",
    MAGCAL_COMMAND_ID: "magcal_command",
}
# A request head larger than this, or slower than this, is not a scraper: close the connection.
_MAX_HEAD = 16 * 1024
_HEAD_TIMEOUT = 5.0


class BridgeCollector(Collector):
    """Every navbridge_* metric, read from the bridge when Prometheus scrapes."""

    def __init__(self, bridge: Bridge) -> None:
        self.bridge = bridge

    def collect(self) -> Iterator[Metric]:
        bridge = self.bridge
        yield InfoMetricFamily("navbridge_build", "navbridge version", {"version": __version__})
        yield from self._serial(bridge)
        yield from self._device(bridge)
        yield from self._mavlink(bridge)
        if bridge.mqtt is not None:
            yield from self._mqtt(bridge)
        state = StateSetMetricFamily(
            "navbridge_magcal_state", "Compass calibration state (1 for the current one)"
        )
        current = bridge.magcal.state
        state.add_metric([], {s.value: s is current for s in MagCalState})
        yield state

    def _serial(self, bridge: Bridge) -> Iterator[Metric]:
        st = bridge.decoder.stats
        yield _gauge(
            "navbridge_serial_connected",
            "1 while the serial port is open",
            float(bridge.serial.connected),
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

    def _device(self, bridge: Bridge) -> Iterator[Metric]:
        s = bridge.translator.summary
        age = s["last_frame_age"]
        yield _gauge(
            "navbridge_device_silent",
            "1 while no frame came for device.silent_timeout (or none ever)",
            float(s["silent"]),
        )
        yield _gauge(
            "navbridge_device_last_frame_age_seconds",
            "Seconds since the last NAV frame (NaN before the first)",
            math.nan if age is None else age,
        )
        yield _gauge(
            "navbridge_device_frame_rate_hz", "NAV frames per second", s["frame_rate_hz"] or 0.0
        )
        fix, sats = s["fix_type"], s["satellites"]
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

    def _mavlink(self, bridge: Bridge) -> Iterator[Metric]:
        out = CounterMetricFamily(
            "navbridge_mavlink_messages_sent",
            "MAVLink messages sent (once to every endpoint), by type",
            labels=["type"],
        )
        for name, count in sorted(bridge.messages_out.items()):
            out.add_metric([name], count)
        yield out
        inbound = bridge.inbound
        yield CounterMetricFamily(
            "navbridge_mavlink_datagrams_received",
            "UDP datagrams received",
            value=inbound.datagrams,
        )
        yield CounterMetricFamily(
            "navbridge_mavlink_messages_received",
            "MAVLink messages received and parsed",
            value=inbound.messages,
        )
        yield CounterMetricFamily(
            "navbridge_mavlink_bad",
            "Unparsable MAVLink input (bad bytes, CRCs, undecodable messages)",
            value=inbound.bad,
        )
        commands = CounterMetricFamily(
            "navbridge_mavlink_commands",
            "COMMAND_LONG/INT received: handled, unsupported (both ACKed), or for another",
            labels=["result"],
        )
        cs = bridge.commands.stats
        commands.add_metric(["handled"], cs.commands - cs.unsupported)
        commands.add_metric(["unsupported"], cs.unsupported)
        commands.add_metric(["not_for_us"], cs.not_for_us)
        commands.add_metric(["denied"], cs.denied)
        yield commands
        yield CounterMetricFamily(
            "navbridge_mavlink_requests_dropped",
            "Requests over the per-source or overall rate limit: not answered, never sent on",
            value=bridge.requests.stats.dropped,
        )
        sent = CounterMetricFamily(
            "navbridge_udp_datagrams_sent", "Datagrams sent, by endpoint", labels=["endpoint"]
        )
        errors = CounterMetricFamily(
            "navbridge_udp_send_errors",
            "Send errors (e.g. ICMP port unreachable), by endpoint",
            labels=["endpoint"],
        )
        peers = GaugeMetricFamily(
            "navbridge_udp_peers", "Where each endpoint sends now", labels=["endpoint"]
        )
        peers_dropped = CounterMetricFamily(
            "navbridge_udp_peers_dropped",
            "udpin peers dropped for a new one, mavlink.max_peers being reached, by endpoint",
            labels=["endpoint"],
        )
        for ep in bridge.endpoints:
            label = [str(ep.endpoint)]
            sent.add_metric(label, ep.datagrams_out)
            errors.add_metric(label, ep.send_errors)
            peers.add_metric(label, len(ep.peers()))
            peers_dropped.add_metric(label, ep.peers_dropped)
        yield from (sent, errors, peers, peers_dropped)

    def _mqtt(self, bridge: Bridge) -> Iterator[Metric]:
        assert bridge.mqtt is not None
        link = bridge.mqtt.link
        yield _gauge("navbridge_mqtt_connected", "1 while the broker is connected", link.connected)
        yield CounterMetricFamily(
            "navbridge_mqtt_published", "MQTT messages published", value=link.stats.published
        )
        yield CounterMetricFamily(
            "navbridge_mqtt_dropped",
            "MQTT messages dropped, oldest first, while the broker was slow or away",
            value=link.outbox.dropped,
        )
        yield _gauge("navbridge_mqtt_queued", "MQTT messages waiting", len(link.outbox))
        yield CounterMetricFamily(
            "navbridge_mqtt_connects", "Connections made to the broker", value=link.stats.connects
        )
        yield CounterMetricFamily(
            "navbridge_mqtt_commands_refused",
            "Messages on cmd/magcal over the commands' rate limit: dropped unread",
            value=bridge.mqtt.command_limit.stats.dropped,
        )


def _gauge(name: str, doc: str, value: float) -> GaugeMetricFamily:
    return GaugeMetricFamily(name, doc, value=float(value))


def registry_for(bridge: Bridge) -> CollectorRegistry:
    """The bridge's metrics and the process's (CPU, memory, open files, start time)."""
    registry = CollectorRegistry(auto_describe=False)
    registry.register(BridgeCollector(bridge))
    ProcessCollector(registry=registry)
    return registry


class MetricsServer:
    """``GET /metrics`` over HTTP/1.1, one response per connection."""

    def __init__(self, listen: str, registry: CollectorRegistry) -> None:
        self.host, self.port = parse_listen(listen)
        self.registry = registry
        self._server: asyncio.Server | None = None

    async def open(self) -> None:
        """Bind; raises OSError (address in use, bad host) for the caller to report."""
        self._server = await asyncio.start_server(self._serve, self.host, self.port)

    @property
    def address(self) -> tuple[str, int] | None:
        if self._server is None or not self._server.sockets:
            return None
        return self._server.sockets[0].getsockname()[:2]

    def close(self) -> None:
        if self._server is not None:
            self._server.close()
            self._server = None

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            head = await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), _HEAD_TIMEOUT)
            if len(head) <= _MAX_HEAD:
                writer.write(self._respond(head))
                await writer.drain()
        except (TimeoutError, asyncio.IncompleteReadError, asyncio.LimitOverrunError, OSError):
            pass  # a client that went away or never spoke: nothing to tell anyone
        finally:
            writer.close()
            with contextlib.suppress(OSError):
                await writer.wait_closed()

    def _respond(self, head: bytes) -> bytes:
        lines = head.decode("latin-1").split("\r\n")
        parts = lines[0].split()
        headers = {}
        for line in lines[1:]:
            name, _, value = line.partition(":")
            headers[name.strip().lower()] = value.strip()
        if len(parts) != 3:
            return _response(400, "text/plain", b"bad request\n")
        method, target, _ = parts
        if method not in ("GET", "HEAD"):
            return _response(405, "text/plain", b"GET only\n", extra="Allow: GET, HEAD\r\n")
        path = target.split("?", 1)[0]
        if path == "/":
            body = b'<html><body><a href="/metrics">/metrics</a></body></html>\n'
            return _response(200, "text/html", body, head_only=method == "HEAD")
        if path != "/metrics":
            return _response(404, "text/plain", b"not found; try /metrics\n")
        try:
            encoder, content_type = choose_encoder(headers.get("accept", ""))
            body = encoder(self.registry)
        except Exception:  # a bug in a collector must not take the daemon down with it
            log.exception("metrics: could not collect")
            return _response(500, "text/plain", b"could not collect; see the log\n")
        return _response(200, content_type, body, head_only=method == "HEAD")


_REASONS = {200: "OK", 400: "Bad Request", 404: "Not Found", 405: "Method Not Allowed"}


def _response(
    status: int, content_type: str, body: bytes, *, head_only: bool = False, extra: str = ""
) -> bytes:
    reason = _REASONS.get(status, "Internal Server Error")
    head = (
        f"HTTP/1.1 {status} {reason}\r\nContent-Type: {content_type}\r\n"
        f"Content-Length: {len(body)}\r\nConnection: close\r\n{extra}\r\n"
    )
    return head.encode("latin-1") + (b"" if head_only else body)
