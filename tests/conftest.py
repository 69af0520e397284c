from __future__ import annotations

import os
import signal
from collections.abc import AsyncIterator, Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import pytest_asyncio
from browser import CHROMIUM_ARGS, VIEWPORTS, chromium
from helpers import Daemon, PtyDevice, ground_station
from hypothesis import settings
from mqtt_broker import Broker, mosquitto_binary

# The suite gives the same answer for the same code: hypothesis draws its examples from a seed
# fixed by each test (as the fuzzers in CI run from a fixed seed). Exploring with fresh random
# examples is a choice: HYPOTHESIS_PROFILE=explore.
settings.register_profile("ci", derandomize=True, database=None)
settings.register_profile("explore")
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

# A shell starts a background job with SIGINT ignored, and children inherit that: tests that
# press Ctrl-C in a tool (the magcal client, the monitor) would then see no KeyboardInterrupt.
# A handler here is reset to the default in every child at exec, whatever launched the suite.
signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture
def device(tmp_path: Path) -> Iterator[PtyDevice]:
    dev = PtyDevice(tmp_path / "nav0")
    yield dev
    dev.close()


@pytest.fixture
def gcs() -> Iterator[tuple[Any, int]]:
    conn, port = ground_station()
    yield conn, port
    conn.close()


@pytest.fixture
def start_daemon(tmp_path: Path) -> Iterator[Callable[..., Daemon]]:
    """Start the real daemon; every one started is stopped (and must exit 0) at teardown."""
    started: list[Daemon] = []

    def start(
        *args: str,
        env: dict[str, str] | None = None,
        preexec: Callable[[], None] | None = None,
    ) -> Daemon:
        d = Daemon(args, tmp_path / f"daemon{len(started)}.log", env, preexec)
        started.append(d)
        return d

    yield start
    for d in started:
        d.stop()


@pytest.fixture
def absent_broker(tmp_path: Path) -> Iterator[Broker]:
    """A real mosquitto broker, not running yet: ``start()`` it when the test wants it; the
    test is skipped where mosquitto is not installed."""
    binary = mosquitto_binary()
    if binary is None:
        pytest.skip("mosquitto is not installed (apt-get install mosquitto): no broker to test")
    b = Broker(binary, tmp_path)
    yield b
    b.stop()


@pytest.fixture
def broker(absent_broker: Broker) -> Broker:
    """A real mosquitto broker, running."""
    absent_broker.start()
    return absent_broker


@pytest_asyncio.fixture(scope="session", loop_scope="session")
async def browser() -> AsyncIterator[Any]:
    """Headless Chromium (the system's) under Playwright, once for the session; the test is
    skipped where either is missing. Tests that use it run in the session's event loop
    (``pytest.mark.asyncio(loop_scope="session")``): Playwright's sync API would leave its own
    loop marked running and break every asyncio test after it."""
    executable = chromium()
    if executable is None:
        pytest.skip("chromium is not installed (apt-get install chromium): no browser to test")
    try:
        from playwright.async_api import async_playwright
    except ImportError:
        pytest.skip("playwright is not installed (pip install -e '.[test]'): no browser to test")
    async with async_playwright() as p:
        b = await p.chromium.launch(executable_path=executable, headless=True, args=CHROMIUM_ARGS)
        yield b
        await b.close()


@pytest_asyncio.fixture(loop_scope="session")
async def page(request: pytest.FixtureRequest, browser: Any) -> AsyncIterator[Any]:
    """A page in a new browser context, laptop-sized; ``@pytest.mark.parametrize("page",
    ["phone"], indirect=True)`` makes it phone-sized (browser.VIEWPORTS)."""
    context = await browser.new_context(**VIEWPORTS[getattr(request, "param", "laptop")])
    context.set_default_timeout(15_000)
    yield await context.new_page()
    await context.close()
