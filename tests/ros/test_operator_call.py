"""The telepresence call in a real browser: headless Debian chromium with its fake camera
and a known tone as its microphone, against the real chain of test_operator_page.py
(rosbag, people_and_distance, navbot, the simulated Mega, operator_station) with the
robot's microphone fed from a WAV of another tone and its speaker written to a WAV.

The stop tests of test_operator_page.py run here again, during a call.
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import psutil
import pytest
from conftest import RosEnv, wait_for
from test_operator_page import (  # noqa: F401 - the stop tests, run again during a call
    TOKEN,
    Chain,
    _api_state,
    frame_pixels,
    test_a_frozen_page_stops_the_wheels_by_the_robot_side_timeout,
    test_closing_the_tab_while_driving_stops_the_wheels_within_half_a_second,
)

pytestmark = pytest.mark.ros

ROBOT_TONE_HZ = 440.0  # the robot's microphone file
PAGE_TONE_HZ = 880.0  # chromium's fake microphone
TONE_SECONDS = 10.0
MIN_TONE_SHARE = 0.5  # of a recording's energy, near the tone's frequency
LOUD_BYTE = 100  # WebAudio analyser byte (0..255) of a tone at half scale; silence is 0


@pytest.fixture(scope="module")
def media(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from operator_station.tones import write_tone

    tmp = tmp_path_factory.mktemp("call-media")
    return {
        "robot_mic": write_tone(tmp / "robot_mic.wav", ROBOT_TONE_HZ, TONE_SECONDS),
        "page_mic": write_tone(tmp / "page_mic.wav", PAGE_TONE_HZ, TONE_SECONDS),
        "speaker": tmp / "speaker.wav",
    }


@pytest.fixture(scope="module")
def chain(
    ros_master: RosEnv, tmp_path_factory: pytest.TempPathFactory, media: dict[str, Path]
) -> Iterator[Chain]:
    ros_master.tmp = tmp_path_factory.mktemp("operator-call")
    try:
        chain = Chain(
            ros_master, f"_audio_in:={media['robot_mic']}", f"_audio_out:={media['speaker']}"
        )
        # A call's encoding, chromium's decoding and the simulated board share two cores
        # here, and the board's braking is timed in wall time: on VM-E a frozen page's wheels
        # stopped 0.98-1.17 s after the freeze during a call, 0.56 s without one. A page
        # whose repeats stop and which the robot did not time out would never stop (3 s).
        chain.board_lag_s = 0.7
        yield chain
    finally:
        ros_master.stop_all()


BROWSER_NICE = 10


def _chromium(media: dict[str, Path]):  # noqa: ANN202 - a selenium webdriver
    """chromium with the fake media, niced: on a robot the operator's browser is on
    another machine, here it shares two cores with the simulated board, whose braking
    the stop tests time."""
    from operator_station.browser import fake_media_args, headless_chromium

    driver = headless_chromium(*fake_media_args(media["page_mic"]))
    _nice_browser(driver)
    return driver


def _nice_browser(driver) -> None:  # noqa: ANN001
    for proc in psutil.Process(driver.service.process.pid).children(recursive=True):
        try:
            proc.nice(BROWSER_NICE)
        except psutil.Error:
            pass  # a helper process that is already gone


@pytest.fixture(scope="module")
def browser(media: dict[str, Path]):  # noqa: ANN201
    driver = _chromium(media)
    try:
        yield driver
    finally:
        driver.quit()


def _in_call(driver) -> bool:  # noqa: ANN001
    return driver.execute_script("return window.operator.transport") == "webrtc"


@pytest.fixture
def page(chain: Chain, browser):  # noqa: ANN001, ANN201
    """The page, freshly loaded, in a call, with the e-stop released and mode follow."""
    browser.get("about:blank")
    browser.execute_cdp_cmd("Page.bringToFront", {})  # after the stop tests' tabs
    browser.get(chain.url)
    wait_for(lambda: _in_call(browser), 20)
    _nice_browser(browser)  # its renderer for this page is new
    browser.find_element("id", "resume").click()
    browser.find_element("id", "follow").click()
    wait_for(lambda: browser.execute_script("return window.operator.state.mode") == "follow")
    return browser


def _station_pid(chain: Chain) -> int:
    for name, proc in chain.ros.procs:
        if name == "operator_station":
            return proc.pid
    raise AssertionError("operator_station is not running")


def test_the_page_calls_by_webrtc_and_its_video_plays(chain: Chain, page) -> None:  # noqa: ANN001
    assert "WebRTC" in page.find_element("id", "transport").text
    assert page.find_element("id", "video").get_attribute("hidden")  # the JPEG <img>
    assert _api_state(chain)["call"]["peers"] == 1
    frames = page.execute_script("return window.operator.rtcFrames")
    wait_for(lambda: page.execute_script("return window.operator.rtcFrames") >= frames + 5, 10)
    first = frame_pixels(page, "rtcvideo")
    frames = page.execute_script("return window.operator.rtcFrames")
    wait_for(lambda: page.execute_script("return window.operator.rtcFrames") >= frames + 3, 10)
    second = frame_pixels(page, "rtcvideo")
    assert first.shape == second.shape and first.shape[0] > 100
    assert float(np.abs(first - second).mean()) > 0.5, "the shown frames do not change"
    assert first.std() > 10, "the video element shows a flat picture"
    # No JPEG stream runs beside the call (it showed the view until the call connected).
    jpeg_frames = page.execute_script("return window.operator.frames")
    time.sleep(1.0)
    assert page.execute_script("return window.operator.frames") == jpeg_frames


def test_the_robot_hears_the_page_while_talk_is_held(
    chain: Chain,
    page,  # noqa: ANN001
    media: dict[str, Path],
) -> None:
    from operator_station.tones import loud_part, read_wav, tone_share
    from selenium.webdriver.common.action_chains import ActionChains

    time.sleep(1.0)  # microphone closed: the robot hears silence
    ActionChains(page).click_and_hold(page.find_element("id", "talk")).perform()
    time.sleep(3.0)
    ActionChains(page).release().perform()
    page.get("about:blank")  # hangs up: the robot closes its recording
    wait_for(lambda: _api_state(chain)["call"]["peers"] == 0, 10)
    samples, rate_hz = read_wav(media["speaker"])
    loud, first_loud = loud_part(samples, rate_hz)
    assert loud.size >= 1.5 * rate_hz, (
        f"{loud.size / rate_hz:.1f} s of sound in {samples.size / rate_hz:.1f} s recorded"
    )
    share = tone_share(loud, rate_hz, PAGE_TONE_HZ)
    assert share >= MIN_TONE_SHARE, f"{share:.2f} of the sound near {PAGE_TONE_HZ:g} Hz"
    # Before the button was held the microphone was closed: silence came first.
    assert first_loud >= rate_hz // 4 and float(np.abs(samples[:first_loud]).max()) < 0.05, (
        f"sound {first_loud / rate_hz:.2f} s into the recording, before the button was held"
    )


def _robot_sound(page) -> tuple[float, int]:  # noqa: ANN001
    """(the loudest frequency Hz, its level 0..255) that the page's analyser sees now."""
    from remote_page import SOUND_JS

    return tuple(page.execute_script(SOUND_JS))


