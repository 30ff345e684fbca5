<?xml version="1.0"?>
<package format="3">
  <name>operator_station</name>
  <version>0.1.0</version>
  <description>The telepresence operator page: live annotated video, state, pick whom to follow, manual driving with a robot-side dead-man, and a latched emergency stop.</description>
  <maintainer email="robot@example.com">person-following robot team</maintainer>
  <license>MIT</license>
  <buildtool_depend>catkin</buildtool_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>robot_common</exec_depend>
  <exec_depend>person_following</exec_depend>
  <exec_depend>python3-cryptography</exec_depend>
  <exec_depend>python3-psutil</exec_depend>
</package>
