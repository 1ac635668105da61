"""The report as a browser sees it: headless Chromium through Selenium, 1280 px wide.

Needs the Debian packages ``chromium`` and ``chromium-driver`` and the
Python package ``selenium``; skipped when any of them is missing.  The
driver path is given explicitly, so Selenium Manager never tries to
download a browser or driver.

One synthetic folder per report kind (paper, user sweep, stress, tune, an AVR sweep in p.u.):
the headline's numbers must equal the CSV's, nothing may need sideways scrolling, no two
rendered texts of a figure may overlap, and every axis carries a unit.

Screenshots (the whole page, its top and Table 3) are test artefacts: they are
written under pytest's temporary directory (``<basetemp>/screenshots*/``), or
into the folder named by the environment variable ``WC_REPORT_ARTEFACTS`` when
it is set (CI uploads that folder).
"""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
from pathlib import Path

import pytest
import pandas as pd
from conftest_report import (XSS, write_avr_campaign, write_paper_campaign, write_stress_campaign,
                             write_tune_campaign, write_user_campaign)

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
          "--disable-sync", "--disable-extensions", "--window-size=1280,2000", "--hide-scrollbars")

#: Window width [px] at which nothing may need sideways scrolling (the issue's referee laptop).
WIDTH = 1280
_WRITERS = {"paper": write_paper_campaign, "user": write_user_campaign, "stress": write_stress_campaign,
            "tune": write_tune_campaign, "avr": write_avr_campaign}
#: Kinds whose synthetic folder holds nothing to plot (the AVR sweep has worst cases but no traces).
_NO_FIGURES = {"avr"}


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


@pytest.fixture(scope="module", params=list(_WRITERS))
def loaded(request, browser, tmp_path_factory):
    """Open one report; yield the driver and the folder, logs fresh for this page."""
    folder = _WRITERS[request.param](tmp_path_factory.mktemp(request.param))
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
    assert len(boxes) == expected and (expected > 0) == (kind not in _NO_FIGURES)
    assert all(w > 100 and h > 50 for w, h in boxes), boxes
    # No <img> is used; if one ever is, it must have loaded.
    broken = driver.execute_script(
        "return Array.from(document.images).filter(i => !(i.complete && i.naturalWidth > 0)).length;"
    )
    assert broken == 0


def test_table3_has_sixteen_rows(loaded):
    kind, driver, _ = loaded
    rows = driver.execute_script("return document.querySelectorAll('#table3 table.table3 > tbody > tr').length;")
    # The user and stress campaigns have no Table 3 data, so no such section at all.
    assert rows == (16 if kind == "paper" else 0)


def test_headline_is_at_the_top_and_holds_numbers(loaded):
    kind, driver, _ = loaded
    top, text = driver.execute_script(
        "const h = document.getElementById('headline');"
        "return h ? [h.getBoundingClientRect().top + window.scrollY, h.innerText] : [null, ''];"
    )
    assert top is not None and top < 300  # right under the title, before the contents
    expected = {
        # Synthetic data (conftest_report): DOBC test16 step 0.135 Hz, box 3× that.
        "paper": ["0.405 Hz", "×3", "0.135 Hz", "0.1 s periods from 1 s to 20 s"],
        "user": ["Hz"],
        # 16 grid points × 2 loops; 20 unstable; 4 DOBC rows within the 0.5 Hz limit.
        "stress": ["32 rows = 16 scenarios × 2 controllers", "20 rows have an unstable loop",
                   "DOBC: 4 of 16 rows pass"],
        "tune": ["Optimum:", "Search box:", "stopped at the iteration limit"],
        "avr": ["p.u."],
    }[kind]
    for snippet in expected:
        assert snippet in text
    assert re.search(r"\d", text)


