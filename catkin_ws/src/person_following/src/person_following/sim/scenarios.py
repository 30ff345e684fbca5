"""The scripted scenarios: who walks where, and how fast.

Every scenario starts the same way: the robot at the origin facing +x, the target
(woman_blue) standing still 1.5 m ahead (the node's default follow distance) for
SETTLE_S, long enough for the node to confirm a track and auto-lock on her (lock_time_s
1 s in the middle region) before she moves. Walking speeds are those of people indoors:
the target walks at 0.3-0.5 m/s, below the robot's 0.5 m/s limit (a target walking away
faster than the robot can drive is lost by any controller); the distractors cross at
1.0-1.2 m/s, a brisk walk.

The crowd scenarios (crossing, occlusion) put the distractors where they test the lock:
between the robot and the target, behind her, and standing square in front of her.
Distractors are placed in world coordinates on the paths the robot takes when it follows
well; if it lags, they still pass through its view, only at another range.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from .world import Actor, WalkBuilder

TARGET = "woman_blue"
TARGET_ID = 1
START_DISTANCE_M = 1.5
SETTLE_S = 3.0
MIN_WALK_SPEED_MPS = 0.3  # the slowest walk the scenarios cover
MAX_WALK_SPEED_MPS = 1.2
# crossing: woman_red's line, ahead of the robot's x when she sets off (world.Actor.anchor_s)
CROSSING_AHEAD_M = 1.65


@dataclass(frozen=True)
class Scenario:
    """A named set of actors; ``duration_s`` is the default run length (sim seconds)."""

    name: str
    description: str
    actors: tuple[Actor, ...]
    duration_s: float
    crowd: bool = False
    blocked: bool = False  # someone blocks the robot by design: the RMSE target does not apply

    @property
    def target(self) -> Actor:
        return next(a for a in self.actors if a.target)


def _target() -> WalkBuilder:
    return WalkBuilder(START_DISTANCE_M, 0.0).wait(SETTLE_S)


def straight_away() -> Scenario:
    walk = _target().go(7.5, 0.0, 0.4).build()  # 15 s at 0.4 m/s
    return Scenario(
        "straight_away",
        "the target walks 6 m straight away at 0.4 m/s, then stands",
        (Actor(TARGET_ID, TARGET, walk, True),),
        25.0,
    )


def turn() -> Scenario:
    walk = (
        _target()
        .go(3.5, 0.0, 0.4)
        .turn(math.pi / 2, 1.2, 0.4)  # a 90 degree left turn on a 1.2 m radius
        .go(4.7, 4.0, 0.4)
        .build()
    )
    return Scenario(
        "turn",
        "the target walks 2 m away, turns 90 deg left (1.2 m radius), walks on; 0.4 m/s",
        (Actor(TARGET_ID, TARGET, walk, True),),
        25.0,
    )


def zig_zag() -> Scenario:
    b = _target()
    for k, x in enumerate((2.7, 3.9, 5.1, 6.3)):
        b.go(x, 0.7 if k % 2 == 0 else -0.7, 0.4)  # legs of ~1.4 m at +-30 deg off the axis
    return Scenario(
        "zig_zag",
        "the target zig-zags +-0.7 m across the robot's axis while walking away, 0.4 m/s",
        (Actor(TARGET_ID, TARGET, b.build(), True),),
        25.0,
    )


def stop_and_go() -> Scenario:
    walk = (
        _target().go(3.5, 0.0, 0.5).wait(3.0).go(5.5, 0.0, 0.5).wait(3.0).go(7.0, 0.0, 0.3).build()
    )
    return Scenario(
        "stop_and_go",
        "the target walks 2 m at 0.5 m/s, stops 3 s, again, then 1.5 m at 0.3 m/s",
        (Actor(TARGET_ID, TARGET, walk, True),),
        27.0,
    )


def crossing() -> Scenario:
    target = _target().go(4.8, 0.0, 0.3).build()  # 11 s at 0.3 m/s
    # woman_red (the look-alike that the tracker finds hardest) crosses right to left
    # between the robot and the target. Her line is placed relative to the robot, not the
    # floor: CROSSING_AHEAD_M ahead of where it is when she sets off at t = 5 s (she waits
    # out of view 2.5 m to its right, keeping pace), so she crosses its axis 2.5 s later
    # ~0.9 m ahead of a robot that drove on behind the target at her 0.3 m/s, ~0.5 m in
    # front of the target. A line fixed on the floor is crossed wherever the controller
    # happens to be: 0.55 m ahead of a close follower, where the camera's 71 deg view is
    # 0.78 m wide, so she is seen only ~0.7 m away, too late for anyone to stop.
    front = WalkBuilder(CROSSING_AHEAD_M, -2.5).wait(5.0).go(CROSSING_AHEAD_M, 2.5, 1.0).build()
    # man_grey crosses left to right ~1.5 m behind the target.
    behind = WalkBuilder(5.5, 3.0).wait(9.0).go(5.5, -3.0, 1.2).build()
    return Scenario(
        "crossing",
        "the target walks away at 0.3 m/s; woman_red crosses in front at 1.0 m/s, "
        "man_grey behind at 1.2 m/s",
        (
            Actor(TARGET_ID, TARGET, target, True),
            Actor(2, "woman_red", front, anchor_s=5.0),
            Actor(3, "man_grey", behind),
        ),
        25.0,
        crowd=True,
    )


def occlusion() -> Scenario:
    target = _target().go(3.0, 0.0, 0.3).build()  # 5 s at 0.3 m/s, then stands
    # At t = 10 s woman_red walks in from the right, stands between them, 0.8 m in front of
    # the robot, for 2 s, hiding her completely, and walks out to the left. Her line is
    # placed from where the robot is just before she comes into the camera's view
    # (anchor_s 11.5 s, her centre 0.7 m to the side, the image's edge at ~0.43 m): the
    # proportional robot stands ~1.5 m behind the target, the region one (Table 1) ~1.0 m,
    # and a line fixed for the first stood 0.3 m in front of the second. A robot still
    # catching up (a fault stopped it a moment before, in the soak) drives on while she is
    # out of view; a line fixed when she set off (10 s) then lay 0.67 m in front of it,
    # inside personal space before the camera could show her. And she walks in only while
    # the robot stands (hold_s: she waits while it drives, at most 6 s in all): a follower
    # restarted in the soak (seed 2026) found the target again as she was stepping in and
    # drove on at ~0.4 m/s, and she came to stand 0.45 m from it. A settled robot stands
    # already: no change then.
    occluder = (
        WalkBuilder(0.8, -2.2).wait(10.0).go(0.8, 0.0, 1.0).wait(2.0).go(0.8, 2.2, 1.0).build()
    )
    # man_grey stands to the right all along: a second wrong choice after the occlusion.
    bystander = WalkBuilder(3.6, -1.3).wait(1.0).build()
    return Scenario(
        "occlusion",
        "the target walks 1.5 m away and stands; woman_red stands square in front of her "
        "for 2 s; man_grey stands to the right",
        (
            Actor(TARGET_ID, TARGET, target, True),
            Actor(2, "woman_red", occluder, anchor_s=11.5, hold_s=(10.0, 12.2)),
            Actor(3, "man_grey", bystander),
        ),
        25.0,
        crowd=True,
    )


def stop_in_front() -> Scenario:
    # The target walks 2.5 m, stands 2.75 s, walks on 1.5 m (0.4 m/s): she ends within 4 m
    # of where the robot stopped for woman_red, inside the 5 m it follows to however long
    # it waited (a slow machine's robot, further behind, read her past 5 m and stayed).
    target = _target().go(4.0, 0.0, 0.4).until(12.0).go(5.5, 0.0, 0.4).build()
    # woman_red (YOLO sees her down to ~0.75 m; man_grey it loses nearer than ~1 m) walks
    # in from the left and at t = 8.6 s stops right between them, 0.35 m left of the
    # robot's axis (inside its path, beside the target in the image), ~1 m in front of
    # either controller's robot then (both lag the walking target by ~1.5 m). She stands
    # 6.4 s while the target stops and walks on, then walks back out to the left. The
    # robot must slow and stop at personal space from her, and drive on once she is gone.
    blocker = WalkBuilder(3.2, 2.45).wait(6.5).go(3.2, 0.35, 1.0).until(15.0).go(3.2, 2.45, 1.0)
    return Scenario(
        "stop_in_front",
        "the target walks away at 0.4 m/s with a stop; woman_red steps in between and stands "
        "6 s right in front of the robot, then leaves",
        (
            Actor(TARGET_ID, TARGET, target, True),
            Actor(2, "woman_red", blocker.build()),
        ),
        27.0,
        crowd=True,
        blocked=True,
    )


SCENARIOS: dict[str, Callable[[], Scenario]] = {
    "straight_away": straight_away,
    "turn": turn,
    "zig_zag": zig_zag,
    "stop_and_go": stop_and_go,
    "crossing": crossing,
    "occlusion": occlusion,
    "stop_in_front": stop_in_front,
}


def get(name: str) -> Scenario:
    """The scenario called ``name``; KeyError naming the known ones."""
    try:
        return SCENARIOS[name]()
    except KeyError:
        raise KeyError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}") from None
