"""Convex MPC + PD controller executing acyclic footstep actions (ROS-free core + node)."""