def test_nothing_needs_sideways_scrolling(loaded):
    _, driver, _ = loaded
    driver.set_window_size(WIDTH, 2000)
    wide = driver.execute_script(
        "const out = [];"
        "const page = document.documentElement;"
        "if (page.scrollWidth > page.clientWidth + 1) out.push(['page', page.scrollWidth, page.clientWidth]);"
        "document.querySelectorAll('.table-wrap, figure, section, pre').forEach(e => {"
        "  if (e.scrollWidth > e.clientWidth + 1) out.push([e.className || e.tagName, e.scrollWidth, e.clientWidth]);"
        "});"
        "return out;"
    )
    assert wide == []


def test_every_figure_has_axis_labels_with_units(loaded):
    kind, driver, _ = loaded
    labels = driver.execute_script(
        "return Array.from(document.querySelectorAll('figure > svg')).map(svg =>"
        "  Array.from(svg.querySelectorAll('g[id*=\"-xlabel-\"], g[id*=\"-ylabel-\"]'))"
        "    .map(g => g.textContent.trim()));"
    )
    assert bool(labels) == (kind not in _NO_FIGURES)
    for figure_labels in labels:
        assert figure_labels, "a figure without axis labels"
        # Value axes carry a unit in brackets; the categorical "Table 3 test" axis needs none.
        assert all(re.search(r"\[[^\]]+\]", t) or "Table 3 test" in t for t in figure_labels), figure_labels
        assert any(re.search(r"\[[^\]]+\]", t) for t in figure_labels), figure_labels


def _headline_text(driver) -> str:
    return driver.execute_script("return document.getElementById('headline').innerText;")


def _g4(value: float) -> str:
    """A number as the report prints it: 4 significant digits (reports.robustness.fmt)."""
    return f"{value:.4g}"


def _stress_counts(results: pd.DataFrame, limit: float) -> list[list[str]]:
    """Per loop, from results.csv alone: rows, pass, fail, unstable, worst |Δf| [Hz]."""
    out = []
    for controller in dict.fromkeys(results["controller"]):
        mine = results[results["controller"] == controller]
        stable = mine[mine["stable"].astype(bool)]
        out.append([controller, str(len(mine)), str(int((stable["df_max"] <= limit).sum())),
                    str(int((stable["df_max"] > limit).sum())), str(int((~mine["stable"].astype(bool)).sum())),
                    _g4(stable["df_max"].max())])
    return out


def test_headline_numbers_equal_the_csv(loaded):
    """Every number the first screen states is read back from the file the campaign wrote."""
    kind, driver, folder = loaded
    text = _headline_text(driver)
    if kind == "paper":
        wc = pd.read_csv(folder / "worstcase.csv")
        for controller in ("DOBC", "Integral"):
            box = wc[(wc["controller"] == controller) & (wc["set"] == "box")].sort_values("peak_hz").iloc[-1]
            step = wc[(wc["controller"] == controller) & (wc["set"] == "step") & (wc["test"] == box["test"])]
            assert (f"{controller}: worst peak |Δf| {_g4(box['peak_hz'])} Hz inside the paper's own box set of "
                    f"{box['test']}, ×{box['peak_hz'] / step['peak_hz'].iloc[0]:.3g} the "
                    f"{_g4(step['peak_hz'].iloc[0])} Hz") in text
            assert f"within 1 % of its value over 40 s ({_g4(box['peak_long_hz'])} Hz)" in text
    elif kind == "stress":
        results = pd.read_csv(folder / "results.csv")
        cells = driver.execute_script(
            "return Array.from(document.querySelectorAll('#headline table.headline tbody tr'))"
            ".map(r => Array.from(r.cells).map(c => c.innerText.trim()));")
        assert [row[:6] for row in cells] == _stress_counts(results, 0.5)
    elif kind == "tune":
        points = pd.read_csv(folder / "tune.csv")
        best = points[points["best"]].iloc[0]
        assert f"K_i = {_g4(best['controllers.Integral.K_i'])} p.u./(Hz·s), λ = {_g4(best['controllers.DOBC.q_lambda'])} s" in text
        assert f"{_g4(best['worst'])} Hz" in text and f"margin to the 0.5 Hz limit {_g4(0.5 - best['worst'])} Hz" in text
        assert "K_i ∈ [0.02, 0.5] p.u./(Hz·s), λ ∈ [0.003, 0.05] s" in text
        assert "the lower bound of K_i and the lower bound of λ (a corner of the box)" in text
        assert "Maximum number of iterations" not in driver.execute_script("return document.body.innerText;")
    else:
        results = pd.read_csv(folder / "results.csv")
        column, unit = ("peak", "p.u.") if kind == "avr" else ("df_max", "Hz")
        for controller in dict.fromkeys(results["controller"]):
            mine = results[(results["controller"] == controller) & results["stable"].astype(bool)]
            assert f"{controller}: largest " in text and f"{_g4(mine[column].max())} {unit}" in text


