<?xml version="1.0"?>
<package format="3">
  <name>robot_common</name>
  <version>0.1.0</version>
  <description>What the follower, the motor bridge and the operator station share: parameter checks, the master watch, rate-limited logs, the diagnostics helper, the e-stop topic and the speed limits.</description>
  <maintainer email="robot@example.com">person-following robot team</maintainer>
  <license>MIT</license>

  <buildtool_depend>catkin</buildtool_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>rosgraph</exec_depend>
  <exec_depend>diagnostic_updater</exec_depend>
</package>
