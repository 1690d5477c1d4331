"""Bring-up, demo and a ros2 command-line subset (run, topic, interface, node, bag) for machines w
"""
