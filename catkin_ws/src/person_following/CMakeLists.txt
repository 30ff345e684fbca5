cmake_minimum_required(VERSION 3.0.2)
project(person_following)
# The message packages are COMPONENTS here (message_generation needs them found): that
# takes their -dev packages (libstd-msgs-dev, libgeometry-msgs-dev), see apt-packages.txt.
find_package(catkin REQUIRED COMPONENTS rospy message_generation std_msgs geometry_msgs)
catkin_python_setup()
add_message_files(FILES Person.msg People.msg TargetState.msg SimPerson.msg SimPeople.msg SimRun.msg)
generate_messages(DEPENDENCIES std_msgs geometry_msgs)
catkin_package(CATKIN_DEPENDS message_runtime std_msgs geometry_msgs)
catkin_install_python(PROGRAMS
  nodes/people_and_distance nodes/calibrate nodes/estimate nodes/graph nodes/bench
  nodes/follow_sim nodes/camera
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
install(DIRECTORY config rviz DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
