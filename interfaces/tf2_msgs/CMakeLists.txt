# tf2_msgs' message TFMessage (the type of /tf and /tf_static), built with the registry's
# rosidl generators into the Python environment that runs pip (see ../README.md).
cmake_minimum_required(VERSION 3.20)
project(tf2_msgs NONE)
enable_language(C CXX)

include("${CMAKE_CURRENT_SOURCE_DIR}/../cmake/ric_interfaces.cmake")

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
ric_find_interfaces(geometry_msgs)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
