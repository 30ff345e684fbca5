"""The operator page in a real browser (headless Debian chromium, selenium) against a real
chain: ``rosbag play -l`` of a two-person bag, people_and_distance, navbot, the simulated
Mega and operator_station, all rosrun'd. The wheels are judged by mega_sim's true state.

Here the station runs with ``_webrtc:=false``: the page shows the JPEG WebSocket, the
fallback. test_operator_call.py runs the same stop tests again during a WebRTC call.
"""

from __future__ import annotations

import asyncio
import json
import math
import time
import urllib.error
import urllib.request
from collections import deque
from collections.abc import Iterator

import cv2
import numpy as np
import pytest
from conftest import ROOT, RosEnv, free_port, wait_for
from rostools import MegaSim, Recorder

pytestmark = pytest.mark.ros

BAG = ROOT / "bags" / "distractor_middle.bag"
CLICK_ATTEMPTS = 3
TOKEN = "test-token-0123456789abcdef"
MOVING_MPS = 0.03  # a wheel faster than this turns; slower is stopped
STOP_WITHIN_S = 0.5  # the bound for a page that goes away while driving


class Chain:
    def __init__(self, ros: RosEnv, *operator_args: str) -> None:
        self.ros = ros
        link = ros.tmp / "ttyMEGA"
        self.sim = MegaSim(ros, "mega_sim", link)
        ros.rosrun("navbot", "navbot", "navbot", f"_port:={link}")
        # One inference thread: the other core is the simulated board's and chromium's
        # (a real board has its own CPU; at 2 threads the simulated one ran at 0.5-0.8x
        # real time here on a slow VM, and its wheels braked that much slower).
        ros.rosrun("people_and_distance", "person_following", "people_and_distance", "_threads:=1")
        self.port = free_port()
        ros.rosrun(
            "operator_station",
            "operator_station",
            "operator_station",
            f"_port:={self.port}",
            f"_token:={TOKEN}",
            *operator_args,
        )
        wait_for(lambda: (s := self.sim.latest()) and s["rx_bytes"] > 0, 20)
        wait_for(lambda: "serving on" in ros.log("operator_station"), 20)
        ros.spawn("rosbag", ["rosbag", "play", "--quiet", "-l", str(BAG)])
        self.url = f"http://127.0.0.1:{self.port}/#token={TOKEN}"
        # Added to the frozen page's bound (s): what the chain's own load adds to the
        # simulated board's braking in wall time (a call: test_operator_call.py).
        self.board_lag_s = 0.0

    def wheels(self) -> tuple[float, float]:
        s = self.sim.latest()
        return float(s["left"]["speed_mps"]), float(s["right"]["speed_mps"])

    def stopped(self) -> bool:
        return all(abs(v) < MOVING_MPS for v in self.wheels())


@pytest.fixture(scope="module")
def chain(ros_master: RosEnv, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Chain]:
    ros_master.tmp = tmp_path_factory.mktemp("operator")
    try:
        yield Chain(ros_master, "_webrtc:=false")
    finally:
        ros_master.stop_all()


@pytest.fixture(scope="module")
def browser():  # noqa: ANN201 - a selenium webdriver
    from operator_station.browser import headless_chromium

    driver = headless_chromium()
    try:
        yield driver
    finally:
        driver.quit()


@pytest.fixture
def page(chain: Chain, browser):  # noqa: ANN001, ANN201
    """The page, freshly loaded, connected, with the e-stop released and mode follow."""
    browser.get("about:blank")
    browser.get(chain.url)
    state = wait_for(lambda: browser.execute_script("return window.operator.state"), 20)
    assert state["type"] == "state"
    wait_for(lambda: browser.execute_script("return window.operator.transport") == "jpeg")
    browser.find_element("id", "resume").click()
    browser.find_element("id", "follow").click()
    wait_for(lambda: browser.execute_script("return window.operator.state.mode") == "follow")
    return browser


def frame_pixels(driver, element_id: str = "video") -> np.ndarray:  # noqa: ANN001
    png = driver.find_element("id", element_id).screenshot_as_png
    return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR).astype(np.int16)


def test_video_frames_arrive_and_change(page) -> None:  # noqa: ANN001
    wait_for(lambda: page.execute_script("return window.operator.frames") >= 5, 20)
    first = frame_pixels(page)
    seq = page.execute_script("return window.operator.lastSeq")
    wait_for(lambda: page.execute_script("return window.operator.lastSeq") >= seq + 3, 10)
    second = frame_pixels(page)
    assert first.shape == second.shape and first.shape[0] > 100
    assert float(np.abs(first - second).mean()) > 0.5, "the shown frames do not change"
    assert first.std() > 10, "the video element shows a flat picture"


