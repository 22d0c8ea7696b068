"""The console in a real browser (headless Debian chromium through selenium and chromedriver).

Two parts:

* the page against a :class:`ConsoleServer` backed by the shipped
  :class:`~rovapp.ops.fakes.RecordingCommandService` (served from a thread of its own, since
  selenium blocks): buttons follow the snapshot's ``allowed`` list, START asks for confirmation,
  a 401 opens the token prompt and the saved token is used, nothing overlaps at 1280x800 (laptop)
  and 820x1180 (tablet portrait); screenshots of both go to ``$ROVAPP_CONSOLE_SCREENSHOTS`` if
  set (``docs/images`` holds the committed ones), else to the test's temporary folder;
* the whole thing: ``rovapp run`` against ``rovapp sim`` (two processes on free loopback ports,
  as in ``test_service_e2e.py``), START + confirm in the page, the vehicle arms and the mission
  phase moves, PAUSE shows paused.

Skipped, saying why, when chromium or chromedriver is missing (``.ci/run`` installs them).
Every wait is a condition polled with a bound (WebDriverWait) or an event, never a sleep.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.lifecycle.states import State
from rovapp.messages import (
    ArbiterDebug,
    FusedCommand,
    SensorHealth,
    SensorState,
    SonarScan,
    Topics,
    VehicleStatus,
)
from rovapp.mission import MISSION_STATUS, MissionStatus, Phase
from rovapp.ops.config import ConsoleConfig
from rovapp.ops.console import ConsoleServer
from rovapp.ops.fakes import RecordingCommandService
from rovapp.ops.status import status_snapshot

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver") or (
    "/usr/bin/chromedriver" if Path("/usr/bin/chromedriver").exists() else None
)
pytestmark = pytest.mark.skipif(
    CHROMIUM is None or CHROMEDRIVER is None,
    reason="needs Debian's chromium and chromium-driver (apt-get install chromium "
    f"chromium-driver); found chromium={CHROMIUM}, chromedriver={CHROMEDRIVER}",
)
webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is a dev dependency")
from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.support.ui import WebDriverWait  # noqa: E402

TOKEN = "f00dfeedf00dfeedf00dfeedf00dfeed"
LAPTOP = (1280, 800)
TABLET = (820, 1180)
PANELS = (
    "controls-panel",
    "vehicle-panel",
    "mission-panel",
    "sonar-panel",
    "sensors-panel",
    "behaviours-panel",
)


# -- the browser -------------------------------------------------------------------------------
@pytest.fixture
def browser() -> Iterator[Any]:
    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for arg in (
        "--headless=new",
        "--no-sandbox",  # CI runs as root
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--disable-extensions",
        "--no-first-run",
        "--disable-background-networking",
        "--hide-scrollbars",
        f"--window-size={LAPTOP[0]},{LAPTOP[1]}",
    ):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})  # console errors, read below
    driver = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=options)
    try:
        resize(driver, LAPTOP)
        yield driver
    finally:
        driver.quit()


def resize(driver: Any, size: tuple[int, int]) -> None:
    """Make the viewport exactly ``size`` CSS pixels at device scale 1."""
    driver.execute_cdp_cmd(
        "Emulation.setDeviceMetricsOverride",
        {"width": size[0], "height": size[1], "deviceScaleFactor": 1, "mobile": False},
    )


def wait(driver: Any, condition: Callable[[Any], Any], seconds: float = 20.0) -> Any:
    return WebDriverWait(driver, seconds, poll_frequency=0.05).until(condition)


def text_is(element_id: str, expected: str) -> Callable[[Any], bool]:
    return lambda d: d.find_element(By.ID, element_id).text == expected


def enabled(driver: Any) -> dict[str, bool]:
    return {
        c: driver.find_element(By.ID, f"btn-{c}").is_enabled()
        for c in ("start", "pause", "resume", "abort", "stop")
    }


def screenshots_dir(tmp_path: Path) -> Path:
    wanted = os.environ.get("ROVAPP_CONSOLE_SCREENSHOTS")
    path = Path(wanted) if wanted else tmp_path
    path.mkdir(parents=True, exist_ok=True)
    return path


LAYOUT_JS = """
const ids = arguments[0];
const rects = ids.map((id) => document.getElementById(id).getBoundingClientRect());
const overlaps = [];
for (let i = 0; i < rects.length; i++) for (let j = i + 1; j < rects.length; j++) {
  const a = rects[i], b = rects[j];
  const w = Math.min(a.right, b.right) - Math.max(a.left, b.left);
  const h = Math.min(a.bottom, b.bottom) - Math.max(a.top, b.top);
  if (w > 0.5 && h > 0.5) overlaps.push(ids[i] + " x " + ids[j]);
}
const clipped = [...document.querySelectorAll("button, dd, td, h2, .state")]
  .filter((e) => e.offsetParent !== null && e.scrollWidth > e.clientWidth + 1)
  .map((e) => e.id || e.textContent.trim().slice(0, 30));
