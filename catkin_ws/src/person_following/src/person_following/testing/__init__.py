"""Harness for tests and scripts only: ROS processes on free ports, two hosts in namespaces."""
