"""The report as a browser sees it: headless Chromium through Selenium.

Needs the Debian packages ``chromium`` and ``chromium-driver`` and the
Python package ``selenium``; skipped when any of them is missing.  The
driver path is given explicitly, so Selenium Manager never tries to
download a browser or driver.
"""

from __future__ import annotations

import base64
import json
import shutil
from pathlib import Path

import pytest
from conftest_report import XSS, write_paper_campaign, write_user_campaign

from reports import render_report

pytestmark = pytest.mark.browser

webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed")
from selenium.common.exceptions import NoAlertPresentException  # noqa: E402

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")
if CHROMIUM is None or CHROMEDRIVER is None:
    pytest.skip("headless Chromium (chromium, chromium-driver) not found", allow_module_level=True)

# Flags: no sandbox (CI runs as root), and no background traffic of any kind,
# so any network request seen in the log came from the page itself.
_FLAGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--disable-quic",
          "--no-first-run", "--disable-background-networking", "--disable-component-update",
          "--disable-sync", "--disable-extensions", "--window-size=1280,2000")


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in _FLAGS:
        options.add_argument(flag)
    options.add_argument(f"--user-data-dir={tmp_path_factory.mktemp('chromium-profile')}")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    driver = webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=options)
    driver.set_page_load_timeout(60)
    yield driver
    driver.quit()


@pytest.fixture(scope="module", params=["paper", "user"])
def loaded(request, browser, tmp_path_factory):
    """Open one report; yield the driver and the folder, logs fresh for this page."""
    write = write_paper_campaign if request.param == "paper" else write_user_campaign
    folder = write(tmp_path_factory.mktemp(request.param))
    report = render_report(folder)
    browser.get_log("browser")  # drop entries left by a previous page
    browser.get_log("performance")
    browser.get(report.as_uri())
    return request.param, browser, folder


def test_no_console_errors(loaded):
    _, driver, _ = loaded
    severe = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
    assert severe == []


def test_no_network_request_leaves_the_file(loaded):
    _, driver, _ = loaded
    urls = []
    for entry in driver.get_log("performance"):
        message = json.loads(entry["message"])["message"]
        if message["method"] == "Network.requestWillBeSent":
            urls.append(message["params"]["request"]["url"])
    assert urls and all(u.startswith(("file://", "data:", "about:")) for u in urls), urls


def test_every_figure_has_a_size(loaded):
    kind, driver, folder = loaded
    boxes = driver.execute_script(
        "return Array.from(document.querySelectorAll('figure > svg'))"
        ".map(s => { const r = s.getBoundingClientRect(); return [r.width, r.height]; });"
    )
    expected = (folder / "report.html").read_text(encoding="utf-8").count("<svg ")
    assert len(boxes) == expected > 0
    assert all(w > 100 and h > 50 for w, h in boxes), boxes
    # No <img> is used; if one ever is, it must have loaded.
    broken = driver.execute_script(
        "return Array.from(document.images).filter(i => !(i.complete && i.naturalWidth > 0)).length;"
    )
    assert broken == 0


def test_table3_has_sixteen_rows(loaded):
    kind, driver, _ = loaded
    rows = driver.execute_script("return document.querySelectorAll('#table3 table.table3 > tbody > tr').length;")
    # The user campaign has no Table 3 data, so no such section at all.
    assert rows == (16 if kind == "paper" else 0)


def test_hostile_name_shows_as_text(loaded):
    _, driver, _ = loaded
    with pytest.raises(NoAlertPresentException):
        driver.switch_to.alert.text  # noqa: B018 -- reading it is the check
    assert driver.execute_script("return document.querySelectorAll('script').length;") == 0
    # Collapsed sections (<details>) are not in innerText until opened.
    text = driver.execute_script(
        "document.querySelectorAll('details').forEach(d => { d.open = true; });"
        "return document.body.innerText;"
    )
    assert XSS in text


def test_full_page_screenshot(loaded, tmp_path_factory):
    kind, driver, _ = loaded
    width, height = driver.execute_script(
        "return [document.documentElement.scrollWidth, document.documentElement.scrollHeight];"
    )
    shot = driver.execute_cdp_cmd("Page.captureScreenshot", {
        "format": "png", "captureBeyondViewport": True,
        "clip": {"x": 0, "y": 0, "width": width, "height": height, "scale": 1},
    })
    png = base64.b64decode(shot["data"])
    path = Path(tmp_path_factory.mktemp("screenshots")) / f"report_{kind}.png"
    path.write_bytes(png)
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