const top = document.getElementById("top").getBoundingClientRect();
return {
  overlaps, clipped,
  header_over_grid: top.bottom > rects[0].top + 0.5,
  horizontal_scroll: document.documentElement.scrollWidth > window.innerWidth,
  viewport: [window.innerWidth, window.innerHeight],
  controls_bottom: document.getElementById("controls-panel").getBoundingClientRect().bottom,
};
"""


def check_layout(driver: Any, size: tuple[int, int]) -> None:
    layout = driver.execute_script(LAYOUT_JS, list(PANELS))
    assert layout["viewport"] == list(size)
    assert layout["overlaps"] == [], layout
    assert layout["clipped"] == [], layout
    assert not layout["header_over_grid"] and not layout["horizontal_scroll"], layout
    assert layout["controls_bottom"] <= size[1], "the command buttons must show without scrolling"


# -- a console on a thread of its own ----------------------------------------------------------
class ThreadedConsole:
    """A ConsoleServer with the recording fake, served by an event loop on its own thread."""

    def __init__(self, config: ConsoleConfig) -> None:
        self.config = config
        self.loop = asyncio.new_event_loop()
        self.clock = VirtualClock(1000.0)
        self.bus = Bus(self.clock)
        self.commands = RecordingCommandService(self.bus, self.clock)
        self.health: dict[str, tuple[float, SensorHealth]] = {}
        self.server = ConsoleServer(
            config,
            self.commands,
            lambda: status_snapshot(self.bus, self.clock, self.health, MISSION_STATUS),
            self.bus,
            self.clock,
        )
        self._bound = threading.Event()
        self._stop: asyncio.Event | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._main, name="test.console", daemon=True)

    def _main(self) -> None:
        try:
            self.loop.run_until_complete(self._serve())
        except BaseException as exc:  # reported to the test by start()
            self._error = exc
            self._bound.set()
        finally:
            self.loop.close()

    async def _serve(self) -> None:
        self._stop = asyncio.Event()
        ready = asyncio.Event()
        task = asyncio.create_task(self.server.run(ready), name="test.console.run")
        waiter = asyncio.create_task(ready.wait())
        await asyncio.wait({task, waiter}, return_when=asyncio.FIRST_COMPLETED)
        waiter.cancel()
        if task.done():
            task.result()  # raises what run() raised
        self._bound.set()
        await self._stop.wait()
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task

    def start(self) -> str:
        self._thread.start()
        assert self._bound.wait(20), "the console did not bind"
        if self._error is not None:
            raise self._error
        return f"http://127.0.0.1:{self.server.port}/"

    def call(self, fn: Callable[[], Any]) -> Any:
        """Run ``fn`` on the console's loop (the bus is single-threaded) and return its value."""

        async def run() -> Any:
            return fn()

        return asyncio.run_coroutine_threadsafe(run(), self.loop).result(20)

    def stop(self) -> None:
        if self._stop is not None and not self.loop.is_closed():
            self.loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(20)
        assert not self._thread.is_alive()

    def populate(self) -> None:
        """A vehicle mid-mission: what the screenshots show."""

        def publish() -> None:
            now = self.clock.now()
            bus = self.bus
            bus.publish(Topics.VEHICLE, VehicleStatus(now, True, "ALT_HOLD", 2, True))
            bus.publish(
                MISSION_STATUS,
                MissionStatus(now, Phase.FOLLOW, 2, 0, 0.0, 1.0, 1, 2, 2, 1, 0),
            )
            bus.publish(
                Topics.SONAR,
                SonarScan(
                    now,
                    (180.0, 172.0, 164.0, 156.0, 148.0),
                    (1.02, 1.04, 1.12, float("nan"), 1.38),
                    (0.9, 0.9, 0.8, 0.0, 0.7),
                ),
            )
            bus.publish(
                Topics.ARBITER_DEBUG,
                ArbiterDebug(
                    now,
                    {"near": 0.3},
                    {"cruise": 0.8, "edge": 0.55, "heading": 0.2, "depth": 1.0, "contour": 0.1},
                    FusedCommand(now, 0.3, 0.0, 0.0, 0.1),
                ),
            )
            for name, state, rate in (
                ("ping1d", SensorState.OK, 10.0),
                ("sonar", SensorState.OK, 5.0),
                ("compass", SensorState.DEGRADED, 9.2),
                ("depth", SensorState.OK, 10.0),
            ):
                record = SensorHealth(now, name, state, rate, 0.05, rejected=int(rate < 10))
                self.health[name] = (now, record)

        self.call(publish)


