<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gaitnet_control</name>
  <version>0.1.0</version>
  <description>Convex MPC + PD controller executing acyclic footstep actions: ROS-free core and the controller node.</description>
  <maintainer email="dev@gaitnet.dev">GaitNet developers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>gaitnet_msgs</exec_depend>
  <exec_depend>gaitnet_common</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-mujoco-pip</exec_depend>
  <exec_depend>python3-osqp-pip</exec_depend>
  <exec_depend>python3-daqp-pip</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
