"""MuJoCo Go1 simulator on void-grid terrain: a ROS-free core and the sim node."""
