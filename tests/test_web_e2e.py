"""The web console end to end (docs/web.md): a real ``navbridge run --simulate --web`` daemon, a
real HTTP and WebSocket client (aiohttp's), a real ground station (pymavlink) beside it.

One daemon serves the module's tests that only read or that leave it as they found it; the
safety tests (read-only beyond loopback, the password) start daemons of their own.
"""

from __future__ import annotations

import asyncio
import json
import socket
import subprocess
import sys
import time
from base64 import b64encode
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import aiohttp
import pytest
from helpers import (
    REPO,
    Daemon,
    drain,
    free_tcp_port,
    ground_station,
    wait_for,
    wait_for_metrics,
    write_config,
)
from pymavlink import mavutil
from yarl import URL

from navbridge.mavlink.request_limit import COMMAND_BURST, COMMAND_RATE
from navbridge.mqtt.payloads import MagCalPayload, NavPayload, StatusPayload
from navbridge.sim.vehicle import Circle
from navbridge.web.auth import EVERYONE_BURST, EVERYONE_INTERVAL
from navbridge.web.server import STATIC

MAX_CLIENTS = 3


@dataclass
class Console:
    port: int
    daemon: Daemon
    gcs: Any
    recordings: Path

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def origin(self) -> dict[str, str]:
        return {"Origin": self.url}


@pytest.fixture(scope="module")
def console(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Console]:
    tmp = tmp_path_factory.mktemp("web")
    gcs, gcs_port = ground_station()
    port, unused = free_tcp_port(), free_tcp_port()
    # [web] listen names another port: --web must win over it.
    config = write_config(
        tmp,
        f"[web]\nlisten = '127.0.0.1:{unused}'\nmax_clients = {MAX_CLIENTS}\n"
        f"recordings = '{tmp}/recordings'\n",
    )
    daemon = Daemon(
        [
            "run",
            "--config",
            str(config),
            "--simulate",
            "--sim-cal-duration",
            "1.5",
            "--out",
            f"udp:127.0.0.1:{gcs_port}",
            "--web",
            f"127.0.0.1:{port}",
        ],
        tmp / "daemon.log",
    )
    try:
        wait_for_metrics(port, daemon)  # any HTTP answer: the console is up
        wait_for(gcs, "ATTITUDE", timeout=15)
        yield Console(port, daemon, gcs, tmp / "recordings")
    finally:
        assert daemon.stop() == 0, daemon.log
        gcs.close()
    assert "Traceback" not in daemon.log, daemon.log
    assert f"web console on http://127.0.0.1:{port}/" in daemon.log
    with socket.socket() as s:  # [web] listen's port was never opened
        assert s.connect_ex(("127.0.0.1", unused)) != 0


async def get_json(session: aiohttp.ClientSession, url: str) -> Any:
    async with session.get(url) as response:
        assert response.status == 200, await response.text()
        return await response.json()


async def post(session: aiohttp.ClientSession, url: str, body: Any, **kw: Any) -> tuple[int, Any]:
    async with session.post(url, json=body, **kw) as response:
        data = await response.json() if response.content_type == "application/json" else None
        return response.status, data


async def states(ws: aiohttp.ClientWebSocketResponse, seconds: float) -> list[dict]:
    """The states a page receives in ``seconds``."""
    got: list[dict] = []
    deadline = time.monotonic() + seconds
    while (left := deadline - time.monotonic()) > 0:
        try:
            msg = await ws.receive(timeout=left)
        except TimeoutError:
            break
        if msg.type != aiohttp.WSMsgType.TEXT:
            break
        data = msg.json()
        if data["type"] == "state":
            got.append(data)
    return got


async def state_until(session, url, condition, timeout=20.0) -> dict:
    deadline = time.monotonic() + timeout
    while True:
        state = await get_json(session, f"{url}/api/state")
        if condition(state):
            return state
        assert time.monotonic() < deadline, state["calibration"]
        await asyncio.sleep(0.2)


# -- the live view -----------------------------------------------------------------------------


