"""The reproduction report in a real browser (headless Chromium driven by Selenium), issue 13.

Checks that every image loads, there are no console errors, every ``fig-*`` section is present and the page
prints; keeps a screenshot (``test-artifacts/report-screenshot.png``, or ``$IDAPBC_TEST_ARTIFACTS``).
``.ci/run`` installs Debian's ``chromium`` and ``chromium-driver`` before the test suite.
"""

import base64
import os
import re
import shutil
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")
if CHROMIUM is None or DRIVER is None:
    pytest.skip("headless Chromium is not installed (Debian: apt-get install chromium chromium-driver; .ci/run does it)",
                allow_module_level=True)
webdriver = pytest.importorskip("selenium.webdriver", reason="the Selenium client is not installed (pip install '.[test]')")

from idapbc.reproduce import run_studies, select_studies, write_report  # noqa: E402

# a law with an observer; a cable robot (geometry, animation); a schematic; a benchmark; the printed law beside the
# corrected one (Theorem 4 on the ARAS cam: 3-D geometry, animation, overlays)
FIGURES = ["7.4", "7.7", "7.15", "7.16", "7.30"]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    results = run_studies(select_studies(FIGURES), out, progress=False)
    return write_report(results, out / "report.html")


@pytest.fixture(scope="module")
def browser():
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1200,1600"):
        opts.add_argument(arg)
    opts.binary_location = CHROMIUM
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(executable_path=DRIVER), options=opts)
    yield driver
    driver.quit()


def _open(browser, report):
    """Load the report and wait for its load event (get() may return while a large page still decodes its
    images: readyState "interactive")."""
    from selenium.webdriver.support.ui import WebDriverWait

    browser.get(report.as_uri())
    WebDriverWait(browser, 60).until(lambda d: d.execute_script("return document.readyState") == "complete")


def test_report_loads_every_image_without_console_errors(report, browser):
    _open(browser, report)
    html = report.read_text()
    embedded = len(re.findall(r'<img src="data:image/(png|gif);base64,', html))
    assert embedded >= 6
    images = browser.execute_script(
        "return Array.from(document.images).map(i => [i.complete, i.naturalWidth, i.naturalHeight, i.src.slice(0, 15)])")
    assert len(images) == embedded
    broken = [im for im in images if not (im[0] and im[1] > 0 and im[2] > 0)]
    assert not broken, f"images that did not load: {broken}"
    assert any(src.startswith("data:image/gif") for *_, src in images)  # the animation of the cable-robot study
    sections = browser.execute_script("return Array.from(document.querySelectorAll('section[id^=fig-]')).map(s => s.id)")
    assert sections == ["fig-" + f.replace(".", "-") for f in FIGURES]
    errors = [e for e in browser.get_log("browser") if e["level"] in ("SEVERE", "ERROR")]
    assert not errors, errors
    links = browser.execute_script("return Array.from(document.querySelectorAll('a[href^=\"#\"]')).map(a => a.getAttribute('href'))")
    ids = set(browser.execute_script("return Array.from(document.querySelectorAll('[id]')).map(e => e.id)"))
    assert {h[1:] for h in links} <= ids  # every in-page link lands
    shot = _artifacts() / "report-screenshot.png"
    assert browser.save_screenshot(str(shot)) and shot.stat().st_size > 10_000


def _artifacts():
    artifacts = Path(os.environ.get("IDAPBC_TEST_ARTIFACTS", Path(__file__).resolve().parents[1] / "test-artifacts"))
    artifacts.mkdir(parents=True, exist_ok=True)
    return artifacts


def test_a_reader_sees_animations_units_overlays_and_a_sticky_table_of_contents(report, browser):
    _open(browser, report)
    gifs = browser.execute_script("return Array.from(document.images).filter(i => i.src.startsWith('data:image/gif'))"
                                  ".map(i => [i.naturalWidth, i.getBoundingClientRect().width])")
    assert gifs and all(nat >= 640 and shown >= 640 for nat, shown in gifs), gifs  # legible: 640 px wide, not shrunk
    toc = browser.find_element("css selector", "nav.toc")
    assert toc.value_of_css_property("position") == "sticky"
    hrefs = [a.get_attribute("href").split("#")[1] for a in toc.find_elements("css selector", "a")]
    assert ["fig-" + f.replace(".", "-") for f in FIGURES] == [h for h in hrefs if h.startswith("fig-")]
    browser.execute_script("document.getElementById('fig-7-30').scrollIntoView()")
    top = browser.execute_script("return document.querySelector('nav.toc').getBoundingClientRect().top")
    assert abs(top) < 1  # still on screen at the top after scrolling to a section
    backs = browser.execute_script("return document.querySelectorAll('section a.top[href=\"#top\"]').length")
    assert backs == len(FIGURES)
    units = browser.execute_script("return Array.from(document.querySelectorAll('#fig-7-30 td .unit')).map(e => e.textContent)")
    assert "N" in units and "m" in units
    side = browser.execute_script("return document.querySelector('#fig-7-30 .side').innerText")
    assert "printed" in side and "differs" in side and "ju-optimal-stall" in side
    browser.execute_script("document.querySelector('#fig-7-30 .side').scrollIntoView()")
    shot = _artifacts() / "report-side-by-side.png"
    assert browser.save_screenshot(str(shot)) and shot.stat().st_size > 10_000


def test_report_prints(report, browser):
    _open(browser, report)
    pdf = base64.b64decode(browser.print_page())
    assert pdf.startswith(b"%PDF") and pdf.count(b"/Type /Page") >= 3