@pytest.fixture
def console() -> Iterator[ThreadedConsole]:
    served = ThreadedConsole(ConsoleConfig(port=0))
    yield served
    served.stop()


@pytest.fixture
def token_console(tmp_path: Path) -> Iterator[ThreadedConsole]:
    path = tmp_path / "console.token"
    path.write_text(TOKEN + "\n", encoding="ascii")
    path.chmod(0o600)
    served = ThreadedConsole(ConsoleConfig(port=0, token_file=str(path)))
    yield served
    served.stop()


# -- the page against the fake lifecycle -------------------------------------------------------
def test_buttons_follow_allowed_and_start_asks_first(
    browser: Any, console: ThreadedConsole, tmp_path: Path
) -> None:
    url = console.start()
    browser.get(url)
    wait(browser, text_is("state", "IDLE"))
    wait(browser, text_is("conn", "live"))
    assert enabled(browser) == {
        "start": True,
        "pause": False,
        "resume": False,
        "abort": False,
        "stop": True,
    }
    dialog = browser.find_element(By.ID, "confirm")
    browser.find_element(By.ID, "btn-start").click()
    wait(browser, lambda d: dialog.is_displayed())
    browser.find_element(By.ID, "confirm-no").click()
    wait(browser, lambda d: not dialog.is_displayed())
    assert console.call(lambda: list(console.commands.calls)) == []  # cancelled: nothing sent

    browser.find_element(By.ID, "btn-start").click()
    wait(browser, lambda d: dialog.is_displayed())
    browser.find_element(By.ID, "confirm-yes").click()
    wait(browser, text_is("state", "RUNNING"))
    assert console.call(lambda: list(console.commands.calls)) == [("start", "http 127.0.0.1")]
    wait(browser, lambda d: "START accepted" in d.find_element(By.ID, "last-answer").text)
    assert enabled(browser) == {
        "start": False,
        "pause": True,
        "resume": False,
        "abort": True,
        "stop": True,
    }
    browser.find_element(By.ID, "btn-pause").click()  # no confirmation for PAUSE
    wait(browser, text_is("state", "PAUSED"))
    wait(browser, lambda d: d.find_element(By.ID, "btn-resume").is_enabled())
    assert not browser.find_element(By.ID, "btn-pause").is_enabled()

    # The lifecycle moving by itself (a failsafe) shows without any click.
    console.call(lambda: console.commands.set_state(State.FAILSAFE, "sensor lost: sonar"))
    wait(browser, text_is("state", "FAILSAFE"))
    assert "sensor lost: sonar" in browser.find_element(By.ID, "state-reason").text
    assert enabled(browser) == {
        "start": False,
        "pause": False,
        "resume": False,
        "abort": False,
        "stop": True,
    }

    browser.find_element(By.ID, "btn-stop").click()  # STOP: no confirmation either
    wait(browser, text_is("state", "IDLE"))

    # What the operator sees mid-mission, at both sizes.
    browser.find_element(By.ID, "btn-start").click()
    browser.find_element(By.ID, "confirm-yes").click()
    wait(browser, text_is("state", "RUNNING"))
    console.populate()
    wait(browser, text_is("armed", "ARMED"))
    wait(browser, text_is("phase", "FOLLOW"))
    wait(browser, text_is("circuits", "1 / 2"))
    wait(browser, lambda d: "148°: 1.38 m" in d.find_element(By.ID, "sonar-ranges").text)
    wait(browser, lambda d: len(d.find_elements(By.CSS_SELECTOR, "#sensors-body tr")) == 4)
    wait(browser, lambda d: len(d.find_elements(By.CSS_SELECTOR, "#behaviours .bar-row")) == 5)
    assert "156°: no return" in browser.find_element(By.ID, "sonar-ranges").text
    out = screenshots_dir(tmp_path)
    for size, name in ((LAPTOP, "console.png"), (TABLET, "console-tablet.png")):
        resize(browser, size)
        browser.execute_script("window.dispatchEvent(new Event('resize'))")
        check_layout(browser, size)
        assert browser.save_screenshot(str(out / name))
    errors = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert errors == []


