<?xml version="1.0"?>
<package format="3">
  <name>navbot</name>
  <version>0.1.0</version>
  <description>rosserial host bridge from /cmd_vel to the Arduino Mega motor firmware, with odometry and a simulated Mega.</description>
  <maintainer email="robot@example.com">person-following robot team</maintainer>
  <license>MIT</license>
  <buildtool_depend>catkin</buildtool_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>robot_common</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>tf2_ros</exec_depend>
</package>
