"""Who commands the wheels with the operator station running, and navbot's own e-stop.

* The graph with the page open: still exactly one /cmd_vel publisher (people_and_distance),
  the station's inputs reach it and navbot, and ~annotated flows only to the station.
  Drawn into results/graph/ros_graph_operator (the README's picture).
* navbot holds /estop even if whatever publishes /cmd_vel keeps asking to move.
"""

from __future__ import annotations

import time

import pytest
from conftest import ROOT, free_port, wait_for
from person_following.tools import graph
from rostools import MegaSim
from test_fig5_graph import FIGURE5_EDGES
from test_navbot_e2e import CmdVel

pytestmark = pytest.mark.ros
TOKEN = "graph-token-0123456789abc"
MOVING_MPS = 0.03


def test_graph_with_the_page_open_keeps_one_cmd_vel_publisher(ros) -> None:  # noqa: ANN001
    from operator_station.browser import headless_chromium, page_url

    link = ros.tmp / "ttyMEGA"
    MegaSim(ros, "mega_sim", link)
    ros.rosrun("navbot", "navbot", "navbot", f"_port:={link}")
    ros.rosrun("people_and_distance", "person_following", "people_and_distance")
    port = free_port()
    ros.rosrun(
        "operator_station",
        "operator_station",
        "operator_station",
        f"_port:={port}",
        f"_token:={TOKEN}",
    )
    ros.spawn(
        "play",
        ["rosbag", "play", "--quiet", "-l", str(ROOT / "bags/demo.bag"), "__name:=camera_bag"],
    )
    wait_for(lambda: "serving on" in ros.log("operator_station"), 20)
    driver = headless_chromium()
    try:
        driver.get(page_url(port, TOKEN))
        need = FIGURE5_EDGES | {
            ("/operator_station", "/estop"),
            ("/estop", "/people_and_distance"),
            ("/estop", "/navbot"),
            ("/operator_station", "/operator/cmd_vel"),
            ("/operator/cmd_vel", "/people_and_distance"),
            ("/operator_station", "/operator/mode"),
            ("/operator/mode", "/people_and_distance"),
            ("/operator_station", "/people_and_distance/select"),
            ("/people_and_distance/annotated", "/operator_station"),
            ("/speed", "/operator_station"),
        }
        g = wait_for(
            lambda: (s := graph.system_state(hide=("/pytest",))) and need <= s.edges() and s,
            30,
            period_s=0.5,
        )
        wait_for(lambda: driver.execute_script("return window.operator.frames") > 0, 20)
    finally:
        driver.quit()
    assert g.publishers["/cmd_vel"] == ["/people_and_distance"]
    assert g.subscribers["/people_and_distance/annotated"] == ["/operator_station"]
    written = graph.write(g, ROOT / "results/graph/ros_graph_operator")
    assert all(p.stat().st_size > 100 for p in written)
    # The page gone: the detector stops drawing for nobody (the station unsubscribes).
    wait_for(
        lambda: (
            "/people_and_distance/annotated"
            not in graph.system_state(hide=("/pytest",)).subscribers
        ),
        15,
        period_s=0.5,
    )


def test_navbot_holds_the_estop_whatever_cmd_vel_says(ros) -> None:  # noqa: ANN001
    import rospy
    from std_msgs.msg import Bool

    link = ros.tmp / "ttyMEGA"
    sim = MegaSim(ros, "mega_sim", link)
    ros.rosrun("navbot", "navbot", "navbot", f"_port:={link}")
    wait_for(lambda: (s := sim.latest()) and s["rx_bytes"] > 0, 20)
    estop = rospy.Publisher("/estop", Bool, queue_size=1, latch=True)
    cmd = CmdVel()

    def moving() -> bool:
        s = sim.latest()
        return all(s[side]["speed_mps"] > MOVING_MPS for side in ("left", "right"))

    try:
        wait_for(lambda: estop.get_num_connections() > 0, 10)
        cmd.command = (0.3, 0.0)
        wait_for(moving, 10)
        estop.publish(Bool(data=True))
        wait_for(lambda: all(abs(s) < MOVING_MPS for s in _speeds(sim)), 2)
        t_end = time.monotonic() + 2.0
        while time.monotonic() < t_end:  # /cmd_vel still says forward at 10 Hz
            assert all(abs(s) < MOVING_MPS for s in _speeds(sim)), _speeds(sim)
            time.sleep(0.05)
        estop.publish(Bool(data=False))
        wait_for(moving, 5)
    finally:
        cmd.close()
        estop.unregister()


def _speeds(sim: MegaSim) -> tuple[float, float]:
    s = sim.latest()
    return s["left"]["speed_mps"], s["right"]["speed_mps"]


def test_a_bad_parameter_stops_the_station_naming_it(ros) -> None:  # noqa: ANN001
    proc = ros.rosrun(
        "operator_station", "operator_station", "operator_station", "_jpeg_quality:=500"
    )
    assert proc.wait(30) == 2
    log = ros.log("operator_station")
    assert "~jpeg_quality" in log and "Traceback" not in log


def test_a_bad_certificate_stops_the_station_naming_it_before_it_publishes(
    ros,  # noqa: ANN001
    tmp_path,  # noqa: ANN001
) -> None:
    """A missing ~certfile, a certificate given as its own key, and an expired pair: each
    refused at start with the parameter named, before it served or published anything."""
    from conftest import cert_pair

    missing = tmp_path / "missing.crt"
    old_cert, old_key = cert_pair(tmp_path, -1)
    cases = [
        ((f"_certfile:={missing}", f"_keyfile:={old_key}"), "~certfile: cannot read"),
        ((f"_certfile:={old_cert}", f"_keyfile:={old_cert}"), "~keyfile:"),
        ((f"_certfile:={old_cert}", f"_keyfile:={old_key}"), "~certfile: the certificate expired"),
        ((f"_certfile:={old_cert}",), "~certfile and ~keyfile go together"),
    ]
    for k, (args, says) in enumerate(cases):
        name = f"station_{k}"
        proc = ros.rosrun(
            name, "operator_station", "operator_station", f"__name:={name}", "_host:=0.0.0.0", *args
        )
        assert proc.wait(30) == 2, ros.log(name)[-800:]
        log = ros.log(name)
        assert says in log and "FATAL" in log and "Traceback" not in log, log[-800:]
        assert "serving on" not in log and "open http" not in log
