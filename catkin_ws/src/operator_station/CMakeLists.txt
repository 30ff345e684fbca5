cmake_minimum_required(VERSION 3.0.2)
project(operator_station)
find_package(catkin REQUIRED COMPONENTS rospy)
catkin_python_setup()
catkin_package()
catkin_install_python(PROGRAMS nodes/operator_station
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
install(DIRECTORY config static DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