def _standing_person(not_id: int) -> dict:
    """A tracked person other than ``not_id`` who has stood still for 0.4 s (~people), so
    a click on where they are now still finds them when it reaches the station."""
    import rospy
    from person_following.msg import People

    got: deque[tuple[float, dict[int, list]]] = deque(maxlen=100)

    def on_people(m: People) -> None:
        boxes = {p.track_id: list(p.box_tlwh) for p in m.people if p.track_id >= 0}
        got.append((time.monotonic(), boxes))

    def standing() -> dict | None:
        if not got:
            return None
        now_s, latest = got[-1]
        for track_id, box in latest.items():
            if track_id == not_id:
                continue
            earlier = [b[track_id] for t, b in got if now_s - t >= 0.4 and track_id in b]
            if earlier and all(abs(e - v) <= 8 for e, v in zip(earlier[-1], box, strict=True)):
                return {"track_id": track_id, "box": box}
        return None

    sub = rospy.Subscriber("/people_and_distance/people", People, on_people)
    try:
        return wait_for(standing, 30)
    finally:
        sub.unregister()


def test_clicking_a_person_makes_that_track_the_target(chain: Chain, page) -> None:  # noqa: ANN001
    from person_following.msg import TargetState
    from selenium.webdriver.common.action_chains import ActionChains

    states = Recorder("/people_and_distance/target_state", TargetState)
    try:
        wait_for(lambda: states.since(0), 10)
        current = states.since(0)[-1].target_id
        img = page.find_element("id", "video")
        natural_w, shown_w = page.execute_script(
            "const i = arguments[0]; return [i.naturalWidth, i.clientWidth];", img
        )
        scale = shown_w / natural_w
        # The replayed people walk on between the frame the click aims at and the one the
        # station looks it up in, so a click may find nobody (404). Up to three clicks, each
        # on someone standing still now; one of them must make that track the target.
        for _ in range(CLICK_ATTEMPTS):
            # The one not followed now, so the click has to change something.
            person = _standing_person(current)
            left, top, width, height = person["box"]
            cx, cy = (left + width / 2) * scale, (top + height / 2) * scale
            rect = img.rect
            ActionChains(page).move_to_element_with_offset(
                img, int(cx - rect["width"] / 2), int(cy - rect["height"] / 2)
            ).click().perform()
            t0 = time.monotonic()
            try:
                wait_for(
                    lambda tid=person["track_id"], t0=t0: any(
                        m.target_id == tid for m in states.since(t0)
                    ),
                    5,
                )
                break
            except AssertionError:
                continue
        else:
            raise AssertionError(f"{CLICK_ATTEMPTS} clicks on a standing person selected nobody")
        wait_for(
            lambda: (
                page.execute_script("return window.operator.state.target.id") == person["track_id"]
            ),
            5,
        )
    finally:
        states.close()


def _hold(page, key: str) -> None:  # noqa: ANN001
    from selenium.webdriver.common.action_chains import ActionChains

    ActionChains(page).key_down(key).perform()


def _lift(page, key: str) -> None:  # noqa: ANN001
    from selenium.webdriver.common.action_chains import ActionChains

    ActionChains(page).key_up(key).perform()


def test_holding_an_arrow_key_turns_the_wheels_and_releasing_stops_them(
    chain: Chain,
    page,  # noqa: ANN001
) -> None:
    from geometry_msgs.msg import Twist
    from selenium.webdriver.common.keys import Keys

    cmds = Recorder("/cmd_vel", Twist)
    _hold(page, Keys.ARROW_LEFT)
    try:
        # Turning left on the spot: left wheel back, right wheel forward.
        wait_for(lambda: (w := chain.wheels())[0] < -MOVING_MPS and w[1] > MOVING_MPS, 5)
        # And it keeps turning while the key is held (after the PID settled from whatever
        # the follower was doing: a step from following speed can overshoot once).
        t0 = time.monotonic() + 0.5
        time.sleep(1.5)
        window = [s for _, s in chain.sim.status_between(t0, time.monotonic())]
        turning = [
            s
            for s in window
            if s["left"]["speed_mps"] < -MOVING_MPS and s["right"]["speed_mps"] > MOVING_MPS
        ]
        assert len(window) >= 10 and len(turning) >= 0.9 * len(window), (
            window[-3:],
            [(round(m.linear.x, 3), round(m.angular.z, 3)) for m in cmds.since(t0)][-10:],
        )
        assert page.execute_script("return window.operator.state.mode") == "manual"
    finally:
        _lift(page, Keys.ARROW_LEFT)
    wait_for(chain.stopped, 2)
    _hold(page, Keys.ARROW_UP)
    try:
        wait_for(lambda: all(v > MOVING_MPS for v in chain.wheels()), 5)
    finally:
        _lift(page, Keys.ARROW_UP)
    wait_for(chain.stopped, 2)
    # Manual mode, keys up: the follower does not take the wheels back on its own.
    t_end = time.monotonic() + 1.5
    while time.monotonic() < t_end:
        assert chain.stopped(), chain.wheels()
        time.sleep(0.05)


