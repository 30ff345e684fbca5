"""The Figure 5 drawing: rqt_graph's shapes and edges from a master's system state."""

from person_following.tools.graph import Graph, to_dot

FIG5 = Graph(
    publishers={
        "/camera/image_raw/compressed": ["/play"],
        "/cmd_vel": ["/people_and_distance"],
        "/speed": ["/navbot"],
        "/odom": ["/navbot"],
    },
    subscribers={"/camera/image_raw/compressed": ["/people_and_distance"], "/cmd_vel": ["/navbot"]},
)


def test_edges_follow_publish_and_subscribe():
    assert FIG5.edges() == {
        ("/play", "/camera/image_raw/compressed"),
        ("/camera/image_raw/compressed", "/people_and_distance"),
        ("/people_and_distance", "/cmd_vel"),
        ("/cmd_vel", "/navbot"),
        ("/navbot", "/speed"),
        ("/navbot", "/odom"),
    }


def test_dot_draws_nodes_as_ellipses_and_topics_as_boxes():
    dot = to_dot(FIG5)
    assert '"/navbot" [shape=ellipse];' in dot
    assert '"topic:/cmd_vel" [shape=box, label="/cmd_vel"];' in dot
    assert '"/people_and_distance" -> "topic:/cmd_vel";' in dot
    assert '"topic:/cmd_vel" -> "/navbot";' in dot
    assert dot.count("->") == 6
