cmake_minimum_required(VERSION 3.0.2)
project(person_following)
find_package(catkin REQUIRED COMPONENTS rospy)
catkin_python_setup()
catkin_package()
catkin_install_python(PROGRAMS
  nodes/people_and_distance nodes/calibrate nodes/estimate nodes/graph nodes/bench
  nodes/follow_sim nodes/camera
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
install(DIRECTORY config DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