def test_emergency_stop_holds_while_the_follower_wants_to_move(chain: Chain, page) -> None:  # noqa: ANN001
    from geometry_msgs.msg import TwistStamped
    from selenium.webdriver.common.keys import Keys

    wanted = Recorder("/people_and_distance/cmd_stamped", TwistStamped)
    try:
        # Following: the bag's target makes the follower drive the wheels.
        wait_for(lambda: not chain.stopped(), 20)
        page.find_element("tag name", "body").send_keys(Keys.SPACE)
        t0 = time.monotonic()
        wait_for(lambda: page.execute_script("return window.operator.state.estop"), 5)
        wait_for(chain.stopped, 2)
        t_hold = time.monotonic()
        while time.monotonic() < t_hold + 3.0:
            assert chain.stopped(), chain.wheels()
            time.sleep(0.05)
        want = wanted.since(t0)
        moving = [m for m in want if abs(m.twist.linear.x) + abs(m.twist.angular.z) > 0]
        # It asked to move during the hold (how often depends on where in the looped bag the
        # hold falls and on the node's frame rate: 3 of 11 frames at 2 frames/s on VM-E).
        assert len(want) >= 5 and len(moving) >= 2, "the follower did not want to move"
        # Keys are refused while stopped, and do not move the wheels.
        _hold(page, Keys.ARROW_UP)
        time.sleep(0.8)
        _lift(page, Keys.ARROW_UP)
        assert chain.stopped(), chain.wheels()
        assert page.execute_script("return window.operator.state.mode") == "stopped"
        page.find_element("id", "resume").click()
        page.find_element("id", "follow").click()
        wait_for(lambda: not chain.stopped(), 20)  # resumed: following again
    finally:
        wanted.close()


async def _ws_status(url: str, protocols: list[str], origin: str | None) -> int:
    from tornado.httpclient import HTTPClientError, HTTPRequest
    from tornado.websocket import websocket_connect

    headers = {"Origin": origin} if origin else {}
    try:
        conn = await websocket_connect(HTTPRequest(url, headers=headers), subprotocols=protocols)
    except HTTPClientError as exc:
        return exc.code
    conn.close()
    return 101


async def _ws_exchange(url: str, origin: str, messages: list[str]) -> list[dict]:
    from tornado.httpclient import HTTPRequest
    from tornado.websocket import websocket_connect

    conn = await websocket_connect(
        HTTPRequest(url, headers={"Origin": origin}), subprotocols=["operator", "token." + TOKEN]
    )
    replies = []
    await conn.read_message()  # the state sent on connect
    for text in messages:
        conn.write_message(text)
        while True:
            reply = json.loads(await conn.read_message())
            if reply["type"] != "state":
                replies.append(reply)
                break
    conn.close()
    return replies


def test_requests_without_the_token_are_refused_and_move_nothing(chain: Chain, browser) -> None:  # noqa: ANN001
    from selenium.webdriver.common.keys import Keys

    base = f"http://127.0.0.1:{chain.port}"
    ws = f"ws://127.0.0.1:{chain.port}/ws/control"
    for path, headers in (
        ("/api/state", {}),
        ("/snapshot.jpg", {}),
        ("/api/state", {"Authorization": "Bearer wrong-token-0123456789"}),
        ("/api/state", {"Cookie": f"token={TOKEN}"}),  # a cookie is no credential here
    ):
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(urllib.request.Request(base + path, headers=headers), timeout=5)
        assert err.value.code == 401, (path, headers)
    assert asyncio.run(_ws_status(ws, ["operator"], base)) == 401
    assert asyncio.run(_ws_status(ws, ["operator", "token.nope-nope-nope-nope"], base)) == 401
    # The right token from another site's page: refused by the Origin check.
    assert asyncio.run(_ws_status(ws, ["operator", "token." + TOKEN], "http://evil.example")) == 403
    # Malformed requests: 4xx answers, and nothing changes.
    replies = asyncio.run(
        _ws_exchange(
            ws,
            base,
            [
                "not json",
                '{"type": "drive", "linear": 5, "angular": 0}',
                '{"type": "drive", "linear": "1", "angular": 0}',
                '{"type": "fly"}',
                '{"type": "mode", "mode": "warp"}',
                '{"type": "select", "id": -3}',
            ],
        )
    )
    assert [r["status"] for r in replies] == [400] * 6, replies
    # The page opened without the token: its keys drive nothing.
    browser.get("about:blank")
    browser.get(f"{base}/#token=wrong")
    time.sleep(1.0)
    assert browser.execute_script("return window.operator.state") is None
    _hold(browser, Keys.ARROW_UP)
    time.sleep(1.0)
    _lift(browser, Keys.ARROW_UP)
    state = _api_state(chain)
    assert state["mode"] == "follow" and not state["estop"], state


