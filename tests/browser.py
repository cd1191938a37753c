"""Headless Chromium for the browser tests (the report's and the animations'): Debian's ``chromium``
and ``chromium-driver`` (``.ci/run`` installs them); a test skips where they are missing, and fails
instead under ``WORKBENCH_REQUIRE_BROWSER=1`` (CI)."""
from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import pytest

#: Chromium switches every browser test uses: headless, no network of its own, a fixed scale.
BASE_ARGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             "--disable-dev-shm-usage", "--force-device-scale-factor=1")


def chromium_driver(width, height, *, args=(), logs=("browser",), offline=False):
    """A Selenium driver of headless Chromium at ``width`` x ``height`` with extra ``args``, the log
    types ``logs`` recorded; ``offline``: the network emulated off (Chrome DevTools)."""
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
    for a in (*BASE_ARGS, f"--window-size={width},{height}", *args, f"--user-data-dir={tempfile.mkdtemp()}"):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {k: "ALL" for k in logs})
    d = webdriver.Chrome(service=Service(driver_path), options=opts)
    if offline:
        d.execute_cdp_cmd("Network.enable", {})
        d.execute_cdp_cmd("Network.emulateNetworkConditions",
                          {"offline": True, "latency": 0, "downloadThroughput": -1, "uploadThroughput": -1})
    return d