async def test_the_state_has_the_simulators_position_and_fix_as_mqtt_builds_them(console):
    async with aiohttp.ClientSession() as session:
        async with session.get(f"{console.url}/") as page:
            assert page.status == 200 and "navbridge" in await page.text()
            assert "default-src 'self'" in page.headers["Content-Security-Policy"]
        # The page's modules: a browser runs a module script only with a JavaScript type.
        for script in STATIC.glob("*.js"):
            async with session.get(f"{console.url}/static/{script.name}") as answer:
                assert answer.status == 200, script.name
                assert answer.content_type in ("text/javascript", "application/javascript")
        state = await get_json(session, f"{console.url}/api/state")
    nav = state["nav"]
    origin = Circle()
    assert abs(nav["lat"] - origin.origin_lat) < 0.01 and abs(nav["lon"] - origin.origin_lon) < 0.01
    assert nav["gps_fix"] == "fix_3d" and state["words"]["gps_fix"] == "3D fix"
    # The same builders as MQTT: the same models validate them.
    NavPayload.model_validate(nav)
    StatusPayload.model_validate(state["status"])
    calibration = {k: v for k, v in state["calibration"].items()}
    calibration["compasses"] = [
        {k: v for k, v in c.items() if k not in ("mask", "sections", "direction")}
        for c in calibration["compasses"]
    ]
    MagCalPayload.model_validate(calibration)
    assert state["status"]["device"]["gps_fix"] == "fix_3d"
    assert state["status"]["counters"]["bad_checksum"] == 0
    assert (state["read_only"], state["logged_in"], state["login_required"]) == (False,) * 3
    bridge = state["bridge"]
    assert bridge["serial"]["connected"] and bridge["signing"] is False
    assert bridge["endpoints"][0]["peers"], bridge
    assert all(name.startswith("RATE_") for name in bridge["rates"])
    # What a ground station hears of the position is what the page shows.
    position = wait_for(console.gcs, "GLOBAL_POSITION_INT")
    assert abs(position.lat / 1e7 - nav["lat"]) < 0.001
    assert abs(position.lon / 1e7 - nav["lon"]) < 0.001


async def test_a_page_gets_at_least_5_states_a_second_that_change(console):
    async with (
        aiohttp.ClientSession() as session,
        session.ws_connect(f"{console.url}/ws", headers=console.origin) as ws,
    ):
        got = await states(ws, 2.0)
    assert len(got) >= 10, len(got)
    counters = [s["nav"]["counter"] for s in got]
    assert len(set(counters)) >= 8  # new frames, not the same one again


async def test_a_foreign_origin_is_refused_for_commands_and_the_websocket(console):
    async with aiohttp.ClientSession() as session:
        for headers in ({"Origin": "http://evil.example"}, {}):
            status, data = await post(
                session, f"{console.url}/api/calibration", {"action": "start"}, headers=headers
            )
            assert status == 403 and "origin" in data["error"]
            with pytest.raises(aiohttp.WSServerHandshakeError) as refused:
                await session.ws_connect(f"{console.url}/ws", headers=headers)
            assert refused.value.status == 403
        state = await get_json(session, f"{console.url}/api/state")
    assert state["calibration"]["state"] == "idle"


# Every face of the console: what a rebinding page would read, open or send.
READS = ["/", "/api/state", "/api/recordings", "/recordings/x.capture", "/recordings/x.capture.csv",
         "/static/main.js", "/static/index.html", "/nothing"]  # fmt: skip
COMMANDS = [
    ("/api/calibration", {"action": "start", "autosave": True}),
    ("/api/recording", {"action": "start", "tlog": True}),
    ("/api/rates", {"name": "RATE_SYS_STATUS", "value": 7}),
    ("/api/login", {"password": "x"}),
    ("/api/logout", {}),
]


