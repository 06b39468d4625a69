"""``swarm report``: one self-contained HTML page, checked in a real browser (Debian's chromium
driven by playwright): no console error, every figure decodes to a non-empty image."""

from __future__ import annotations

import argparse
import os
import shutil
from pathlib import Path

import pytest

from beaconswarm.agents import scenario as scn
from beaconswarm.launcher import scenarios
from beaconswarm.launcher.commands import report as report_command
from beaconswarm.launcher.inproc import execute_inproc
from beaconswarm.recordings.report import build


def chromium() -> str:
    """The system's chromium; CI (.ci/run installs it) must have one, elsewhere the test skips."""
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found is None:
        if os.environ.get("SWARM_BROWSER_TESTS") == "required":
            pytest.fail("no chromium on PATH, and SWARM_BROWSER_TESTS=required (.ci/run installs it with apt)")
        pytest.skip("no chromium on PATH (apt-get install chromium)")
    return found


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("report") / "demo.mcap"
    execute_inproc(scn.with_overrides(scenarios.demo(), duration=4.0), path)
    return path


def test_the_report_opens_in_a_real_browser_with_every_figure(recording, tmp_path):
    browser_path = chromium()
    from playwright.sync_api import sync_playwright

    page_path = tmp_path / "report.html"
    parser = argparse.ArgumentParser()
    report_command.register(parser.add_subparsers())
    args = parser.parse_args(["report", str(recording), "-o", str(page_path)])
    assert args.func(args) == 0
    errors: list[str] = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=browser_path, args=["--no-sandbox"])
        try:
            page = browser.new_page(viewport={"width": 1000, "height": 1400})
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(page_path.as_uri())
            sizes = page.evaluate("Array.from(document.images).map(i => [i.alt, i.naturalWidth, i.naturalHeight])")
            headings = page.evaluate("Array.from(document.querySelectorAll('h2')).map(h => h.textContent)")
            requests = page.evaluate("performance.getEntriesByType('resource').length")
            page.screenshot(path=str(tmp_path / "report.png"), full_page=True)
        finally:
            browser.close()
    assert errors == []
    # 2 robots' error figures and the trajectories, each a real image
    assert [alt for alt, _, _ in sizes] == ["r1 localization error", "r2 localization error", "trajectories"]
    assert all(w > 100 and h > 100 for _, w, h in sizes)
    assert {"Run", "Localization error", "Trajectories", "Radio by link", "Scenario (attached)"} <= set(headings)
    assert requests == 0  # self-contained: nothing fetched
    assert (tmp_path / "report.png").stat().st_size > 10_000


def test_the_page_counts_what_the_recording_holds(recording):
    page, shown = build(recording)
    assert shown["robots"] == ["r1", "r2"] and shown["figures"] == 3
    assert shown["links"] > 0 and "<pre>" in page and "demo" in page
