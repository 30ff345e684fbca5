"""A node's private parameters as one plain dict, for the ROS-free config checks.

Every node of the robot reads its ``~params`` the same way: whatever was given under its
private namespace (``_name:=value`` on ``rosrun``, or ``rosparam set``), then a ROS-free
``resolve``/``validate`` lays them over the config defaults and names a bad one.
"""

from __future__ import annotations

from collections.abc import Collection

import rospy


def private_params(nested: Collection[str] = ()) -> dict:
    """{name: value} of this node's private parameters: the top-level ones, and those
    below a sub-namespace only when their relative name (``a/b``) is in ``nested``.
    Unknown top-level names are kept, so that the node's validation can reject them."""
    prefix = rospy.get_name() + "/"
    given = {}
    for full in rospy.get_param_names():
        if not full.startswith(prefix):
            continue
        name = full[len(prefix) :]
        if "/" not in name or name in nested:
            given[name] = rospy.get_param(full)
    return given
