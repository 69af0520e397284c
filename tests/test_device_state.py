"""One device state for every reader: HEARTBEAT, the metrics and the MQTT status agree.

The real daemon on a real pty, a real mosquitto broker, pymavlink as the ground station and a
real HTTP scrape. A ground station that changes DEV_SILENT_TMO changes "silent" for all of them.
"""

from __future__ import annotations

import asyncio
import time
import urllib.request
from typing import Any

import pytest
from helpers import Streamer, until_flowing, wait_for, write_config
from mqtt_broker import Subscriber, free_port
from prometheus_client.parser import text_string_to_metric_families
from pymavlink.dialects.v20 import common as mav

DEVICE_ID = "unit1"
STATUS = f"navbridge/{DEVICE_ID}/status"
REAL32 = mav.MAV_PARAM_TYPE_REAL32


async def test_a_silent_timeout_set_by_a_ground_station_holds_for_heartbeat_metrics_and_mqtt(
    start_daemon, device, gcs, broker, tmp_path
) -> None:
    conn, udp_port = gcs
    port = free_port()
    config = write_config(
        tmp_path,
        f'[mqtt]\ndevice_id = "{DEVICE_ID}"\n[device]\nsilent_timeout = 0.5\n'
        "[mavlink.rates]\nheartbeat = 5\n",  # a HEARTBEAT waited for comes sooner
    )
    daemon = start_daemon(
        "run", "--config", str(config), "--serial", device.path,
        "--out", f"udp:127.0.0.1:{udp_port}",
        "--mqtt", broker.url, "--metrics", f"127.0.0.1:{port}",
    )  # fmt: skip
    await asyncio.to_thread(until_flowing, conn, device, 20.0)
    async with Subscriber(broker.port, STATUS) as watcher:
        with Streamer(device, rate=50.0):
            conn.mav.param_set_send(1, 1, b"DEV_SILENT_TMO", 10.0, REAL32)
            got = await asyncio.to_thread(
                wait_for, conn, "PARAM_VALUE", 5.0, lambda m: m.param_id == "DEV_SILENT_TMO"
            )
            assert got.param_value == pytest.approx(10.0)
        # No frame from here; 1 s is more than the file's 0.5 s, less than the 10 s now set.
        stopped = time.monotonic()
        await asyncio.sleep(1.0)
        mark = watcher.mark()
        status = await watcher.wait_for(
            STATUS,
            lambda r: r.json()["online"] and r.json()["device"]["last_frame_age"] >= 1.0,
            since=mark,
        )
    _drain_queued(conn)  # a HEARTBEAT from before may be waiting
    heartbeat = await asyncio.to_thread(wait_for, conn, "HEARTBEAT", 5.0)
    silent_gauge = await asyncio.to_thread(_scrape, port, "navbridge_device_silent")
    assert time.monotonic() - stopped < 10.0  # still within the timeout the GCS set
    device_status = status.json()["device"]
    assert heartbeat.system_status == mav.MAV_STATE_ACTIVE
    assert silent_gauge == 0.0
    assert device_status["silent"] is False
    assert device_status["connected"] is True
    assert "Traceback" not in daemon.log


def _drain_queued(conn: Any) -> None:
    while conn.recv_match(blocking=False) is not None:
        pass


def _scrape(port: int, name: str) -> float:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/metrics", timeout=5) as response:
        text = response.read().decode()
    for family in text_string_to_metric_families(text):
        for sample in family.samples:
            if sample.name == name:
                return sample.value
    raise AssertionError(f"no {name} in the scrape")


class Told:
    """An observer of the Bridge: every event it was told, in order."""

    def __init__(self) -> None:
        self.events: list[object] = []
        self.frames: list[tuple] = []

    def on_event(self, event: object) -> None:
        self.events.append(event)

    def on_frames(self, frames: list, now: float, unix_now: float) -> None:
        self.frames += [(frame, valid, now, unix_now) for frame, valid in frames]

    def take(self, kind: type) -> list:
        events, self.events = self.events, []
        return [e for e in events if isinstance(e, kind)]