async def test_a_rebinding_page_gets_421_and_nothing_and_starts_nothing(console):
    # What a page at evil.example sends once its name points at 127.0.0.1 (DNS rebinding): its
    # own Host and Origin, on the console's port.
    evil = f"evil.example:{console.port}"
    headers = {"Host": evil, "Origin": f"http://{evil}"}
    async with aiohttp.ClientSession() as session:
        before = await get_json(session, f"{console.url}/api/state")
        for path in READS:
            async with session.get(console.url + path, headers=headers) as response:
                body = await response.read()
                assert response.status == 421, (path, response.status)
                assert response.content_type == "application/json", path
                assert list(json.loads(body)) == ["error"], (path, body)
        for path, command in COMMANDS:
            status, data = await post(session, console.url + path, command, headers=headers)
            assert status == 421 and list(data) == ["error"], (path, status, data)
        with pytest.raises(aiohttp.WSServerHandshakeError) as refused:
            await session.ws_connect(f"{console.url}/ws", headers=headers)
        assert refused.value.status == 421
        after = await get_json(session, f"{console.url}/api/state")
    # Nothing started or changed: no calibration (nor its MAG_CAL_PROGRESS on UDP), no
    # recording, the rate as it was.
    assert after["calibration"]["state"] == before["calibration"]["state"] == "idle"
    assert after["calibration"]["last_command"] == before["calibration"]["last_command"]
    assert after["bridge"]["recording"] == {"capture": None, "tlog": None, "error": None}
    assert (
        after["bridge"]["rates"]["RATE_SYS_STATUS"] == before["bridge"]["rates"]["RATE_SYS_STATUS"]
    )
    assert not console.recordings.exists() or not any(console.recordings.iterdir())
    assert not [m for m in drain(console.gcs, 1.0) if m.get_type() == "MAG_CAL_PROGRESS"]
    assert "refused a request for Host 'evil.example:" in console.daemon.log


async def test_the_console_answers_its_own_names_only(console):
    port = console.port
    async with aiohttp.ClientSession() as session:
        for host, status in [
            (f"127.0.0.1:{port}", 200),
            (f"localhost:{port}", 200),
            (f"LocalHost:{port}", 200),
            (f"[::1]:{port}", 421),  # not listening there
            (f"127.0.0.2:{port}", 421),  # not the address it arrived at
            (f"0.0.0.0:{port}", 421),
            (f"127.0.0.1:{port + 1}", 421),
            ("127.0.0.1", 421),  # port 80
            (f"127.0.0.1:{port}.evil.example", 421),
        ]:
            async with session.get(f"{console.url}/api/state", headers={"Host": host}) as answer:
                assert answer.status == status, host
        # A command through localhost, the page's Origin naming the same: it reaches the handler
        # (400: not an action), past every check.
        local = f"localhost:{port}"
        status, data = await post(
            session,
            f"{console.url}/api/recording",
            {"action": "neither"},
            headers={"Host": local, "Origin": f"http://{local}"},
        )
        assert status == 400 and "action" in data["error"], data


@pytest.mark.parametrize(
    "origin",
    [
        "https://127.0.0.1:{port}",
        "http://127.0.0.1:{port}/",
        "http://127.0.0.1:{port}/api",
        "http://user@127.0.0.1:{port}",
        "http://localhost:{port}",  # the console's page on another name: another origin
        "http://127.0.0.1:{other}",
        "null",
    ],
)
async def test_an_origin_that_is_not_exactly_the_consoles_is_refused(console, origin):
    origin = origin.format(port=console.port, other=console.port + 1)
    async with aiohttp.ClientSession() as session:
        before = await get_json(session, f"{console.url}/api/state")
        status, data = await post(
            session,
            f"{console.url}/api/calibration",
            {"action": "start"},
            headers={"Origin": origin},
        )
        assert status == 403 and "origin" in data["error"], (origin, status, data)
        with pytest.raises(aiohttp.WSServerHandshakeError) as refused:
            await session.ws_connect(f"{console.url}/ws", headers={"Origin": origin})
        assert refused.value.status == 403
        after = await get_json(session, f"{console.url}/api/state")
    assert after["calibration"]["last_command"] == before["calibration"]["last_command"]


