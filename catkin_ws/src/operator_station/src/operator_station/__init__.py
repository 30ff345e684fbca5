"""The operator station: a web page served by the robot (tornado), ROS wiring in node.py."""
