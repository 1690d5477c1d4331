<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gaitnet_tools</name>
  <version>0.1.0</version>
  <description>Bring-up, demo and a ros2 command-line subset (run, topic, interface, node, bag) for machines without ros2cli.</description>
  <maintainer email="dev@gaitnet.dev">GaitNet developers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>gaitnet_common</exec_depend>
  <exec_depend>gaitnet_msgs</exec_depend>
  <exec_depend>gaitnet_planner</exec_depend>
  <exec_depend>gaitnet_sim</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
