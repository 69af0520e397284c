"""The web console says what happened and what is wrong (issue 25): each command's answer
beside its control, a refused rate's reason, the calibration's buttons by its state, a typed rate
kept until Set or Escape, trouble marked in words and colour, the unit card. Headless Chromium
against the real daemon on its built-in simulator, as tests/test_web_console.py does; the
faults are the simulator's own (``--sim-fault``).
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator

import pytest
from browser import Console, chromium, screenshot, start_console

if chromium() is None:
    pytest.skip("chromium is not installed (apt-get install chromium)", allow_module_level=True)
playwright = pytest.importorskip("playwright.async_api", reason="playwright is not installed")
expect = playwright.expect
expect.set_options(timeout=20_000)

pytestmark = [pytest.mark.asyncio(loop_scope="session"), pytest.mark.xdist_group("browser")]

NUMBER = re.compile(r"-?\d+(\.\d+)?")
LAPTOP = {"width": 1366, "height": 850}


@pytest.fixture(scope="module")
def console(tmp_path_factory) -> Iterator[Console]:
    tmp = tmp_path_factory.mktemp("feedback")
    c = start_console(tmp, extra=("--sim-cal-duration", "4", "--sim-rate", "20"))
    yield c
    assert c.stop() == 0, c.daemon.log


@pytest.fixture(scope="module")
def troubled_console(tmp_path_factory) -> Iterator[Console]:
    """A GPS loss and a gyro fault from 3 s of the simulator's time on, for good."""
    tmp = tmp_path_factory.mktemp("trouble")
    faults = ("--sim-fault", "gps-loss=3:100000", "--sim-fault", "sensor=gyro:3:100000")
    c = start_console(tmp, extra=faults)
    yield c
    assert c.stop() == 0, c.daemon.log


async def open_page(page, console: Console):
    await page.set_viewport_size(LAPTOP)
    await page.goto(console.url)
    await expect(page.get_by_test_id("connection")).to_contain_text("live")
    await expect(page.get_by_test_id("latitude")).to_have_text(NUMBER)
    return page


def rate_row(page, key: str):
    return (
        page.get_by_test_id("rates")
        .get_by_role("row")
        .filter(has=page.get_by_role("button", name=f"Set {key}", exact=True))
    )


async def on_screen(locator) -> None:
    """``locator`` comes to be on the screen as it is scrolled (all but a sliver: the page may
    still move by a fraction of a pixel as its other cards fill in)."""
    await expect(locator).to_be_in_viewport(ratio=0.95)


async def test_a_command_s_answer_shows_beside_its_control_and_stays(page, console, tmp_path):
    await open_page(page, console)
    start = page.get_by_role("button", name="Start recording")
    await start.scroll_into_view_if_needed()
    await start.click()
    answer = page.get_by_test_id("recording-feedback")
    await expect(answer).to_contain_text(re.compile(r"recording to navbridge-\d{8}-\d{6}\.navcap"))
    await on_screen(answer)  # not off screen, away from the button
    stop = page.get_by_role("button", name="Stop recording")
    await stop.click()
    await expect(answer).to_contain_text("recorded")
    # Not faded away: still there long after the header's line would have gone.
    await page.wait_for_timeout(8000)
    await expect(answer).to_be_visible()
    await expect(answer).to_contain_text("recorded")


async def test_a_refused_rate_shows_its_reason_and_range_in_its_row(page, console, tmp_path):
    await open_page(page, console)
    row = rate_row(page, "attitude")
    await expect(row.get_by_role("rowheader")).to_contain_text("RATE_ATTITUDE")  # secondary
    field = page.get_by_label("attitude Hz", exact=True)
    await field.fill("5000")
    await page.get_by_role("button", name="Set attitude", exact=True).click()
    said = page.get_by_test_id("rate-feedback-attitude")
    await expect(said).to_contain_text("refused")
    await expect(said).to_contain_text("out of range: 0 to 1000")
    await expect(said).not_to_contain_text("400 Bad Request")
    await on_screen(said)
    assert console.state()["bridge"]["rates"]["RATE_ATTITUDE"] == -1  # unchanged
    await expect(field).to_have_value("5000")  # kept, to be corrected
    await said.scroll_into_view_if_needed()
    await screenshot(page, "rate-refused", tmp_path, full_page=False)
    await field.press("Escape")
    await expect(field).to_have_value("frame")  # the TOML's word for -1


