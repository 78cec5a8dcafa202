cmake_minimum_required(VERSION 3.8)
# C and C++: rosidl compiles the type supports (a Python-only generation cannot be published:
# rclpy raises UnsupportedTypeSupport). Building this in a pip-only venv: doc/messages.md.
project(origami_arm_vs_msgs C CXX)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)

file(GLOB _msgs RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" CONFIGURE_DEPENDS "msg/*.msg")
list(SORT _msgs)
rosidl_generate_interfaces(${PROJECT_NAME} ${_msgs}
  DEPENDENCIES builtin_interfaces std_msgs)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
