"""people_and_distance's typed outputs, built without rospy (the node stamps and sends them).

* Each person's point in the optical frame (the ray through her box centre, at Eq. 5's
  depth), which the node moves to ``base_link`` with tf2.
* ``person_following/People`` / ``Person`` / ``TargetState`` and a
  ``visualization_msgs/MarkerArray`` with a box per person, the target highlighted.
"""

from __future__ import annotations

from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker

from person_following.msg import Person as PersonMsg
from person_following.msg import TargetState

from .pipeline import FrameResult, Person

MARKER_DEPTH_M = 0.25  # a person's body front to back, for her marker box
TARGET_RGBA = (0.1, 0.9, 0.2, 0.8)
OTHER_RGBA = (0.9, 0.6, 0.1, 0.5)
TEXT_HEIGHT_M = 0.2
MARKER_LIFETIME_S = 0.5  # a marker of a frame that no new one replaces fades this soon


def optical_point(person: Person) -> Point:
    """Her point in the optical frame: depth distance_m, lateral_m to the left (-x)."""
    return Point(x=-person.lateral_m, y=0.0, z=person.distance_m)


def person_msg(person: Person, position: Point, is_target: bool) -> PersonMsg:
    return PersonMsg(
        track_id=person.track_id,
        box_tlwh=[float(v) for v in person.detection.box_tlwh],
        score=person.detection.score,
        distance_m=person.distance_m,
        lateral_m=person.lateral_m,
        region=person.region,
        range_cue=person.range_cue,
        is_target=is_target,
        position=position,
    )


def target_state(result: FrameResult) -> TargetState:
    """The frame's TargetState (the node fills the header)."""
    return TargetState(
        target_id=result.target_id,
        state=result.target_state,
        range_cue=result.target.range_cue if result.target is not None else "",
        safety=result.command.safety,
    )


def _rgba(rgba: tuple[float, float, float, float]) -> ColorRGBA:
    return ColorRGBA(*rgba)


def person_markers(
    people: list[PersonMsg], width_m: float, height_m: float, lifetime_s: float
) -> list[Marker]:
    """A box (width_m wide, height_m tall, on the floor) and a label per person, in the
    frame of their positions; first a DELETEALL, so people who left go too. The header
    is the node's to fill (each marker's)."""
    out = [Marker(action=Marker.DELETEALL)]
    for i, p in enumerate(people):
        colour = _rgba(TARGET_RGBA if p.is_target else OTHER_RGBA)
        box = Marker(ns="people", id=2 * i, type=Marker.CUBE, action=Marker.ADD, color=colour)
        box.pose.position = Point(x=p.position.x, y=p.position.y, z=height_m / 2.0)
        box.pose.orientation.w = 1.0
        box.scale.x, box.scale.y, box.scale.z = MARKER_DEPTH_M, width_m, height_m
        label = Marker(ns="labels", id=2 * i + 1, type=Marker.TEXT_VIEW_FACING, action=Marker.ADD)
        label.pose.position = Point(x=p.position.x, y=p.position.y, z=height_m + TEXT_HEIGHT_M)
        label.pose.orientation.w = 1.0
        label.scale.z = TEXT_HEIGHT_M
        label.color = _rgba((1.0, 1.0, 1.0, 1.0))
        who = "target" if p.is_target else "person"
        label.text = f"{who} #{p.track_id} {p.distance_m:.2f} m ({p.range_cue})"
        for m in (box, label):
            m.lifetime.secs = int(lifetime_s)
            m.lifetime.nsecs = int((lifetime_s % 1.0) * 1e9)
        out += [box, label]
    return out