async def test_commands_take_json_only(console):
    body = json.dumps({"action": "start", "autosave": True})
    async with aiohttp.ClientSession() as session:
        before = await get_json(session, f"{console.url}/api/state")
        # What a form or a plain cross-site request can send without the browser asking first.
        for content_type in ("text/plain", "application/x-www-form-urlencoded", None):
            headers = dict(console.origin)
            if content_type is not None:
                headers["Content-Type"] = content_type
            for path in ("/api/calibration", "/api/recording", "/api/rates"):
                async with session.post(
                    console.url + path, data=body.encode(), headers=headers
                ) as response:
                    assert response.status == 415, (path, content_type, response.status)
                    assert "application/json" in (await response.json())["error"]
        after = await get_json(session, f"{console.url}/api/state")
    assert after["calibration"]["last_command"] == before["calibration"]["last_command"]
    assert after["calibration"]["state"] == before["calibration"]["state"]
    assert after["bridge"]["recording"] == {"capture": None, "tlog": None, "error": None}


async def test_one_page_more_than_max_clients_is_refused(console):
    async with aiohttp.ClientSession() as session:
        pages = [
            await session.ws_connect(f"{console.url}/ws", headers=console.origin)
            for _ in range(MAX_CLIENTS)
        ]
        try:
            with pytest.raises(aiohttp.WSServerHandshakeError) as refused:
                await session.ws_connect(f"{console.url}/ws", headers=console.origin)
            assert refused.value.status == 503
        finally:
            for ws in pages:
                await ws.close()
        await asyncio.sleep(0.2)
        async with session.ws_connect(f"{console.url}/ws", headers=console.origin) as ws:
            assert await states(ws, 0.5)  # a place came free


def stalled_page(port: int) -> socket.socket:
    """A WebSocket page that opens and then never reads a byte (a browser gone to sleep)."""
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.connect(("127.0.0.1", port))
    key = b64encode(b"0123456789abcdef").decode()
    sock.sendall(
        (
            f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
            f"Origin: http://127.0.0.1:{port}\r\n\r\n"
        ).encode()
    )
    assert sock.recv(12) == b"HTTP/1.1 101"
    return sock


async def test_a_page_that_never_reads_stops_neither_the_others_nor_mavlink(console):
    stalled = stalled_page(console.port)
    try:
        await asyncio.sleep(2.0)  # long enough for its buffers to fill at 10 states a second
        async with (
            aiohttp.ClientSession() as session,
            session.ws_connect(f"{console.url}/ws", headers=console.origin) as ws,
        ):
            got = await states(ws, 2.0)
        assert len(got) >= 10, len(got)
        attitudes = [m for m in drain(console.gcs, 1.0) if m.get_type() == "ATTITUDE"]
        assert len(attitudes) >= 7, len(attitudes)  # the simulator's 10 Hz, every frame
        assert got[-1]["bridge"]["web"]["clients"] == 2
    finally:
        stalled.close()


# -- commands ----------------------------------------------------------------------------------


async def test_a_calibration_started_on_the_page_runs_to_success(console):
    async with aiohttp.ClientSession() as session:
        status, data = await post(
            session,
            f"{console.url}/api/calibration",
            {"action": "start", "autosave": True},
            headers=console.origin,
        )
        assert (status, data) == (200, {"result": "accepted"})
        state = await state_until(
            session, console.url, lambda s: s["calibration"]["state"] in ("success", "failed")
        )
    cal = state["calibration"]
    assert cal["state"] == "success" and cal["saved"], cal
    assert cal["last_command"]["source"] == "web" and cal["last_command"]["action"] == "start"
    assert [c["completion_pct"] for c in cal["compasses"]] == [100, 100, 100]
    assert all(c["sections"] == 80 and len(c["mask"]) == 20 for c in cal["compasses"])
    assert all(len(c["direction"]) == 3 for c in cal["compasses"])


async def test_a_calibration_started_by_mavlink_shows_on_the_page(console):
    gcs = console.gcs
    gcs.mav.command_long_send(
        1, 1, mavutil.mavlink.MAV_CMD_DO_START_MAG_CAL, 0, 0, 0, 0, 0, 0, 0, 0
    )
    ack = wait_for(gcs, "COMMAND_ACK", condition=lambda m: m.command == 42424)
    assert ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED
    async with aiohttp.ClientSession() as session:
        state = await state_until(
            session, console.url, lambda s: s["calibration"]["state"] in ("waiting", "running")
        )
        assert state["calibration"]["last_command"]["source"] == "mavlink"
        status, data = await post(
            session, f"{console.url}/api/calibration", {"action": "cancel"}, headers=console.origin
        )
        assert (status, data) == (200, {"result": "accepted"})
        await state_until(session, console.url, lambda s: s["calibration"]["state"] == "cancelled")


