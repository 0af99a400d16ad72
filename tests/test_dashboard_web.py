"""The dashboard renders: a recorded sil run served by the web viewer on 127.0.0.1, opened in
Debian's headless Chromium driven by Playwright (never a browser Playwright downloads), and a
screenshot that is not blank and shows the robot's links in the robot panel.

Needs the system package `chromium` and the Python package `playwright` (both installed by the
Makefile's set-up). Without them the test skips on a developer's machine and FAILS on CI (CI set).
Every request the viewer makes outside 127.0.0.1 (fonts, analytics, release checks) is aborted.
"""

from __future__ import annotations

import io
import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

import dashboards
from dashboards import layout as L
from dashboards import viewer as V

REPO = Path(__file__).resolve().parents[1]
CHROMIUM_NAMES = ("chromium", "chromium-browser")
RENDER_TIMEOUT = 120.0


def _missing(what: str):
    if os.environ.get("CI"):
        pytest.fail(f"{what} (CI is set: this test must run, see the Makefile's set-up)")
    pytest.skip(what)


def _chromium() -> str:
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    _missing("Debian's chromium is not installed (apt-get install chromium)")


def _robot_pixels(png: bytes) -> tuple[float, int]:
    """(grey-level standard deviation of the whole image, pixels of the link colour inside the
    robot panel: the left column's upper half)."""
    from PIL import Image
    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    h, w, _ = img.shape
    panel = img[int(0.05 * h):int(0.5 * h), :int(0.3 * w)]
    near = np.all(np.abs(panel - np.array(L.LINK_COLOUR)) <= 25, axis=-1)
    return float(img.mean(axis=-1).std()), int(near.sum())


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory):
    from bench.loop.runner import run_scenario
    from bench.scenario import load
    out = tmp_path_factory.mktemp("position_step")
    scn = load(REPO / "scenarios" / "position-step-20.toml")   # hangs from A: the robot stays in view
    run_scenario(scn, "sil", out, rrd=True)   # run.rrd made from the run's archive
    return out


def test_web_viewer_in_headless_chromium_shows_the_robot(recorded_run, tmp_path):
    chromium = _chromium()
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _missing("the playwright Python package is not installed (pip install -e '.[test]')")
    rrd = recorded_run / dashboards.RRD_FILE
    proc = V.start_web([rrd], web_port=0, log_path=tmp_path / "rerun.log")
    outside: list[str] = []
    shot = tmp_path / "dashboard.png"
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=chromium, headless=True,
                                         args=["--use-angle=swiftshader", "--enable-unsafe-swiftshader"])
            try:
                page = browser.new_page(viewport={"width": 1600, "height": 1000})

                def loopback_only(route):
                    url = route.request.url
                    if url.startswith(("http://127.0.0.1:", "data:", "blob:")):
                        route.continue_()
                    else:
                        outside.append(url)
                        route.abort()
                page.route("**/*", loopback_only)
                page.goto(proc.url)
                page.wait_for_selector("canvas", state="visible", timeout=60_000)
                deadline = time.monotonic() + RENDER_TIMEOUT
                while True:      # wait until the viewer has drawn the robot (it loads, then paints)
                    png = page.screenshot()
                    std, links = _robot_pixels(png)
                    if (std > 10 and links >= 30) or time.monotonic() > deadline:
                        break
                    time.sleep(1.0)
                shot.write_bytes(png)
            finally:
                browser.close()
    finally:
        proc.stop()
    assert shot.stat().st_size > 0
    assert std > 10, f"{shot}: the screenshot is blank (grey-level std {std:.1f})"
    assert links >= 30, f"{shot}: no robot links drawn in the robot panel ({links} pixels of the link colour)"
