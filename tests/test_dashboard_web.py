"""The dashboard renders: a recorded sil run opened the way a person opens it, `bench view DIR
--serve`, in Debian's headless Chromium driven by Playwright (never a browser Playwright
downloads), and a screenshot that is not blank and shows the robot's links in the robot panel.

Needs the system package `chromium` and the Python package `playwright`: the Makefile's set-up
installs both, so without them the test FAILS (a broken set-up must not pass as a skip); set
BENCH_BROWSER_TEST=skip to skip it on purpose. Every request the viewer makes outside 127.0.0.1
(fonts, analytics, release checks) is aborted.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tests.dashboard_clients import (Browser, bench_command, chromium_path, robot_pixels,
                                     served_command)

REPO = Path(__file__).resolve().parents[1]
RENDER_TIMEOUT = 180.0    # generous: a loaded 2-core runner renders WebGL in software


def _missing(what: str):
    if os.environ.get("BENCH_BROWSER_TEST") == "skip":
        pytest.skip(f"{what} (BENCH_BROWSER_TEST=skip)")
    pytest.fail(f"{what}: the Makefile's set-up installs it (make setup); "
                f"BENCH_BROWSER_TEST=skip skips this test on purpose")


def _chromium() -> str:
    path = chromium_path()
    if path is None:
        _missing("Debian's chromium is not installed (apt-get install chromium)")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        _missing("the playwright Python package is not installed (pip install -e '.[test]')")
    return path


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory):
    from bench.run import run_scenario
    from bench.scenario import load
    out = tmp_path_factory.mktemp("position_step")
    scn = load(REPO / "scenarios" / "position-step-20.toml")   # hangs from A: the robot stays in view
    run_scenario(scn, "sil", out, rrd=True)   # run.rrd made from the run's archive
    return out


def test_bench_view_serve_in_headless_chromium_shows_the_robot(recorded_run, tmp_path):
    chromium = _chromium()
    shot = tmp_path / "dashboard.png"
    with served_command(bench_command("view", str(recorded_run), "--serve", "--web-port", "0"),
                        cwd=REPO) as served:
        url = served.wait_url(60)
        browser = Browser(chromium)
        try:
            browser.open(url)
            browser.page.wait_for_selector("canvas", state="visible", timeout=90_000)
            # the viewer loads, then paints: until the robot is drawn
            png, seen = browser.wait_for(lambda png: _drawn(*robot_pixels(png)), RENDER_TIMEOUT)
        finally:
            browser.close()
        shot.write_bytes(png)
        print(f"bench view --serve: URL {served.url_t - served.t0:.1f} s, robot drawn "
              f"{'at %.1f s' % (seen - served.t0) if seen else 'never'} after the command's start")
    std, links = robot_pixels(png)
    assert std > 10, f"{shot}: the screenshot is blank (grey-level std {std:.1f})"
    assert links >= 30, f"{shot}: no robot links drawn in the robot panel ({links} pixels of the link colour)"


def _drawn(std: float, links: int) -> bool:
    return std > 10 and links >= 30