async def test_a_recording_made_on_the_page_downloads_and_decodes_as_navbridge_decode_does(
    console,
):
    url = console.url
    async with aiohttp.ClientSession() as session:
        status, started = await post(
            session,
            f"{url}/api/recording",
            {"action": "start", "tlog": True},
            headers=console.origin,
        )
        assert status == 200, started
        capture, tlog = started["recording"]
        assert capture.startswith("navbridge-") and capture.endswith(".navcap")
        assert tlog == capture.removesuffix(".navcap") + ".tlog"
        status, _ = await post(
            session, f"{url}/api/recording", {"action": "start"}, headers=console.origin
        )
        assert status == 409  # one at a time
        await asyncio.sleep(1.5)
        state = await get_json(session, f"{url}/api/state")
        assert state["bridge"]["recording"] == {"capture": capture, "tlog": tlog, "error": None}
        status, stopped = await post(
            session, f"{url}/api/recording", {"action": "stop"}, headers=console.origin
        )
        assert status == 200 and stopped == {"stopped": [capture, tlog]}
        listed = await get_json(session, f"{url}/api/recordings")
        sizes = {r["name"]: (r["size"], r["kind"]) for r in listed}
        on_disk = console.recordings / capture
        assert sizes[capture] == (on_disk.stat().st_size, "capture")
        assert sizes[tlog][1] == "tlog" and sizes[tlog][0] > 0
        async with session.get(f"{url}/recordings/{capture}") as response:
            assert response.status == 200
            assert await response.read() == on_disk.read_bytes()
        async with session.get(f"{url}/recordings/{capture}.csv") as response:
            assert response.status == 200 and response.content_type == "text/csv"
            csv = await response.text()
        # Nothing but the directory's recordings can be reached.
        for name in ("..%2Fdaemon.log", "%2E%2E", "navbridge.toml", f"{tlog}.csv"):
            raw = URL(f"{url}/recordings/{name}", encoded=True)  # as sent, not normalised
            async with session.get(raw) as response:
                assert response.status == 404, name
    decoded = subprocess.run(
        [sys.executable, "-m", "navbridge", "decode", "--format", "csv", str(on_disk)],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=60,
    )
    assert decoded.returncode == 0, decoded.stderr
    assert csv == decoded.stdout
    assert len(csv.splitlines()) > 1 + 5  # a header and the frames of 1.5 s at 10 Hz


async def test_a_rate_set_on_the_page_is_the_parameter_a_ground_station_reads(console):
    gcs = console.gcs
    async with aiohttp.ClientSession() as session:
        status, data = await post(
            session,
            f"{console.url}/api/rates",
            {"name": "RATE_GPS_RAW", "value": 2},
            headers=console.origin,
        )
        uptime = data.pop("uptime")
        assert (status, data) == (200, {"name": "RATE_GPS_RAW", "value": 2.0, "accepted": True})
        status, data = await post(
            session,
            f"{console.url}/api/rates",
            {"name": "RATE_GPS_RAW", "value": -5},
            headers=console.origin,
        )
        assert status == 400 and data["value"] == 2.0 and not data["accepted"]
        status, _ = await post(
            session,
            f"{console.url}/api/rates",
            {"name": "SYSID_THISMAV", "value": 3},
            headers=console.origin,
        )
        assert status == 400  # rates only
        status, data = await post(
            session,
            f"{console.url}/api/rates",
            {"name": ["RATE_GPS_RAW"], "value": 3},
            headers=console.origin,
        )
        assert status == 400 and "is not a rate parameter" in data["error"]
        state = await get_json(session, f"{console.url}/api/state")
        assert state["bridge"]["rates"]["RATE_GPS_RAW"] == 2.0
        # The answer's uptime is the states' clock: a state made later is no earlier.
        assert state["bridge"]["uptime"] >= uptime
    gcs.mav.param_request_read_send(1, 1, b"RATE_GPS_RAW", -1)
    value = wait_for(gcs, "PARAM_VALUE", condition=lambda m: m.param_id == "RATE_GPS_RAW")
    assert value.param_value == 2.0
    drain(gcs, 0.3)
    heard = [m for m in drain(gcs, 2.0) if m.get_type() == "GPS_RAW_INT"]
    assert 2 <= len(heard) <= 6, len(heard)  # 2 Hz now, not the 5 Hz default