def test_401_opens_the_token_prompt_and_the_saved_token_is_sent(
    browser: Any, token_console: ThreadedConsole
) -> None:
    url = token_console.start()
    browser.get(url)
    wait(browser, text_is("state", "IDLE"))
    panel = browser.find_element(By.ID, "token-panel")
    assert not panel.is_displayed()
    browser.find_element(By.ID, "btn-stop").click()  # STOP needs no confirmation
    wait(browser, lambda d: panel.is_displayed())
    assert "token" in browser.find_element(By.ID, "token-msg").text
    assert token_console.call(lambda: list(token_console.commands.calls)) == []  # 401: no effect
    assert "refused" in browser.find_element(By.ID, "last-answer").text

    browser.find_element(By.ID, "token-input").send_keys("wrong" * 4)
    browser.find_element(By.ID, "token-save").click()
    browser.find_element(By.ID, "btn-stop").click()
    wait(
        browser,
        lambda d: panel.is_displayed() and "refused" in d.find_element(By.ID, "token-msg").text,
    )
    assert token_console.call(lambda: list(token_console.commands.calls)) == []

    browser.find_element(By.ID, "token-input").send_keys(TOKEN)
    browser.find_element(By.ID, "token-save").click()
    wait(browser, lambda d: not panel.is_displayed())
    assert browser.execute_script("return localStorage.getItem('rovapp.console.token')") == TOKEN
    browser.find_element(By.ID, "btn-start").click()
    browser.find_element(By.ID, "confirm-yes").click()
    wait(browser, text_is("state", "RUNNING"))
    calls = token_console.call(lambda: list(token_console.commands.calls))
    assert calls == [("start", "http 127.0.0.1")]
    # The token survives a reload (localStorage) and is not shown anywhere on the page.
    browser.refresh()
    wait(browser, text_is("state", "RUNNING"))
    assert TOKEN not in browser.page_source


# -- the whole thing: rovapp run + rovapp sim ----------------------------------------------------
def _receive_until(sock: socket.socket, key: str) -> None:
    while True:
        data = sock.recv(65536)  # bounded by the socket timeout
        if any(line.startswith(f"{key}=") for line in data.decode().splitlines()):
            return


@pytest.mark.slow
def test_start_and_pause_a_simulated_mission_from_the_page(browser: Any, tmp_path: Path) -> None:
    from rovapp.bench.stack import bench_config, free_port
    from tests.helpers import SIM_MAIN

    # The shipped config with the simulator and the app on free loopback ports (one file for
    # both, as `rovapp bench` does), the console on a free port, START from the operator.
    console_port = free_port(socket.SOCK_STREAM)
    config = bench_config(
        Path(__file__).resolve().parents[2] / "config.toml",
        tmp_path,
        {"ops.console.port": console_port, "app.start": "operator"},
    )
    notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    notify.bind(str(tmp_path / "notify.sock"))
    notify.settimeout(60)
    env = {
        **os.environ,
        "NOTIFY_SOCKET": str(tmp_path / "notify.sock"),
        "RUNTIME_DIRECTORY": str(tmp_path / "run"),
    }
    log_path = tmp_path / "app.log"  # a file, not a pipe: a long run must never block on it
    log = log_path.open("wb")
    sim = subprocess.Popen(
        [sys.executable, "-c", SIM_MAIN, str(config)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    app = subprocess.Popen(
        [sys.executable, "-m", "rovapp", "run", "--config", str(config)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=log,
    )
    try:
        _receive_until(notify, "READY")  # ops services (the console) start before the app
        browser.get(f"http://127.0.0.1:{console_port}/")
        wait(browser, text_is("state", "IDLE"), 60)
        wait(browser, lambda d: d.find_element(By.ID, "btn-start").is_enabled())
        assert browser.find_element(By.ID, "armed").text == "disarmed"
        before = browser.find_element(By.ID, "phase").text
        browser.find_element(By.ID, "btn-start").click()
        wait(browser, lambda d: d.find_element(By.ID, "confirm").is_displayed())
        browser.find_element(By.ID, "confirm-yes").click()
        wait(browser, text_is("state", "RUNNING"), 60)
        wait(browser, text_is("armed", "ARMED"), 60)
        wait(browser, lambda d: d.find_element(By.ID, "phase").text not in {before, "-"}, 120)
        browser.find_element(By.ID, "btn-pause").click()
        wait(browser, text_is("state", "PAUSED"), 30)
        assert "PAUSE accepted" in browser.find_element(By.ID, "last-answer").text
        app.send_signal(signal.SIGTERM)
        assert app.wait(timeout=60) == 0
    except BaseException:
        print("app log (tail):", *log_path.read_text(errors="replace").splitlines()[-40:], sep="\n")
        raise
    finally:
        notify.close()
        for proc in (app, sim):
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        log.close()