async def test_a_typed_rate_is_kept_and_marked_until_set_or_escape(page, console):
    await open_page(page, console)
    field = page.get_by_label("scaled_pressure Hz", exact=True)
    await expect(field).to_have_value("1")
    await field.fill("2.5")
    await page.get_by_role("heading", name="Endpoints").click()  # the field loses the focus
    await page.wait_for_timeout(1500)  # several states shown meanwhile
    await expect(field).to_have_value("2.5")
    said = page.get_by_test_id("rate-feedback-scaled_pressure")
    await expect(said).to_contain_text("not applied")
    assert console.state()["bridge"]["rates"]["RATE_PRESSURE"] == 1
    await page.get_by_role("button", name="Set scaled_pressure", exact=True).click()
    await expect(said).to_contain_text("now 2.5 Hz")
    assert console.state()["bridge"]["rates"]["RATE_PRESSURE"] == 2.5
    await field.fill("1")
    await field.press("Enter")
    await expect(said).to_contain_text("now 1 Hz")


async def test_a_state_made_before_a_set_does_not_undo_it_on_the_page(page, console):
    """A state already queued for the page (or in flight) when a rate is set can reach it after
    the answer does: the page keeps the answer, not that older news. The page's WebSocket is
    routed through the test (Playwright's route_web_socket), which keeps a state from before
    the Set and hands it to the page after the answer, holding back the newer ones meanwhile."""
    routes: list = []
    states: list[str] = []
    held: list[object] = []

    async def route(ws) -> None:
        server = ws.connect_to_server()

        def from_server(message) -> None:
            if routes[0] is ws and held:  # the old state is being looked at: the new ones wait
                held.append(message)
                return
            if json.loads(message).get("type") == "state":
                states.append(message)
            ws.send(message)

        routes.append(ws)
        server.on_message(from_server)

    await page.route_web_socket(re.compile(r"/ws$"), route)
    await open_page(page, console)
    field = page.get_by_label("altitude Hz", exact=True)
    await expect(field).to_have_value("5")
    await field.fill("2")
    # From here no state reaches the page but the last one it was shown before the Set, as if
    # that one had been the last still queued for it when the answer came.
    held.append(None)
    before = json.loads(states[-1])
    assert before["type"] == "state" and before["bridge"]["rates"]["RATE_ALTITUDE"] == 5
    await page.get_by_role("button", name="Set altitude", exact=True).click()
    said = page.get_by_test_id("rate-feedback-altitude")
    await expect(said).to_contain_text("now 2 Hz")
    # The old state, marked so that the page is seen to have shown it.
    before["bridge"]["version"] = "the state from before the Set"
    routes[0].send(json.dumps(before))
    version = page.get_by_test_id("version")
    await expect(version).to_have_text("the state from before the Set")
    await expect(field).to_have_value("2")
    await expect(said).to_contain_text("now 2 Hz")
    held.clear()  # the states go on: the next one shown is newer than the answer
    await expect(version).not_to_have_text("the state from before the Set")
    await expect(field).to_have_value("2")
    assert console.state()["bridge"]["rates"]["RATE_ALTITUDE"] == 2


