"""A headless Debian chromium driven by selenium, for the page's tests and benchmark.

Not used by the node. Debian's ``chromium`` and ``chromium-driver`` (scripts/apt-packages.txt);
``--no-sandbox`` because the tests run as root, where chromium's sandbox refuses to start.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from selenium import webdriver
from selenium.webdriver.chrome.service import Service

CHROMEDRIVER = "/usr/bin/chromedriver"
CHROMIUM = "/usr/bin/chromium"
WINDOW = "1280,860"


class BrowserError(RuntimeError):
    """chromium or chromedriver is missing."""


def fake_media_args(tone_wav: Path) -> list[str]:
    """chromium's test camera, and ``tone_wav`` as its microphone, granted without asking;
    sound may start without a click on the page."""
    return [
        "--use-fake-device-for-media-stream",
        "--use-fake-ui-for-media-stream",
        f"--use-file-for-fake-audio-capture={tone_wav}",
        "--autoplay-policy=no-user-gesture-required",
    ]


def headless_chromium(*extra_args: str) -> webdriver.Chrome:
    """A new headless chromium session (the caller quits it); ``extra_args``: more flags."""
    if not (shutil.which(CHROMIUM) and shutil.which(CHROMEDRIVER)):
        raise BrowserError(f"{CHROMIUM} / {CHROMEDRIVER} missing: run make setup")
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in (
        "--headless=new",
        "--no-sandbox",
        "--disable-dev-shm-usage",
        "--disable-gpu",
        f"--window-size={WINDOW}",
        # Tabs in the background must keep their timers running at full rate.
        "--disable-background-timer-throttling",
        "--disable-renderer-backgrounding",
        *extra_args,
    ):
        options.add_argument(arg)
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)


def page_url(port: int, token: str, host: str = "127.0.0.1") -> str:
    return f"http://{host}:{port}/#token={token}"
