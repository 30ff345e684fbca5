"""Closed-loop person-following simulation (``rosrun person_following follow_sim``).

ROS-free: world.py (robot and people kinematics, the camera's view of them),
scenarios.py (the scripted walks), metrics.py (how well the robot kept the target,
from true poses, live or from a recorded bag), plot.py (top-down trajectories).
node.py is the only module here that imports rospy.
"""
