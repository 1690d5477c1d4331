<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gaitnet_planner</name>
  <version>0.1.0</version>
  <description>Footstep cost-map network, candidate post-processing and GaitNet policies: ROS-free core and the 25 Hz planner node.</description>
  <maintainer email="dev@gaitnet.dev">GaitNet developers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>gaitnet_msgs</exec_depend>
  <exec_depend>gaitnet_common</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-torch-pip</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
