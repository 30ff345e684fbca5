"""The paper's Figure 5, checked on the live graph and drawn as rqt_graph would.

The nodes start as a user starts them (rosrun, no launch file): the simulated
Mega and navbot, people_and_distance, and `rosbag play` as the camera source.
The master's system state must show camera -> /people_and_distance ->
/cmd_vel -> /navbot, with navbot publishing /speed and /odom. The drawing is
written to results/graph/ (DOT and PNG) for the README.
"""

from __future__ import annotations

import pytest
from conftest import ROOT, wait_for
from person_following.tools import graph
from rostools import MegaSim

pytestmark = pytest.mark.ros
CAMERA = "/camera/image_raw/compressed"
# camera -> /people_and_distance -> /cmd_vel -> /navbot -> /speed, /odom (the camera is a
# `rosbag play` named /camera_bag).
FIGURE5_EDGES = {
    ("/camera_bag", CAMERA),
    (CAMERA, "/people_and_distance"),
    ("/people_and_distance", "/cmd_vel"),
    ("/cmd_vel", "/navbot"),
    ("/navbot", "/speed"),
    ("/navbot", "/odom"),
}
# The ROS interfaces around it: TF (navbot's odom -> base_link, the follower's static camera
# pose), the typed people and target state, the markers, and both nodes' /diagnostics.
INTERFACE_EDGES = {
    ("/navbot", "/tf"),
    ("/navbot", "/diagnostics"),
    ("/people_and_distance", "/tf_static"),
    ("/people_and_distance", "/diagnostics"),
    ("/people_and_distance", "/people_and_distance/people"),
    ("/people_and_distance", "/people_and_distance/target_state"),
    ("/people_and_distance", "/people_and_distance/markers"),
}


def test_node_graph_is_figure_5(ros):
    link = ros.tmp / "ttyMEGA"
    MegaSim(ros, "mega_sim", link)
    ros.rosrun("navbot", "navbot", "navbot", f"_port:={link}")
    ros.rosrun("people_and_distance", "person_following", "people_and_distance")
    ros.spawn(
        "play",
        ["rosbag", "play", "--quiet", "-l", str(ROOT / "bags/demo.bag"), "__name:=camera_bag"],
    )

    def figure5() -> graph.Graph | None:
        g = graph.system_state(hide=("/pytest",))
        return g if FIGURE5_EDGES | INTERFACE_EDGES <= g.edges() else None

    g = wait_for(figure5, 30, period_s=0.5)
    # Nothing else commands the wheels: /cmd_vel has exactly one publisher and one reader.
    assert g.publishers["/cmd_vel"] == ["/people_and_distance"]
    assert g.subscribers["/cmd_vel"] == ["/navbot"]
    written = graph.write(g, ROOT / "results/graph/ros_graph")
    assert [p.suffix for p in written] == [".dot", ".png"]
    assert all(p.stat().st_size > 100 for p in written)
