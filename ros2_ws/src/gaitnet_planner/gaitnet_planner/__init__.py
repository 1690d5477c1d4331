"""Footstep cost-map network, candidate post-processing and GaitNet policies.

ROS-free core and the 25 Hz planner node.
"""
