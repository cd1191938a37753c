"""`workbench report --quick` rendered in headless Chromium (issue 6, item 4).

The page is loaded from disk with the network closed to it, the browser console
must stay free of errors, every section and every figure must be displayed with
a non-zero size (figures decoded: naturalWidth > 0), and the screenshot of the
rendered page must not be blank. Needs Debian's chromium and chromium-driver:
where they are missing the browser tests are skipped with that reason, unless
WORKBENCH_REQUIRE_BROWSER=1 (set by .ci/run, which installs them) makes them fail.
"""
import io
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SECTIONS = ["model", "audit", "stability", "codegen", "simulations", "synchronization", "performance"]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("rep") / "khan2015"
    env = dict(os.environ, MPLBACKEND="Agg")
    p = subprocess.run([sys.executable, "-m", "workbench.cli", "report", "--quick", "--out", str(out)],
                       capture_output=True, text=True, env=env, timeout=900)
    assert p.returncode == 0, p.stderr[-3000:]
    return out


def test_report_files_are_self_contained(report):
    html = (report / "index.html").read_text()
    assert (report / "README.md").stat().st_size > 0
    # offline: no external links, scripts or fonts
    assert not re.search(r"""(src|href)\s*=\s*["'](https?:)?//""", html), "external resource in index.html"
    assert "<script" not in html.lower()
    assert "<math" in html  # MathML
    for sid in SECTIONS:
        assert f'<section id="{sid}">' in html, sid
    data = list((report / "data").glob("*.json"))
    assert data, "no data files"
    for f in data:
        json.loads(f.read_text())


def _driver():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    chromium = shutil.which("chromium") or "/usr/bin/chromium"
    driver_path = shutil.which("chromedriver") or "/usr/bin/chromedriver"
    if not (Path(chromium).exists() and Path(driver_path).exists()):
        why = "headless Chromium test needs Debian's chromium and chromium-driver (apt-get install chromium chromium-driver; see .ci/run)"
        if os.environ.get("WORKBENCH_REQUIRE_BROWSER") == "1":
            pytest.fail(why + " and WORKBENCH_REQUIRE_BROWSER=1")
        pytest.skip(why)
    opts = webdriver.ChromeOptions()
    opts.binary_location = chromium
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
              "--disable-background-networking", "--disable-component-update", "--disable-sync",
              "--disable-dev-shm-usage", "--window-size=1280,2000", f"--user-data-dir={tempfile.mkdtemp()}"):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(driver_path), options=opts)


def test_report_renders_in_headless_chromium(report, tmp_path):
    from PIL import Image
    from selenium.webdriver.common.by import By

    d = _driver()
    try:
        d.get((report / "index.html").as_uri())
        d.execute_script("return document.readyState")
        errors = [e for e in d.get_log("browser") if e.get("level") in ("SEVERE", "ERROR")]
        assert not errors, errors
        for sid in SECTIONS:
            el = d.find_element(By.ID, sid)
            assert el.is_displayed() and el.size["height"] > 0, sid
        imgs = d.find_elements(By.CSS_SELECTOR, "figure img")
        assert imgs, "no figures"
        for img in imgs:
            d.execute_script("arguments[0].scrollIntoView()", img)
            w = d.execute_script("return arguments[0].complete && arguments[0].naturalWidth", img)
            assert w and w > 0, img.get_attribute("alt")
            assert img.size["width"] > 0 and img.size["height"] > 0
        d.execute_script("window.scrollTo(0, 0)")
        png = d.get_screenshot_as_png()
        (tmp_path / "report.png").write_bytes(png)
        im = Image.open(io.BytesIO(png)).convert("L")
        lo, hi = im.getextrema()
        assert hi - lo > 100, "screenshot looks blank"
        hist = im.histogram()
        assert max(hist) < 0.995 * sum(hist), "screenshot is almost one colour"
    finally:
        d.quit()


def test_tables_are_reproducible():
    """The same inputs give the same tables: two builds of the same sections agree row by row."""
    from workbench import report_sections as rs
    from workbench.report import Table

    for build in (rs.model_section, rs.stability_section, rs.codegen_section):
        a, b = build(quick=True), build(quick=True)
        ta = [x for x in a.blocks if isinstance(x, Table)]
        tb = [x for x in b.blocks if isinstance(x, Table)]
        assert ta and [t.name for t in ta] == [t.name for t in tb], build.__name__
        for x, y in zip(ta, tb):
            assert x.rows == y.rows, (build.__name__, x.name)
            assert x.source and x.caption, x.name  # every table names the command that produced it