def _api_state(chain: Chain) -> dict:
    req = urllib.request.Request(
        f"http://127.0.0.1:{chain.port}/api/state", headers={"Authorization": f"Bearer {TOKEN}"}
    )
    with urllib.request.urlopen(req, timeout=5) as resp:
        return json.load(resp)


def _drive_in_new_tab(chain: Chain, browser):  # noqa: ANN001, ANN202
    from selenium.webdriver.common.keys import Keys

    browser.switch_to.new_window("tab")
    browser.get(chain.url)
    wait_for(lambda: browser.execute_script("return window.operator.state"), 20)
    browser.find_element("id", "resume").click()
    _hold(browser, Keys.ARROW_UP)
    wait_for(lambda: all(v > MOVING_MPS for v in chain.wheels()), 5)


def test_closing_the_tab_while_driving_stops_the_wheels_within_half_a_second(
    chain: Chain,
    browser,  # noqa: ANN001
) -> None:
    from geometry_msgs.msg import Twist

    first = browser.current_window_handle
    _drive_in_new_tab(chain, browser)
    cmds = Recorder("/cmd_vel", Twist)
    try:
        t0 = time.monotonic()
        browser.close()  # returns once the tab is gone
        closed_s = time.monotonic()
        wait_for(chain.stopped, 3, period_s=0.01)
        stopped_s = time.monotonic()
        stopped_after_s = stopped_s - closed_s
        zero_s = next(
            (t - closed_s for t, m in list(cmds.msgs) if t >= t0 and m.linear.x == 0.0),
            math.nan,
        )
    finally:
        cmds.close()
    browser.switch_to.window(first)
    print(  # pytest -rP shows it
        f"wheels stopped {stopped_after_s:.3f} s after the tab was closed, "
        f"{stopped_s - t0:.3f} s after selenium was asked to close it "
        f"(the close took {closed_s - t0:.3f} s; the zero /cmd_vel {zero_s:+.3f} s from the "
        "tab gone)"
    )
    # The station sends the zero when the page hides, its socket closes or its dead-man
    # fires, whichever is first (~0.05 s / 0.25 s); the rest is navbot, the serial line and
    # the wheels braking. The bound counts from the tab gone: selenium's close() (a
    # WebDriver round trip, then chromium's teardown) took 0.07-0.46 s on a slow 2-core VM.
    assert zero_s <= 0.3, f"the zero /cmd_vel came {zero_s:.2f} s after the tab was gone"
    assert stopped_after_s <= STOP_WITHIN_S, f"stopped {stopped_after_s:.2f} s after the tab went"


def test_a_frozen_page_stops_the_wheels_by_the_robot_side_timeout(chain: Chain, browser) -> None:  # noqa: ANN001
    """The page is frozen (its timers stop), its WebSocket stays open and says nothing."""
    first = browser.current_window_handle
    _drive_in_new_tab(chain, browser)
    pages = _api_state(chain)["pages"]
    t0 = time.monotonic()
    browser.execute_cdp_cmd("Page.setWebLifecycleState", {"state": "frozen"})
    wait_for(chain.stopped, 3, period_s=0.01)
    stopped_after_s = time.monotonic() - t0
    # The frozen page's socket is still open: the stop came from the robot's timeout.
    assert _api_state(chain)["pages"] == pages
    browser.execute_cdp_cmd("Page.setWebLifecycleState", {"state": "active"})
    browser.close()
    browser.switch_to.window(first)
    print(f"wheels stopped {stopped_after_s:.3f} s after the page froze")  # pytest -rP
    bound_s = STOP_WITHIN_S + 0.3 + chain.board_lag_s
    assert stopped_after_s <= bound_s, f"stopped {stopped_after_s:.2f} s after"