# -- safety: daemons of their own --------------------------------------------------------------


def own_console(
    start_daemon: Any, tmp_path: Path, web: str, listen: str, reach: str = "127.0.0.1"
) -> Daemon:
    """A daemon of the test's own on the simulator, ``web`` the lines of its [web] section,
    its console on ``listen`` (--web); returned once it answers HTTP on ``reach``."""
    config = write_config(tmp_path, f"[web]\n{web}")
    daemon = start_daemon(
        "run", "--config", str(config), "--simulate", "--out", "udp:127.0.0.1:9", "--web", listen
    )
    wait_for_http(reach, int(listen.rsplit(":", 1)[-1]), daemon)
    return daemon


def non_loopback_address() -> str:
    """An address of this machine beyond loopback, or 0.0.0.0 (every address) when none."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("192.0.2.1", 9))  # TEST-NET: nothing is sent, a route is chosen
            address = s.getsockname()[0]
        except OSError:
            return "0.0.0.0"
    return "0.0.0.0" if address.startswith("127.") else address


async def test_beyond_loopback_without_a_password_is_read_only(start_daemon, tmp_path: Path):
    host, port = non_loopback_address(), free_tcp_port()
    reach = "127.0.0.1" if host == "0.0.0.0" else host
    daemon = own_console(
        start_daemon, tmp_path, f"recordings = '{tmp_path}/recordings'\n", f"{host}:{port}", reach
    )
    url = f"http://{reach}:{port}"
    origin = {"Origin": url}
    async with aiohttp.ClientSession() as session:
        state = await get_json(session, f"{url}/api/state")
        assert state["read_only"] is True
        for path, body in [
            ("/api/calibration", {"action": "start"}),
            ("/api/recording", {"action": "start", "tlog": True}),
            ("/api/rates", {"name": "RATE_AHRS2", "value": 1}),
        ]:
            status, data = await post(session, url + path, body, headers=origin)
            assert status == 403 and "read-only" in data["error"], (path, data)
        state = await get_json(session, f"{url}/api/state")
    assert state["calibration"]["state"] == "idle"
    assert state["bridge"]["recording"] == {"capture": None, "tlog": None, "error": None}
    assert state["bridge"]["rates"]["RATE_AHRS2"] == 5.0
    assert not (tmp_path / "recordings").exists()
    warnings = [line for line in daemon.log.splitlines() if "read-only" in line]
    assert len(warnings) == 1 and "WARNING" in warnings[0], daemon.log


async def test_with_a_password_commands_need_a_session_cookie(start_daemon, tmp_path: Path):
    (tmp_path / "password").write_text("correct horse\n")
    port = free_tcp_port()
    web = f"password_file = '{tmp_path}/password'\nrecordings = '{tmp_path}/rec'\n"
    daemon = own_console(start_daemon, tmp_path, web, str(port))  # a port alone: loopback
    url = f"http://127.0.0.1:{port}"
    origin = {"Origin": url}
    # unsafe: the jar keeps cookies of an IP address (127.0.0.1), as a browser does.
    async with aiohttp.ClientSession(cookie_jar=aiohttp.CookieJar(unsafe=True)) as session:
        state = await get_json(session, f"{url}/api/state")
        assert (state["login_required"], state["logged_in"], state["read_only"]) == (
            True,
            False,
            False,
        )
        status, data = await post(
            session, f"{url}/api/calibration", {"action": "cancel"}, headers=origin
        )
        assert status == 403 and "log in" in data["error"]
        codes = []
        for _ in range(4):
            async with session.post(
                f"{url}/api/login", json={"password": "wrong"}, headers=origin
            ) as response:
                codes.append(response.status)
                retry_after = response.headers.get("Retry-After")
        assert codes == [401, 401, 401, 429], codes
        await asyncio.sleep(float(retry_after))
        async with session.post(
            f"{url}/api/login", json={"password": "correct horse"}, headers=origin
        ) as response:
            assert response.status == 204
            cookie = response.headers["Set-Cookie"]
        assert cookie.startswith("navbridge_session=")
        assert "HttpOnly" in cookie and "SameSite=Strict" in cookie and "Path=/" in cookie
        status, data = await post(
            session, f"{url}/api/calibration", {"action": "cancel"}, headers=origin
        )
        assert (status, data) == (200, {"result": "accepted"})
        state = await get_json(session, f"{url}/api/state")
        assert state["logged_in"] is True
        await post(session, f"{url}/api/logout", {}, headers=origin)
        status, _ = await post(
            session, f"{url}/api/calibration", {"action": "cancel"}, headers=origin
        )
        assert status == 403
    assert "correct horse" not in daemon.log


def wait_for_http(host: str, port: int, daemon: Daemon, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex((host, port)) == 0:
                return
        assert daemon.proc.poll() is None, daemon.log
        time.sleep(0.1)
    raise AssertionError(f"no web console on {host}:{port} within {timeout} s")


async def test_every_address_answers_as_reached_and_names_only_when_listed(
    start_daemon, tmp_path: Path
):
    port = free_tcp_port()
    own_console(start_daemon, tmp_path, "hostnames = ['nav.test']\n", f"0.0.0.0:{port}")
    lan = non_loopback_address()
    async with aiohttp.ClientSession() as session:
        for host, status in [
            (f"127.0.0.1:{port}", 200),
            (f"localhost:{port}", 200),
            (f"NAV.test:{port}", 200),  # listed
            (f"nav.other:{port}", 421),
            (f"evil.example:{port}", 421),
            (f"0.0.0.0:{port}", 421),
            (f"192.0.2.1:{port}", 421),  # an address, but not the one it arrived at
        ]:
            url = f"http://127.0.0.1:{port}/api/state"
            async with session.get(url, headers={"Host": host}) as answer:
                assert answer.status == status, host
        if lan != "0.0.0.0":  # the machine has an address beyond loopback: reached by it
            async with session.get(f"http://{lan}:{port}/api/state") as answer:
                assert answer.status == 200
            async with session.get(
                f"http://{lan}:{port}/api/state", headers={"Host": f"localhost:{port}"}
            ) as answer:
                assert answer.status == 421  # localhost only through loopback


async def test_500_commands_sent_at_once_are_limited_as_mqtts_are(start_daemon, tmp_path: Path):
    port = free_tcp_port()
    daemon = own_console(start_daemon, tmp_path, "", str(port))
    url = f"http://127.0.0.1:{port}"
    origin = {"Origin": url}
    answers: list[tuple[int, Any, str | None]] = []

    async def command(session: aiohttp.ClientSession, i: int) -> None:
        body = {"action": "start" if i % 2 == 0 else "cancel"}
        async with session.post(f"{url}/api/calibration", json=body, headers=origin) as response:
            answers.append(
                (response.status, await response.json(), response.headers.get("Retry-After"))
            )

    connector = aiohttp.TCPConnector(limit=20)
    async with aiohttp.ClientSession(connector=connector) as session:
        started = time.monotonic()
        await asyncio.gather(*(command(session, i) for i in range(500)))
        elapsed = time.monotonic() - started
        accepted = [a for a in answers if a[0] == 200]
        refused = [a for a in answers if a[0] == 429]
        assert len(accepted) + len(refused) == 500, {a[0] for a in answers}
        assert COMMAND_BURST <= len(accepted) <= COMMAND_BURST + COMMAND_RATE * elapsed + 1
        for _, data, retry_after in refused:
            assert "too many commands" in data["error"] and retry_after == "1", data
        state = await get_json(session, f"{url}/api/state")
        assert state["bridge"]["web"]["commands_refused"] == len(refused)
        # The bucket refills: a command goes through again.
        deadline = time.monotonic() + 20
        while True:
            status, _ = await post(
                session, f"{url}/api/calibration", {"action": "cancel"}, headers=origin
            )
            if status == 200:
                break
            assert status == 429 and time.monotonic() < deadline
            await asyncio.sleep(0.5)
    warnings = [line for line in daemon.log.splitlines() if "refused a command" in line]
    assert len(warnings) == 1 and "WARNING" in warnings[0], daemon.log  # then summaries only


def from_address(address: str) -> aiohttp.ClientSession:
    """A client whose connections come from ``address`` (any of 127/8 on loopback)."""
    connector = aiohttp.TCPConnector(local_addr=(address, 0), force_close=True)
    return aiohttp.ClientSession(connector=connector)


async def test_guesses_from_ever_new_addresses_are_limited_all_together(
    start_daemon, tmp_path: Path
):
    (tmp_path / "password").write_text("correct horse\n")
    port = free_tcp_port()
    daemon = own_console(
        start_daemon, tmp_path, f"password_file = '{tmp_path}/password'\n", str(port)
    )
    url = f"http://127.0.0.1:{port}"
    origin = {"Origin": url}
    codes: list[int] = []
    started = time.monotonic()
    for i in range(30):  # one guess from each address: none is slowed down on its own
        async with from_address(f"127.0.3.{i + 2}") as session:
            status, data = await post(
                session, f"{url}/api/login", {"password": f"guess{i}"}, headers=origin
            )
            codes.append(status)
            if status == 429:
                assert "all addresses" in data["error"], data
    elapsed = time.monotonic() - started
    heard = codes.count(401)
    assert heard + codes.count(429) == 30, codes
    assert heard <= EVERYONE_BURST + elapsed / EVERYONE_INTERVAL + 1, codes
    paused = [line for line in daemon.log.splitlines() if "logins refused unheard" in line]
    assert len(paused) == 1 and "WARNING" in paused[0], daemon.log
    # Once the guesses stop, the right password from anywhere logs in.
    deadline = time.monotonic() + 30
    async with from_address("127.0.4.1") as session:
        while True:
            async with session.post(
                f"{url}/api/login", json={"password": "correct horse"}, headers=origin
            ) as response:
                if response.status == 204:
                    break
                assert response.status == 429 and time.monotonic() < deadline
                await asyncio.sleep(float(response.headers["Retry-After"]))


async def test_with_a_password_the_live_view_needs_a_session(start_daemon, tmp_path: Path):
    (tmp_path / "password").write_text("correct horse\n")
    port = free_tcp_port()
    web = f"password_file = '{tmp_path}/password'\nmax_clients = 2\n"
    own_console(start_daemon, tmp_path, web, str(port))
    url = f"http://127.0.0.1:{port}"
    origin = {"Origin": url}
    # unsafe: the jar keeps cookies of an IP address (127.0.0.1), as a browser does.
    async with aiohttp.ClientSession(cookie_jar=aiohttp.CookieJar(unsafe=True)) as session:
        # Idle pages nobody logged in cannot take the places (max_clients = 2).
        for _ in range(4):
            with pytest.raises(aiohttp.WSServerHandshakeError) as refused:
                await session.ws_connect(f"{url}/ws", headers=origin)
            assert refused.value.status == 403
        async with session.post(
            f"{url}/api/login", json={"password": "correct horse"}, headers=origin
        ) as response:
            assert response.status == 204
        pages = [await session.ws_connect(f"{url}/ws", headers=origin) for _ in range(2)]
        for ws in pages:
            assert (await states(ws, 1.0))[-1]["logged_in"] is True
        # Logging out closes the session's pages.
        await post(session, f"{url}/api/logout", {}, headers=origin)
        for ws in pages:
            while (msg := await ws.receive(timeout=10)).type == aiohttp.WSMsgType.TEXT:
                pass
            assert msg.type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED), msg
            await ws.close()
        with pytest.raises(aiohttp.WSServerHandshakeError) as refused:
            await session.ws_connect(f"{url}/ws", headers=origin)
        assert refused.value.status == 403