def test_the_page_hears_the_robot_and_mute_silences_it(page) -> None:  # noqa: ANN001
    freq_hz, level = wait_for(lambda: (s := _robot_sound(page))[1] >= LOUD_BYTE and s, 10)
    assert abs(freq_hz - ROBOT_TONE_HZ) <= 15, f"the page hears {freq_hz:.0f} Hz"
    page.find_element("id", "mute").click()
    wait_for(lambda: _robot_sound(page)[1] == 0, 5)
    time.sleep(0.5)
    assert _robot_sound(page)[1] == 0
    page.find_element("id", "mute").click()
    wait_for(lambda: _robot_sound(page)[1] >= LOUD_BYTE, 5)


async def _offer_without_token(port: int) -> int:
    from tornado.httpclient import HTTPClientError, HTTPRequest
    from tornado.websocket import websocket_connect

    url = f"ws://127.0.0.1:{port}/ws/control"
    origin = f"http://127.0.0.1:{port}"
    try:
        await websocket_connect(
            HTTPRequest(url, headers={"Origin": origin}), subprotocols=["operator"]
        )
    except HTTPClientError as exc:
        return exc.code
    return 101


def test_without_the_token_no_call_is_set_up(chain: Chain, browser) -> None:  # noqa: ANN001
    browser.get("about:blank")
    wait_for(lambda: _api_state(chain)["call"]["peers"] == 0, 10)
    browser.get(f"http://127.0.0.1:{chain.port}/#token=wrong-token-0123456789")
    time.sleep(3.0)
    assert browser.execute_script("return window.operator.pc") is None
    assert browser.execute_script("return window.operator.transport") == "none"
    assert _api_state(chain)["call"]["peers"] == 0
    assert asyncio.run(_offer_without_token(chain.port)) == 401


