"""MQTT end to end: the real daemon on a real pty, a real mosquitto broker, aiomqtt subscribers.

Known frames go into the pty; the tests read what a dashboard subscribed to the broker would
see. The payload, command and queue tests at the end need no broker.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import signal
import time
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import pytest
from helpers import Daemon, PtyDevice, nav_bytes, nav_frame, wait_for, write_config
from mqtt_broker import Received, Subscriber, free_port

from navbridge.config import ConfigError, MqttConfig, load_config
from navbridge.mavlink.gpstime import frame_gps_time
from navbridge.mqtt.commands import CommandError, parse_magcal_command
from navbridge.mqtt.outbox import Outbox
from navbridge.mqtt.payloads import (
    PAYLOADS,
    MagCalPayload,
    NavPayload,
    StatusPayload,
    nav_payload,
)
from navbridge.nav.encoder import encode_magcal_status
from navbridge.nav.frames import DECIDEG, DEG, NAV_LAYOUT, CompassCalState, MagCalStatus

DEVICE_ID = "unit1"
BASE = f"navbridge/{DEVICE_ID}"
NAV, STATUS, MAGCAL, CMD = (f"{BASE}/{t}" for t in ("nav", "status", "magcal", "cmd/magcal"))
START_FRAME = bytes.fromhex("EB 90 07 CC 01 4F 02")
CANCEL_FRAME = bytes.fromhex("EB 90 07 CC 02 50 02")


# ---------------------------------------------------------------------------------------------
# Fixtures and helpers


@pytest.fixture
def config_file(tmp_path: Path) -> Path:
    path = write_config(tmp_path, f'[mqtt]\ndevice_id = "{DEVICE_ID}"\n')
    return path


def run(start_daemon, device, broker, config_file, gcs_port=None):
    out = f"udp:127.0.0.1:{gcs_port or free_port()}"
    args = ["run", "--config", str(config_file), "--serial", device.path, "--out", out]
    return start_daemon(*args, "--mqtt", broker.url)


@contextlib.asynccontextmanager
async def feeding(device: PtyDevice, rate: float = 50.0, **fields: Any) -> AsyncIterator[None]:
    """Frames of ``fields`` into the device at ``rate`` Hz, counter increasing, meanwhile."""

    async def feed() -> None:
        counter = 1
        while True:
            with contextlib.suppress(OSError, AssertionError):  # unplugged: keep trying
                device.write(nav_bytes(**{"counter": counter, **fields}))
            counter += 1
            await asyncio.sleep(1.0 / rate)

    task = asyncio.create_task(feed())
    try:
        yield
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task


async def read_device_until(device: PtyDevice, wanted: bytes, timeout: float = 20.0) -> bytes:
    """Everything the daemon wrote to the device, once it contains ``wanted``."""
    deadline = time.monotonic() + timeout
    while wanted not in device.received:
        if time.monotonic() > deadline:
            raise AssertionError(f"{wanted.hex(' ')} never reached the device: {device.received}")
        device.read_available()
        await asyncio.sleep(0.02)
    return bytes(device.received)


async def wait_for_log(d: Daemon, text: str, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while text not in d.log:
        assert time.monotonic() < deadline, f"{text!r} never in the log:\n{d.log}"
        await asyncio.sleep(0.05)


def online(r: Received) -> bool:
    return r.json()["online"] is True


def offline(r: Received) -> bool:
    return r.json()["online"] is False


def no_traceback(log: str) -> None:
    assert "Traceback" not in log, log


# ---------------------------------------------------------------------------------------------
# nav


async def test_nav_json_carries_the_frame_in_si_units(
    start_daemon, device, broker, config_file
) -> None:
    fields = dict(
        roll=-0.1,
        pitch=0.05,
        yaw=-2.5,
        yaw_gps=-170.0 * DEG,
        lat=-33.8567844,
        lon=-151.2152967,
        alt=-12.34,
        alt_gps=-12.5,
        alt_baro=-11.99,
        hdop=0.87,
        HDT=123.4 * DEG,
        temperature=-7,
        # AHRS normal, compass needs calibration, gyro fault
        state=0x01 | 0x08 | 0x20,
        # accel internal #2, gyro internal #1, compass internal, GPS external
        redundancy=0b01_01_01_10,
        gps_status=4,
        accel_d=-9.81,
    )
    async with Subscriber(broker.port, f"{BASE}/#") as sub:
        d = run(start_daemon, device, broker, config_file)
        async with feeding(device, **fields):
            r = await sub.wait_for(NAV, lambda r: r.json()["counter"] > 3)
    nav = r.json()
    assert not r.retain
    NavPayload.model_validate(nav)
    assert list(nav)[: len(NAV_LAYOUT.names)] == list(NAV_LAYOUT.names)  # NAV names, wire order
    assert (nav["roll"], nav["pitch"], nav["yaw"]) == (-0.1, 0.05, -2.5)  # rad
    assert math.isclose(nav["yaw_gps"], -170.0 * DEG, abs_tol=1e-6)  # rad, degrees on the wire
    assert math.isclose(nav["HDT"], 123.4 * DEG, abs_tol=1e-6)  # rad, 0.1° on the wire
    assert (nav["lat"], nav["lon"]) == (-33.8567844, -151.2152967)  # float degrees
    assert (nav["alt"], nav["alt_gps"], nav["alt_baro"]) == (-12.34, -12.5, -11.99)  # m
    assert (nav["hdop"], nav["accel_d"], nav["temperature"]) == (0.87, -9.81, -7)
    assert nav["ahrs"] == "normal" and nav["compass_needs_calibration"] is True
    assert nav["gyro_fault"] is True and nav["compass_fault"] is False
    assert nav["accel_fault"] is False and nav["baro_fault"] is False
    assert nav["accel_source"] == "internal_2" and nav["gyro_source"] == "internal_1"
    assert nav["compass_source"] == "internal" and nav["gps_source"] == "external"
    assert nav["gps_status"] == 4 and nav["gps_fix"] == "dgps"
    assert nav["position_valid"] is True and nav["frame_length"] == 122
    # GPS week 2345 (mod 1024) day 3 12:00:00 GPS time is 11:59:42 UTC, 18 leap seconds.
    assert nav["gps_time"] == "2024-12-18T11:59:42.000Z"
    assert nav["host_time"].endswith("Z")
    assert d.proc.poll() is None
    no_traceback(d.log)


async def test_nan_is_null_and_legacy_frames_have_no_gps_time(
    start_daemon, device, broker, config_file
) -> None:
    async with Subscriber(broker.port, f"{BASE}/#") as sub:
        run(start_daemon, device, broker, config_file)
        async with feeding(device, roll=math.nan, velocity_n=math.inf):
            r = await sub.wait_for(NAV)
        nav = r.json()  # json.loads would accept NaN; the raw text must not contain it
        assert b"NaN" not in r.payload and b"Infinity" not in r.payload
        assert nav["roll"] is None and nav["velocity_n"] is None and nav["pitch"] == 0.05
        mark = sub.mark()
        for counter in range(1000, 1200):
            device.write(nav_bytes(116, counter=counter))
            await asyncio.sleep(0.02)
            if any(x.topic == NAV for x in sub.received[mark:]):
                break
        r = await sub.wait_for(NAV, lambda r: r.json()["counter"] >= 1000, since=mark)
    nav = r.json()
    assert nav["frame_length"] == 116
    assert nav["gps_time"] is None and nav["gps_week"] is None and nav["gps_ms"] is None


# ---------------------------------------------------------------------------------------------
# status, last will, clean stop


async def test_status_is_retained_and_the_last_will_says_offline(
    start_daemon, device, broker, config_file
) -> None:
    d = run(start_daemon, device, broker, config_file)
    async with feeding(device):
        async with Subscriber(broker.port, f"{BASE}/#") as watcher:
            await watcher.wait_for(STATUS, online)
            # Every status is complete and counts the device's frames.
            r = await watcher.wait_for(
                STATUS, lambda r: online(r) and r.json()["counters"]["nav_frames"] > 0
            )
        status = r.json()
        StatusPayload.model_validate(status)
        assert status["device_id"] == DEVICE_ID and status["versions"]["navbridge"]
        assert status["device"]["connected"] is True and status["device"]["silent"] is False
        assert status["device"]["frame_length"] == 122
        # A dashboard that connects later is told at once: the status is retained.
        async with Subscriber(broker.port, STATUS) as late:
            r = await late.wait_for(STATUS)
            assert r.retain and online(r)
            mark = late.mark()
            d.stop(signal.SIGKILL)
            r = await late.wait_for(STATUS, offline, since=mark)
    assert r.json()["device_id"] == DEVICE_ID
    async with Subscriber(broker.port, STATUS) as later:
        r = await later.wait_for(STATUS)
        assert r.retain and offline(r)


async def test_a_clean_stop_publishes_offline(start_daemon, device, broker, config_file) -> None:
    d = run(start_daemon, device, broker, config_file)
    async with Subscriber(broker.port, STATUS) as sub:
        await sub.wait_for(STATUS, online)
        mark = sub.mark()
        assert d.stop(signal.SIGTERM) == 0
        await sub.wait_for(STATUS, offline, since=mark)
    async with Subscriber(broker.port, STATUS) as later:
        r = await later.wait_for(STATUS)
        assert r.retain and offline(r)
    log = d.log_path.read_text()  # the daemon has exited: its whole log
    assert "status offline published" in log
    no_traceback(log)


# ---------------------------------------------------------------------------------------------
# commands


async def test_start_on_the_command_topic_sends_0xcc_to_the_device(
    start_daemon, device, broker, config_file
) -> None:
    d = run(start_daemon, device, broker, config_file)
    async with Subscriber(broker.port, f"{BASE}/#") as sub:
        await sub.wait_for(STATUS, online)
        await sub.publish(CMD, "start")
        received = await read_device_until(device, START_FRAME)
        assert received.startswith(START_FRAME)
        r = await sub.wait_for(MAGCAL, lambda r: r.json()["state"] == "running")
        magcal = r.json()
        MagCalPayload.model_validate(magcal)
        assert magcal["last_command"]["action"] == "start"
        assert magcal["last_command"]["result"] == "accepted"
        assert magcal["last_command"]["source"] == "mqtt"
        await sub.publish(CMD, json.dumps({"action": "cancel"}))
        await read_device_until(device, CANCEL_FRAME)
        await sub.wait_for(MAGCAL, lambda r: r.json()["state"] == "cancelled")
    async with Subscriber(broker.port, MAGCAL) as late:  # retained for dashboards to come
        r = await late.wait_for(MAGCAL)
        assert r.retain and r.json()["state"] == "cancelled"
    assert "mqtt: magcal start: accepted" in d.log
    no_traceback(d.log)


def nav50_status(cal_status: int, pct: int) -> bytes:
    """An 0xA1 frame of a NAV50 calibrating its three compasses (cal_mask 0b111)."""
    structs = tuple(
        CompassCalState(0.0, 0.0, 1.0, i, 0b111, cal_status, 1, pct, bytes(10)) for i in range(3)
    )
    return encode_magcal_status(MagCalStatus(structs))  # type: ignore[arg-type]


async def test_magcal_shows_no_mask_until_the_device_says_which(
    start_daemon, device, broker, config_file
) -> None:
    d = run(start_daemon, device, broker, config_file)
    async with Subscriber(broker.port, f"{BASE}/#") as sub:
        await sub.wait_for(STATUS, online)
        async with feeding(device):  # the port is open once frames come back as nav
            await sub.wait_for(NAV)
        mark = sub.mark()
        await sub.publish(CMD, "start")  # mask 0: every compass the device calibrates
        await read_device_until(device, START_FRAME)
        first = await sub.wait_for(MAGCAL, lambda r: r.json()["state"] == "running", since=mark)
        assert (first.json()["mask"], first.json()["compasses"]) == (None, [])
        device.write(nav50_status(2, 10))  # running step one, compasses 0-2
        known = await sub.wait_for(MAGCAL, lambda r: r.json()["mask"] is not None, since=mark)
        assert known.json()["mask"] == 0b111
        assert [c["id"] for c in known.json()["compasses"]] == [0, 1, 2]
        shown = [r.json()["mask"] for r in sub.received[mark:] if r.topic == MAGCAL]
        assert 1 not in shown, shown  # never a guess of compass 0 alone
    no_traceback(d.log)


async def test_a_stop_cancels_an_mqtt_calibration_and_says_so(
    start_daemon, device, broker, config_file
) -> None:
    d = run(start_daemon, device, broker, config_file)
    async with Subscriber(broker.port, f"{BASE}/#") as sub:
        await sub.wait_for(STATUS, online)
        async with feeding(device):
            await sub.wait_for(NAV)
            await sub.publish(CMD, "start")
            await read_device_until(device, START_FRAME)
            await sub.wait_for(MAGCAL, lambda r: r.json()["state"] == "running")
            mark = sub.mark()
            device.received.clear()
            assert d.stop(signal.SIGTERM) == 0
        await read_device_until(device, CANCEL_FRAME)  # the unit stops calibrating
        cancelled = await sub.wait_for(
            MAGCAL, lambda r: r.json()["state"] == "cancelled", since=mark
        )
        gone = await sub.wait_for(STATUS, offline, since=mark)
        assert sub.received.index(cancelled) < sub.received.index(gone)
    async with Subscriber(broker.port, MAGCAL) as later:  # no stale "running" left retained
        r = await later.wait_for(MAGCAL)
        assert r.retain and r.json()["state"] == "cancelled"
    no_traceback(d.log_path.read_text())


async def test_garbage_on_the_command_topic_is_ignored(
    start_daemon, device, broker, config_file, gcs
) -> None:
    conn, port = gcs
    async with Subscriber(broker.port, CMD) as early:
        # Left retained on the broker before the daemon subscribes, this would start a
        # calibration at every (re)connect: ignored too.
        await early.publish(CMD, "start", retain=True)
    d = run(start_daemon, device, broker, config_file, gcs_port=port)
    garbage: list[bytes] = [
        b"",
        b"\xff\xfe\x00binary",
        b"START NOW",
        b"stop",
        b"x" * 5000,
        b'{"action": "format"}',
        b'{"action": "start", "mask": 99}',
        b'{"action": "start", "autosave": "yes"}',
        b'{"action": "cancel", "delay": 5}',
        b'{"action": "start", "extra": 1}',
        b"[1, 2, 3]",
        b"null",
        b"42",
        b"{",
    ]
    async with Subscriber(broker.port, f"{BASE}/#") as sub:
        # The retained start reaches the daemon as it subscribes: once it has been ignored,
        # the daemon is listening.
        await wait_for_log(d, "mqtt: ignored a retained command")
        for payload in garbage:
            await sub.publish(CMD, payload)
        # One sender's messages on one topic arrive in order: once this cancel's 0xCC 02 is
        # on the device, every message before it has been handled.
        await sub.publish(CMD, "cancel")
        received = await read_device_until(device, CANCEL_FRAME)
    assert received == CANCEL_FRAME  # nothing but the cancel reached the device
    assert d.proc.poll() is None
    log = d.log
    assert log.count("mqtt: ignored") == len(garbage) + 1
    assert all(len(line) < 300 for line in log.splitlines())  # one short line each
    no_traceback(log)
    # MAVLink carries on as before.
    async with feeding(device):
        await asyncio.to_thread(wait_for, conn, "ATTITUDE")


async def test_a_flood_of_commands_reaches_the_device_only_as_far_as_the_rate_limit(
    start_daemon, device, broker, config_file
) -> None:
    from navbridge.log_summary import SUMMARY_INTERVAL
    from navbridge.mqtt.service import COMMAND_BURST, COMMAND_RATE

    flood = 2000
    d = run(start_daemon, device, broker, config_file)
    async with Subscriber(broker.port, f"{BASE}/#") as sub:
        await sub.wait_for(STATUS, online)
        began = time.monotonic()
        for i in range(flood):
            await sub.publish(CMD, "start" if i % 2 == 0 else "cancel")

        def accepted() -> int:
            return d.log.count("mqtt: magcal ")

        # Every command handled: each one either acted on (a log line) or counted as refused.
        await sub.wait_for(
            STATUS,
            lambda r: (
                r.json()["online"]
                and accepted() + r.json()["mqtt"].get("commands_refused", 0) == flood
            ),
            timeout=60,
        )
        elapsed = time.monotonic() - began
        refused = flood - accepted()
        # What the bucket lets through while the flood lasted, at most.
        allowed = COMMAND_BURST + COMMAND_RATE * elapsed
        assert accepted() <= allowed

        # The refusals: one line at once, then a summary per interval, adding up. A flood
        # that outlasts an interval (a busy machine) has a second summary, at that interval's
        # end: up to SUMMARY_INTERVAL after the last refusal.
        def refusal_lines() -> list[str]:
            return [line for line in d.log.splitlines() if "mqtt: refused" in line]

        def summarised() -> int:
            return sum(int(line.split("refused ")[1].split()[0]) for line in refusal_lines()[1:])

        await wait_for_log(d, "more commands on cmd/magcal in the last")
        deadline = time.monotonic() + SUMMARY_INTERVAL + 20
        while 1 + summarised() < refused and time.monotonic() < deadline:
            await asyncio.sleep(0.1)
        lines = refusal_lines()
        assert 2 <= len(lines) <= 2 + (time.monotonic() - began) / SUMMARY_INTERVAL
        assert 1 + summarised() == refused
        magcal_publishes = sum(r.topic == MAGCAL for r in sub.received)
    device.read_available()
    frames = bytes(device.received)
    on_the_line = frames.count(START_FRAME) + frames.count(CANCEL_FRAME)
    # Each accepted command is one 0xCC frame; a start the silent pty never answers also times
    # out (magcal.timeout) into a cancel of the bridge's own. Was: one 0xCC frame per publish.
    assert 0 < on_the_line <= 2 * allowed
    assert magcal_publishes <= 2 * allowed  # was: thousands, each retained
    assert len(d.log.splitlines()) < 100
    no_traceback(d.log)


# ---------------------------------------------------------------------------------------------
# broker restart, broker absent


async def test_publishing_resumes_after_a_broker_restart(
    start_daemon, device, broker, config_file
) -> None:
    d = run(start_daemon, device, broker, config_file)
    async with feeding(device):
        async with Subscriber(broker.port, f"{BASE}/#") as sub:
            before = (await sub.wait_for(NAV)).json()["counter"]
        broker.stop()
        broker.start()
        async with Subscriber(broker.port, f"{BASE}/#") as sub:
            # mosquitto keeps nothing here: this status is the daemon's republication.
            r = await sub.wait_for(STATUS, online, timeout=40)
            assert r.json()["mqtt"]["connects"] >= 2
            await sub.wait_for(NAV, lambda r: r.json()["counter"] > before, timeout=40)
    assert d.log.count("mqtt: lost") == 1
    no_traceback(d.log)


async def test_a_broker_absent_at_start_is_waited_for(
    start_daemon, device, absent_broker, config_file, gcs
) -> None:
    conn, port = gcs
    d = run(start_daemon, device, absent_broker, config_file, gcs_port=port)
    async with feeding(device):
        # MAVLink is served without the broker.
        await asyncio.to_thread(wait_for, conn, "ATTITUDE", 20)
        await asyncio.to_thread(wait_for, conn, "HEARTBEAT", 20)
        await wait_for_log(d, "mqtt: cannot reach")
        absent_broker.start()
        async with Subscriber(absent_broker.port, f"{BASE}/#") as sub:
            await sub.wait_for(STATUS, online, timeout=45)
            await sub.wait_for(NAV, timeout=45)
    log = d.log
    assert log.count("mqtt: cannot reach") == 1  # one line for the state, not per retry
    assert "mqtt: connected" in log
    no_traceback(log)


def test_a_password_in_the_url_is_refused(start_daemon, device, config_file) -> None:
    d = start_daemon(
        "run",
        "--config",
        str(config_file),
        "--serial",
        device.path,
        "--mqtt",
        "mqtt://user:secret@127.0.0.1:1",
    )
    assert d.proc.wait(20) == 78
    log = d.log
    assert "password_file" in log and "NAVBRIDGE_MQTT_PASSWORD" in log
    assert "secret" not in log
    assert len(log.strip().splitlines()) == 1
    no_traceback(log)


# ---------------------------------------------------------------------------------------------
# No broker needed: payloads, commands, the queue, settings


def test_every_layout_field_is_in_the_nav_payload_with_its_unit() -> None:
    schema = NavPayload.model_json_schema()
    for f in NAV_LAYOUT.fields:
        assert f.name in schema["properties"]
        if f.spec.unit:
            assert schema["properties"][f.name]["unit"] == f.spec.unit


def test_nav_payload_rounds_to_what_the_wire_carries() -> None:
    frame = nav_frame(lat=47.3977420, lon=8.5455940, alt=488.25, HDT=3599 * DECIDEG)
    unix_now = 1_765_000_000.0
    gps = frame_gps_time(
        frame.gps_week, frame.gps_day, frame.gps_hh, frame.gps_mm, frame.gps_ss, 0, unix_now
    )
    nav = nav_payload(frame, unix_now, gps, True)
    NavPayload.model_validate(nav)
    assert (nav["lat"], nav["lon"], nav["alt"]) == (47.397742, 8.545594, 488.25)
    assert nav["roll"] == -0.1 and nav["hdop"] == 0.87 and nav["GPS0_DT"] == 0.2
    assert math.isclose(nav["HDT"], 359.9 * DEG, rel_tol=1e-6)
    assert nav["host_time"] == "2025-12-06T05:46:40.000Z"
    # Without a fix yet, the clock fields are not trusted.
    assert nav_payload(frame, unix_now, None, False)["gps_time"] is None


def test_the_schemas_in_the_docs_are_the_models() -> None:
    from navbridge.mqtt.schema import DOC, generated_section

    assert generated_section() in DOC.read_text(encoding="utf-8"), (
        "docs/mqtt.md is stale: run  .venv/bin/python -m navbridge.mqtt.schema --update"
    )
    assert set(PAYLOADS) == {"nav", "status", "magcal"}


@pytest.mark.parametrize(
    ("payload", "command", "params"),
    [
        (b"start", 42424, (0, 0, 0, 0)),
        (b" Cancel\n", 42426, (0,)),
        (b"ACCEPT", 42425, (0,)),
        (b'"start"', 42424, (0, 0, 0, 0)),
        (b'{"action": "start", "mask": 3, "autosave": true, "delay": 2.5}', 42424, (3, 0, 1, 2.5)),
        (b'{"action": "start", "retry": true}', 42424, (0, 1, 0, 0)),
        (b'{"action": "accept", "mask": 1}', 42425, (1,)),
    ],
)
def test_commands_become_mag_cal_commands(payload, command, params) -> None:
    request = parse_magcal_command(payload)
    assert request.command == command
    assert request.params == tuple(float(p) for p in params) + (0.0,) * (7 - len(params))


@pytest.mark.parametrize(
    "payload",
    [b"", b"go", b"\xff", b"{}", b'{"action": 1}', b'{"action": "start", "mask": true}'],
)
def test_anything_else_is_a_command_error(payload) -> None:
    with pytest.raises(CommandError):
        parse_magcal_command(payload)


def test_the_outbox_drops_the_oldest_and_counts() -> None:
    box: Outbox[int] = Outbox(3)
    for i in range(5):
        box.put(i)
    assert (len(box), box.dropped) == (3, 2)
    assert [box.get(), box.get()] == [2, 3]
    box.put_back(3)  # a publish that failed goes back to the head
    box.put(5)
    assert len(box) == 3
    box.put_back(99)  # full: the item that could not be sent is the oldest, so it goes
    assert box.dropped == 3
    assert [box.get(), box.get(), box.get(), box.get()] == [3, 4, 5, None]


def test_a_slow_broker_costs_the_serial_path_only_the_oldest_nav_messages(tmp_path) -> None:
    """The real Bridge fed real frames, its broker never reachable: the queue stays bounded."""
    from navbridge.daemon import Bridge

    config = load_config(
        None,
        {
            "serial": {"port": str(tmp_path / "none")},
            "mavlink": {"endpoints": []},
            "mqtt": {"url": "mqtt://127.0.0.1:1", "queue_size": 25, "rate": 10},
        },
    )
    now = [1000.0]
    bridge = Bridge(config, clock=lambda: now[0], wall_clock=lambda: 1_765_000_000.0 + now[0])
    assert bridge.mqtt is not None
    for counter in range(1, 501):  # 10 s of 50 Hz frames
        bridge.on_serial_data(nav_bytes(counter=counter))
        now[0] += 0.02
    outbox = bridge.mqtt.broker.outbox
    assert 99 <= outbox.accepted <= 101  # decimated to 10 Hz
    assert len(outbox) == 25  # the newest 25 kept
    assert outbox.dropped == outbox.accepted - 25
    dropped = outbox.dropped
    counters = [json.loads(outbox.get())["counter"] for _ in range(25)]
    assert counters == sorted(counters) and counters[-1] >= 495
    status = bridge.mqtt.status()
    assert status["mqtt"]["dropped"] == dropped and status["mqtt"]["queued"] == 0


def test_credentials_come_from_a_file_or_the_environment(tmp_path) -> None:
    from navbridge.mqtt.broker import broker_settings

    secret = tmp_path / "pw"
    secret.write_text("s3cret\n")
    s = broker_settings(
        MqttConfig(url="mqtts://alice@broker.example", password_file=secret), environ={}
    )
    assert (s.host, s.port, s.tls, s.username, s.password) == (
        "broker.example",
        8883,
        True,
        "alice",
        "s3cret",
    )
    s = broker_settings(
        MqttConfig(url="mqtt://broker", username="bob"), {"NAVBRIDGE_MQTT_PASSWORD": "pw"}
    )
    assert (s.port, s.username, s.password) == (1883, "bob", "pw")
    with pytest.raises(ConfigError, match="password_file"):
        broker_settings(MqttConfig(url="mqtt://bob:pw@broker"), environ={})
    with pytest.raises(ConfigError, match=r"(?i)no such file"):
        broker_settings(MqttConfig(url="mqtt://bob@broker", password_file=tmp_path / "missing"), {})
