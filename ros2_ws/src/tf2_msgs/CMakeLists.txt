cmake_minimum_required(VERSION 3.8)
project(tf2_msgs)

# The messages of ROS 2 Jazzy's tf2_msgs (geometry2), built here because the PyPI wheels
# lack it. The definitions are upstream's, so the type hashes match a real ROS 2 install.
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TF2Error.msg"
  "msg/TFMessage.msg"
  "srv/FrameGraph.srv"
  DEPENDENCIES builtin_interfaces geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