def _held(station: psutil.Process) -> tuple[int, set[str], int]:
    """(threads, open files, UDP sockets) of the station process."""
    files = {f.path for f in station.open_files()}
    udp = [c for c in station.net_connections("udp")]
    return station.num_threads(), files, len(udp)


def test_a_page_that_vanishes_mid_call_leaves_nothing_open(
    chain: Chain,
    browser,  # noqa: ANN001
    media: dict[str, Path],
) -> None:
    station = psutil.Process(_station_pid(chain))
    # One call first: what the first call in a process starts once (the codecs' shared
    # threads) is no leak.
    browser.execute_cdp_cmd("Page.bringToFront", {})
    browser.get("about:blank")  # a new token in the fragment alone would not reload the page
    browser.get(chain.url)
    wait_for(lambda: _in_call(browser), 20)
    browser.get("about:blank")
    wait_for(lambda: _api_state(chain)["call"]["peers"] == 0, 10)
    time.sleep(1.0)
    threads0, files0, udp0 = _held(station)
    other = _chromium(media)
    try:
        other.get(chain.url)
        wait_for(lambda: _in_call(other), 20)
        mic, speaker = str(media["robot_mic"]), str(media["speaker"])
        wait_for(lambda: {mic, speaker} <= _held(station)[1], 10)
        threads, _, udp = _held(station)
        assert udp > udp0 and threads > threads0
        # The browser dies at once: no hangup, no pagehide; its sockets close.
        for proc in psutil.Process(other.service.process.pid).children(recursive=True):
            os.kill(proc.pid, signal.SIGKILL)
        wait_for(lambda: _api_state(chain)["call"]["peers"] == 0, 15)
        wait_for(lambda: _held(station)[1] <= files0, 10)
        wait_for(lambda: _held(station)[2] <= udp0, 10)
        wait_for(lambda: _held(station)[0] <= threads0, 10)
    finally:
        try:
            other.quit()
        except Exception:  # noqa: BLE001 - its browser was killed on purpose
            pass


async def _flood(port: int, offers: int) -> list[dict]:
    from tornado.httpclient import HTTPRequest
    from tornado.websocket import websocket_connect

    conn = await websocket_connect(
        HTTPRequest(
            f"ws://127.0.0.1:{port}/ws/control",
            headers={"Origin": f"http://127.0.0.1:{port}"},
        ),
        subprotocols=["operator", "token." + TOKEN],
    )
    for _ in range(offers):
        conn.write_message(json.dumps({"type": "call", "sdp": "v=0 not an offer"}))
    replies: list[dict] = []
    deadline = time.monotonic() + 10.0
    while len(replies) < offers and time.monotonic() < deadline:
        msg = json.loads(await conn.read_message())
        if msg["type"] == "call_error":
            replies.append(msg)
    conn.close()
    return replies


def test_a_flood_of_offers_is_refused_and_changes_nothing(chain: Chain) -> None:
    before = _api_state(chain)
    replies = asyncio.run(_flood(chain.port, 50))
    assert len(replies) == 50, replies[-3:]
    after = _api_state(chain)
    assert after["call"]["peers"] == 0
    assert (after["mode"], after["estop"]) == (before["mode"], before["estop"])
