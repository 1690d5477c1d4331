<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gaitnet_training</name>
  <version>0.1.0</version>
  <description>Training and evaluation libraries: the PPO environment, the batched rollout engine, PPO, cost-map collection, the evaluation grid and the results report. The commands are the scripts in training/.</description>
  <maintainer email="dev@gaitnet.dev">GaitNet developers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>gaitnet_common</exec_depend>
  <exec_depend>gaitnet_control</exec_depend>
  <exec_depend>gaitnet_planner</exec_depend>
  <exec_depend>gaitnet_sim</exec_depend>
  <exec_depend>gaitnet_tools</exec_depend>
  <exec_depend>gaitnet_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-torch-pip</exec_depend>
  <exec_depend>python3-mcap-ros2-support-pip</exec_depend>
  <exec_depend>python3-ray-pip</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
