<?xml version="1.0"?>
<package format="3">
  <name>person_following</name>
  <version>0.1.0</version>
  <description>Person detection (YOLO via OpenCV DNN), monocular distance, tracking and the following controller; publishes /cmd_vel.</description>
  <maintainer email="robot@example.com">person-following robot team</maintainer>
  <license>MIT</license>
  <buildtool_depend>catkin</buildtool_depend>
  <build_depend>message_generation</build_depend>
  <build_depend>std_msgs</build_depend>
  <build_depend>geometry_msgs</build_depend>
  <exec_depend>message_runtime</exec_depend>
  <exec_depend>tf2_ros</exec_depend>
  <exec_depend>tf2_geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>diagnostic_updater</exec_depend>
  <exec_depend>camera_calibration_parsers</exec_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>robot_common</exec_depend>
  <!-- the simulator only (sim/): it simulates navbot's robot with navbot's odometry -->
  <exec_depend>navbot</exec_depend>
</package>
