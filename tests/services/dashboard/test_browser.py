"""The dashboard and the viewer in a real browser: Debian's Chromium driven by Playwright.

The live test starts the router, the four services and the dashboard as processes over real Zenoh
sessions, evaluates one episode through them, and watches the page fill and update. The static test
writes a run folder's page and steps through it from the file alone. With TSNAV_SCREENSHOTS=DIR set
(scripts/screenshots.sh sets docs/images) the screenshots go there, for the README.
"""

from __future__ import annotations

import json
import os
import shutil
import threading
import urllib.request
from pathlib import Path

import pytest

from tsnav.dataset.episodes import find_episode
from tsnav.evaluation.evaluate import RunFolder, evaluate, run_manifest
from tsnav.kernel.config import load
from tsnav.navigator.client import SystemClient
from tsnav.ops.local import free_port

pytestmark = pytest.mark.slow
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
EPISODE = "val_seen:val_seen_0000"


def screenshot_path(tmp_path: Path, name: str) -> Path:
    folder = os.environ.get("TSNAV_SCREENSHOTS")
    return Path(folder) / name if folder else tmp_path / name


@pytest.fixture(scope="module")
def browser():
    if not Path(CHROMIUM).exists():
        pytest.skip("Debian's chromium is not installed (the README's test command installs it)")
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as p:
        # no background networking: this machine's closed network refuses Chromium's own connections
        b = p.chromium.launch(
            executable_path=CHROMIUM,
            args=[
                "--no-sandbox",
                "--disable-gpu",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--no-first-run",
            ],
        )
        yield b
        b.close()


def _page(browser):
    page = browser.new_page(viewport={"width": 1400, "height": 1000})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    return page, errors


def _state(port: int) -> dict:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/state", timeout=5) as r:
        return json.loads(r.read())


def test_a_dashboard_started_before_any_system_waits_and_says_so(bus_system, browser):
    port = free_port()
    bus_system([("dashboard", ["--set", f"dashboard.port={port}"])], "dashwait")
    page, errors = _page(browser)
    page.goto(f"http://127.0.0.1:{port}/")
    page.wait_for_selector("#no-system", timeout=15_000)
    assert "waiting" in page.inner_text("#no-system")
    assert "Waiting for an episode" in page.inner_text("#episode")
    assert [h["service"] for h in _state(port)["health"]] == ["dashboard"]
    assert not errors
    page.close()


def test_the_live_dashboard_shows_an_episode_as_it_runs(bus_system, browser, tmp_path):
    port = free_port()
    system = bus_system(
        [
            ("sim", []),
            ("perception", []),
            ("planner", []),
            ("judge", []),
            ("dashboard", ["--set", f"dashboard.port={port}"]),
        ],
        "dashlive",
    )
    client = SystemClient(system.session, system.namespace, 60.0)
    ep = find_episode(EPISODE)
    cfg = load(env={})
    folder = RunFolder(tmp_path / "run", run_manifest("val_seen", [ep], cfg, "three-step"), False)
    page, errors = _page(browser)
    page.goto(f"http://127.0.0.1:{port}/")
    page.wait_for_selector(".pill.up", timeout=15_000)  # the services' health, from their tokens
    assert {"sim", "perception", "planner", "judge"} <= {h["service"] for h in _state(port)["health"]}

    done = threading.Event()

    def run() -> None:
        try:
            evaluate(client, [ep], folder, cfg.nav, publish=client.publish, announce=client.announce)
        finally:
            done.set()

    threading.Thread(target=run, daemon=True).start()
    page.wait_for_selector("#plan li[data-state]", timeout=60_000)
    if page.inner_text("#status") == "running":  # nothing of the goal while it runs
        assert page.locator("polyline.reference").count() == 0
        assert page.locator("circle.goal").count() == 0
    strip = page.wait_for_selector("#strip img", timeout=30_000)
    page.wait_for_function(
        "document.querySelector('#strip img') && document.querySelector('#strip img').naturalWidth > 1000"
    )
    assert strip.get_attribute("alt").startswith("the 12-view panorama")
    assert page.locator("#strip .marker").count() >= 1
    assert page.locator("#candidates .cand").count() >= 1
    page.wait_for_selector("#map svg line", timeout=30_000)
    first = page.locator("#map svg line").count()
    page.wait_for_function(f"document.querySelectorAll('#map svg line').length > {first}", timeout=60_000)
    page.wait_for_selector("#verdicts li[data-decision]", timeout=120_000)
    assert done.wait(300), "the episode did not finish"
    page.wait_for_selector("polyline.reference", timeout=15_000)  # the outcome, once it has ended
    page.wait_for_function("document.querySelector('#progress').innerText.includes('1/1')", timeout=15_000)
    record = folder.records[ep.episode_id]
    assert page.inner_text("#status") == ("success" if record["metrics"]["SR"] else "failure")
    assert page.locator("circle.goal").count() == 1
    page.screenshot(path=str(screenshot_path(tmp_path, "dashboard.png")), full_page=True)
    assert not errors
    page.close()


def test_the_static_viewer_steps_through_a_run_from_its_files(browser, tmp_path, run_with_views):
    from tsnav.ops.viewer import write_site

    index = write_site(run_with_views)
    page, errors = _page(browser)
    page.goto(index.as_uri())
    page.wait_for_selector("#results")
    assert "SR" in page.inner_text("#results")
    items = page.locator("#episodes li")
    assert items.count() == 2
    items.nth(1).click()
    label = page.inner_text("#step-label")
    assert label == "the end"
    page.click("#prev")
    assert page.inner_text("#step-label") != label
    page.wait_for_function(
        "document.querySelector('#strip img') && document.querySelector('#strip img').naturalWidth > 1000"
    )
    near_end = page.locator("#map svg line").count()
    assert near_end >= 1
    page.screenshot(path=str(screenshot_path(tmp_path, "viewer.png")), full_page=True)
    page.fill("#step", "0")
    page.dispatch_event("#step", "input")
    assert page.inner_text("#step-label") == "the plan"
    assert page.locator("#map svg line").count() < near_end  # the path as it was then
    shown = {}
    for kind in ("success", "failure", "error"):
        page.click(f"#filters button[data-filter={kind}]")
        badges = page.locator("#episodes li .badge").all_inner_texts()
        assert set(badges) <= {kind}
        shown[kind] = len(badges)
    assert sum(shown.values()) == 2
    page.click("#filters button[data-filter=all]")
    assert page.locator("#episodes li").count() == 2
    # a picture gone from the folder: the page says which, and goes on
    page.close()
    first = next((run_with_views / "views").rglob("*.jpg"))
    first.unlink()
    page, errors = _page(browser)
    page.goto(index.as_uri())
    page.click("#episodes li >> nth=0")
    page.fill("#step", "0")
    page.dispatch_event("#step", "input")
    page.wait_for_selector("#strip .missing")
    assert "panorama missing" in page.inner_text("#strip")
    assert not errors
    page.close()


@pytest.fixture
def run_with_views(tmp_path):
    """A real two-episode run folder with its views, evaluated in this process."""
    from tsnav.navigator.config import NavConfig
    from tsnav.ops.inprocess import InProcessServices

    eps = [find_episode("val_seen:0"), find_episode("val_seen:1")]
    cfg = load(env={})
    folder = RunFolder(tmp_path / "run", run_manifest("val_seen", eps, cfg, "three-step"), False, views=True)
    services = InProcessServices()
    try:
        evaluate(services, eps, folder, NavConfig())
    finally:
        services.close()
    return folder.out