def test_the_snapshot_and_its_events_follow_the_timeout_in_force() -> None:
    """In process: the Bridge's snapshot, and the events the core tells as the changes come."""
    from helpers import nav_bytes

    from navbridge.config import Config
    from navbridge.core.state import SILENT, STREAMING, ActivityChanged
    from navbridge.daemon import Bridge

    now = [100.0]
    bridge = Bridge(Config(), clock=lambda: now[0], wall_clock=lambda: 1.7e9 + now[0])
    bridge.serial.connected = True  # never run: no port
    told = Told()
    bridge.observers.append(told)
    bridge.tick()
    assert told.take(ActivityChanged) == []  # the first look is the baseline
    bridge.on_serial_data(nav_bytes())
    # With the frame, not at a later look.
    opened = told.take(ActivityChanged)
    assert [(e.before, e.after) for e in opened] == [("open", STREAMING)]
    assert opened[0].device.frames == 1 and opened[0].device.fix_type == 3
    bridge.core.translator.silent_timeout = 10.0  # as DEV_SILENT_TMO sets it
    now[0] += 2.0
    bridge.tick()
    snapshot = bridge.snapshot()
    assert snapshot.activity == STREAMING and not snapshot.device.silent
    assert snapshot.last_frame_age == 2.0 and snapshot.device.silent_timeout == 10.0
    assert told.take(ActivityChanged) == []
    now[0] += 8.0
    bridge.tick()
    (event,) = told.take(ActivityChanged)
    assert isinstance(event, ActivityChanged) and (event.before, event.after) == (STREAMING, SILENT)
    assert event.device.silent and event.device.silent_timeout == 10.0
    assert bridge.snapshot().activity == SILENT


def test_the_journal_hears_of_a_lost_fix_with_the_frame_that_lost_it(caplog) -> None:
    """In process: the journal's line comes with the frame, not at a later look."""
    import logging

    from helpers import nav_bytes

    from navbridge.config import Config
    from navbridge.daemon import Bridge

    now = [100.0]
    bridge = Bridge(Config(), clock=lambda: now[0], wall_clock=lambda: 1.7e9 + now[0])
    bridge.serial.connected = True  # never run: no port
    bridge.tick()
    with caplog.at_level(logging.INFO, logger="navbridge"):
        bridge.on_serial_data(nav_bytes())
        now[0] += 0.01
        bridge.on_serial_data(nav_bytes(gps_status=1, satellite_num=3))
    lines = [(level, text) for name, level, text in caplog.record_tuples if name == "navbridge"]
    assert lines == [
        (logging.INFO, "device streaming: 3D fix, 14 satellites"),
        (logging.WARNING, "GPS: no fix, 3 satellites"),
    ]


def test_every_observer_gets_the_frames_of_a_read_from_the_core(tmp_path) -> None:
    """In process: a read's frames reach the observers as its events do, each with the
    translator's verdict on its position and the time of the read; the web console keeps the
    latest."""
    from helpers import nav_bytes

    from navbridge.config import Config
    from navbridge.daemon import Bridge

    now = [100.0]
    config = Config.model_validate(
        {"web": {"listen": "127.0.0.1:8080"}, "mavlink": {"state_dir": str(tmp_path)}}
    )
    # The console is made, never opened: nothing listens.
    bridge = Bridge(config, clock=lambda: now[0], wall_clock=lambda: 1.7e9 + now[0])
    bridge.serial.connected = True  # never run: no port
    told = Told()
    bridge.observers.append(told)
    bridge.tick()
    bridge.on_serial_data(nav_bytes(gps_status=1) + nav_bytes(satellite_num=9))
    assert [(f.gps_status, valid, now, unix_now) for f, valid, now, unix_now in told.frames] == [
        (1, False, 100.0, 1.7e9 + 100.0),
        (3, True, 100.0, 1.7e9 + 100.0),
    ]
    assert bridge.web is not None and bridge.web.frame == told.frames[-1][0]