#: Rendered text boxes of one figure that overlap by more than this many px in both directions.
OVERLAP_PX = 1

_OVERLAPS = """
const out = [];
document.querySelectorAll('figure > svg').forEach((svg, k) => {
  const boxes = Array.from(svg.querySelectorAll('text')).filter(t => t.textContent.trim())
    .map(t => [t.textContent.trim(), t.getBoundingClientRect()]).filter(([_, r]) => r.width > 0 && r.height > 0);
  for (let i = 0; i < boxes.length; i++) for (let j = i + 1; j < boxes.length; j++) {
    const a = boxes[i][1], b = boxes[j][1];
    const dx = Math.min(a.right, b.right) - Math.max(a.left, b.left);
    const dy = Math.min(a.bottom, b.bottom) - Math.max(a.top, b.top);
    if (dx > arguments[0] && dy > arguments[0]) out.push([k, boxes[i][0], boxes[j][0], dx, dy]);
  }
});
return out;
"""


def test_no_text_overlaps_in_any_figure(loaded):
    """Tick labels, titles and legends of every figure stand apart (rendered boxes, 1280 px)."""
    kind, driver, _ = loaded
    driver.set_window_size(WIDTH, 2000)
    count = driver.execute_script("return document.querySelectorAll('figure > svg text').length;")
    assert (count > 0) == (kind not in _NO_FIGURES)
    assert driver.execute_script(_OVERLAPS, OVERLAP_PX) == []


def test_no_nan_label(loaded):
    _, driver, _ = loaded
    text = driver.execute_script(
        "document.querySelectorAll('details').forEach(d => { d.open = true; });"
        "return document.body.innerText + ' ' + Array.from(document.querySelectorAll('svg text'))"
        ".map(t => t.textContent).join(' ');"
    )
    assert not re.search(r"\bnan\b", text, re.I)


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


def _artefacts(tmp_path_factory) -> Path:
    folder = os.environ.get("WC_REPORT_ARTEFACTS")
    if folder:
        path = Path(folder)
        path.mkdir(parents=True, exist_ok=True)
        return path
    return Path(tmp_path_factory.mktemp("screenshots"))


def _capture(driver, clip: dict) -> bytes:
    shot = driver.execute_cdp_cmd("Page.captureScreenshot", {
        "format": "png", "captureBeyondViewport": True, "clip": {**clip, "scale": 1},
    })
    return base64.b64decode(shot["data"])


def test_screenshots_are_saved(loaded, tmp_path_factory):
    kind, driver, _ = loaded
    width, height = driver.execute_script(
        "return [document.documentElement.scrollWidth, document.documentElement.scrollHeight];"
    )
    shots = {"full": {"x": 0, "y": 0, "width": width, "height": height},
             "top": {"x": 0, "y": 0, "width": width, "height": min(900, height)}}
    box = driver.execute_script(
        "const t = document.getElementById('table3');"
        "if (!t) return null; const r = t.getBoundingClientRect();"
        "return [r.left + window.scrollX, r.top + window.scrollY, r.width, r.height];"
    )
    if box is not None:
        shots["table3"] = {"x": box[0], "y": box[1], "width": box[2], "height": min(box[3], 4000)}
    assert (box is not None) == (kind == "paper")
    folder = _artefacts(tmp_path_factory)
    for name, clip in shots.items():
        png = _capture(driver, clip)
        (folder / f"report_{kind}_{name}.png").write_bytes(png)
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5_000, name