async def test_calibration_buttons_are_enabled_only_where_they_mean_something(page, console):
    await open_page(page, console)
    start, cancel, accept = (
        page.get_by_role("button", name=f"{x} calibration") for x in ("Start", "Cancel", "Accept")
    )
    status = page.get_by_test_id("calibration-status")
    await expect(status).not_to_have_text(re.compile("running|waiting"))
    await expect(start).to_be_enabled()
    await expect(cancel).to_be_disabled()
    await expect(accept).to_be_disabled()
    await page.get_by_label("Autosave").uncheck()
    await start.click()
    await expect(status).to_have_text(re.compile("running|waiting"))
    await expect(start).to_be_disabled()
    await expect(cancel).to_be_enabled()
    await expect(accept).to_be_disabled()
    await expect(page.get_by_test_id("calibration-why")).to_contain_text("under way")
    await expect(page.get_by_test_id("calibration-feedback")).to_contain_text(
        "Start calibration: accepted"
    )
    # The result waits for Accept: Accept, Cancel (throws it away) and Start (anew).
    await expect(accept).to_be_enabled(timeout=30_000)
    await expect(cancel).to_be_enabled()
    await expect(page.get_by_test_id("calibration-why")).to_contain_text("Accept saves it")
    result = page.get_by_test_id("calibration-result")
    await expect(result).to_contain_text("fit not given by the unit")
    await accept.click()
    await expect(result).to_contain_text("saved")
    await expect(accept).to_be_disabled()
    await expect(cancel).to_be_disabled()
    await expect(start).to_be_enabled()
    # Said once: not "success, attempt 1, 100 %: success".
    text = await page.get_by_test_id("compass-status-0").inner_text()
    assert text.count("success") == 1, text
    # The unit named its compasses: a NAV50's three.
    await expect(page.get_by_test_id("unit-model")).to_have_text("NAV50")


async def test_the_unit_card_shows_the_unit_and_its_rate(page, console, tmp_path):
    await open_page(page, console)
    await expect(page.get_by_test_id("unit-firmware")).to_contain_text("122-byte frames")
    await expect(page.get_by_test_id("unit-options")).to_contain_text("no dual-antenna heading")
    await expect(page.get_by_test_id("unit-options")).to_contain_text("no vertical mode")
    await expect(page.get_by_test_id("unit-rate")).to_contain_text(re.compile(r"^20\.0 Hz"))
    await expect(page.get_by_test_id("unit-rate")).to_contain_text("gps_raw_int is set to 5 Hz")
    await expect(page.get_by_test_id("unit-streaming")).to_have_text(re.compile(r"^0:0\d:\d\d$"))
    state = console.state()["unit"]
    assert state["frame_length"] == 122 and state["streaming_for"] > 0
    await screenshot(page, "laptop", tmp_path, full_page=False)


@pytest.mark.parametrize("page", ["phone"], indirect=True)
async def test_a_phone_shows_the_unit_card_without_scrolling_sideways(page, console, tmp_path):
    await page.goto(console.url)
    await expect(page.get_by_test_id("connection")).to_contain_text("live")
    card = page.get_by_test_id("unit-rate")
    await card.scroll_into_view_if_needed()
    await expect(card).to_contain_text("Hz")
    overflow = await page.evaluate(
        "() => document.documentElement.scrollWidth - document.documentElement.clientWidth"
    )
    assert overflow <= 0
    await screenshot(page, "phone-unit", tmp_path, full_page=False)


async def test_a_gps_loss_with_a_gyro_fault_is_marked(page, troubled_console, tmp_path):
    page = await open_page(page, troubled_console)
    fix = page.get_by_test_id("fix")
    await expect(fix).to_have_text("⚠ no fix")
    await expect(fix).to_have_class(re.compile(r"\btrouble\b"))
    await expect(page.get_by_test_id("hdop")).to_have_text("— (no fix)")
    await expect(page.get_by_test_id("vdop")).to_have_text("— (no fix)")
    await expect(page.get_by_test_id("alt-gps")).to_contain_text("(last known, no fix)")
    faults = page.get_by_test_id("faults")
    await expect(faults).to_have_text("⚠ gyro")
    await expect(faults).to_have_class(re.compile(r"\btrouble\b"))
    badge = page.get_by_test_id("connection")
    await expect(badge).to_have_text("live: ⚠ no fix, gyro fault")
    assert await badge.evaluate("e => getComputedStyle(e).backgroundColor") != (
        await page.evaluate(
            "() => getComputedStyle(document.documentElement).getPropertyValue('--good')"
        )
    )
    await expect(badge).to_have_class(re.compile(r"\btrouble\b"))
    # The spare gyro took over: a redundant unit (a NAV40 or NAV50).
    await expect(page.get_by_test_id("gyro-source")).to_have_text("internal #2")
    await expect(page.get_by_test_id("unit-model")).to_have_text("NAV40 or NAV50")
    await screenshot(page, "gps-loss-fault", tmp_path, full_page=False)
